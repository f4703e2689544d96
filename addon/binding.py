"""Bind Character: a user's mesh on a fitted rig (issue #15). Thin: read the
mesh's vertices and skin weights from Blender, call ``body.bind`` (the core
computes every number), write the numbers back.

What a bind writes on the mesh object, every piece marked as QuadRig's so
that binding again replaces exactly these and nothing of the user's:

- the core's rest-space vertices (``bound.basis``) as the mesh's basis
  (the user's own shape keys keep their deltas: they move with the basis);
- one shape key per core key, named ``KEY_PREFIX + key``, relative to the
  basis, keyed per frame over the fit's range (``bound.values``); Blender
  applies shape keys before modifiers, so the soft tissue rides on the bones;
- an Armature modifier ``MODIFIER`` on the rig (the rigid part), first in
  the stack;
- skin weights: the mesh's vertex groups named after the rig's bones when it
  has them (the user's: read, never changed), else Blender's automatic
  weights (bone heat), with envelope weights for the vertices bone heat
  leaves unweighted (it fails on non-manifold meshes); the groups written
  are listed in the bind record, so a re-bind removes exactly them. Bone
  heat solves a heat equation over the whole surface per bone and its time
  grows faster than the vertex count (measured headless on CMU 01_01's
  stand-ins, 18 Dec 2026: 0.9 s at 7,838 vertices, 14.1 s at 51,224), so a
  mesh of more than ``HEAT_VERTEX_LIMIT`` vertices gets bone heat on a copy
  decimated to about ``HEAT_DECIMATED`` vertices (Blender's Decimate,
  collapse), and each vertex of the mesh takes the weights interpolated at
  the nearest point of the copy's surface (Blender's Data Transfer, vertex
  groups, nearest face interpolated): the same heat-diffusion weights,
  sampled coarser (weight source ``HEAT_DECIMATED_SOURCE``). Heat weights
  vary smoothly over the surface, so the coarser sampling changes them
  little (measured in ``tests/python/test_addon_bind.py``);
- the heat map: ``bound.max_displacement()`` as a float attribute
  ``DISPLACEMENT_ATTR`` and a colour attribute ``HEAT_ATTR``, shown by the
  material ``HEAT_MATERIAL`` (and by Workbench's Attribute colour);
- the mesh's own coordinates before the first bind, as the point attribute
  ``SOURCE_ATTR``: a re-bind (or a glTF export) binds these again, not the
  basis written the first time;
- the record ``BIND_RECORD`` (JSON): rig, fit id, rest frame, options, how
  the weights were found, the keys and groups written, the core's counts.

The order of work keeps a failed bind from changing the scene: everything
is read and the core called first; only a complete, checked result is
written.
"""

import json
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Matrix

from . import anim, rigwriter

KEY_PREFIX = "QR "
MODIFIER = "QuadRig Armature"
BIND_RECORD = "quadrig_bind"
SOURCE_ATTR = "quadrig_bind_source"
DISPLACEMENT_ATTR = "quadrig_displacement"
HEAT_ATTR = "quadrig_heat"
HEAT_MATERIAL = "QuadRig soft tissue"
ACTION_TAG = "quadrig_bind"


# Bone heat on the mesh itself up to this many vertices; above, on a copy
# decimated to about HEAT_DECIMATED vertices (module doc).
HEAT_VERTEX_LIMIT = 12_000
HEAT_DECIMATED = 6_000
HEAT_SOURCE = "bone heat"
HEAT_DECIMATED_SOURCE = "bone heat (decimated copy)"


class BindError(ValueError):
    """A reason the bind cannot run, meant for the user."""


@dataclass
class BindSettings:
    rest_frame: int = 1  # scene frame at which the mesh stands over the rig
    compress: bool = True
    energy: float = 0.99
    attenuate: bool = True
    fit_extent: bool = False  # scale and move the mesh onto the skeleton's extent


@dataclass
class BindInput:
    """What the core call needs, read from the scene (plain data)."""

    vertices: np.ndarray  # (V, 3) rig (capture) space, at the rest frame
    weights: np.ndarray  # (V, S) per column of body.bind_names
    rest_index: int  # rest frame as an index into the fit's frames
    source_local: np.ndarray  # (V, 3) the mesh coordinates bound (object space)
    # "vertex groups" | HEAT_SOURCE | HEAT_DECIMATED_SOURCE (either + " + envelope") | "envelope"
    weight_source: str
    new_groups: dict = field(default_factory=dict)  # {bone: (V,) weights} to write
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)  # what was done, for the user (info)


# -- reading ---------------------------------------------------------------------


def bind_record(obj):
    """The stored record of a bound mesh object (a dict), or None."""
    text = obj.get(BIND_RECORD)
    if not text:
        return None
    try:
        return json.loads(text)
    except ValueError:
        return None


def rig_of(context, props_rig=None):
    """The rig armature to bind to: the one given, else the last fitted."""
    arm = props_rig or bpy.data.objects.get(context.scene.quadrig.last_rig)
    if arm is None or arm.type != "ARMATURE" or not arm.get(rigwriter.FIT_ID):
        raise BindError("no fitted rig: run Fit Rig first (or pick its armature)")
    return arm


def source_coordinates(obj):
    """(V, 3) object-space coordinates to bind: the ones stored by an earlier
    bind, else the mesh's own (its basis, when it has shape keys)."""
    me = obj.data
    n = len(me.vertices)
    co = np.empty(3 * n, dtype=np.float32)
    attr = me.attributes.get(SOURCE_ATTR)
    if attr is not None and attr.domain == "POINT" and attr.data_type == "FLOAT_VECTOR":
        attr.data.foreach_get("vector", co)
    elif me.shape_keys is not None:
        me.shape_keys.reference_key.data.foreach_get("co", co)
    else:
        me.vertices.foreach_get("co", co)
    return co.reshape(n, 3).astype(np.float64)


def _transform(m, pts):
    m = np.asarray(m, dtype=np.float64)
    return pts @ m[:3, :3].T + m[:3, 3]


def bone_extent(context, arm, frame):
    """(lo, hi) box of the rig's bone heads and tails at scene ``frame``, in
    world space."""
    scene = context.scene
    old = scene.frame_current
    scene.frame_set(frame)
    mw = arm.matrix_world
    pts = [list(mw @ pb.head) for pb in arm.pose.bones] + [
        list(mw @ pb.tail) for pb in arm.pose.bones
    ]
    scene.frame_set(old)
    pts = np.asarray(pts)
    return pts.min(axis=0), pts.max(axis=0)


def extent_fit_matrix(mesh_world, lo, hi):
    """The similarity (uniform scale about the box centre, then translation)
    that puts the mesh's box onto the skeleton box ``lo..hi``: its largest
    side gets the skeleton's largest side, its centre the skeleton's centre.
    (Placement of the user's mesh only; the core never sees the difference.)"""
    mlo, mhi = mesh_world.min(axis=0), mesh_world.max(axis=0)
    size = float((mhi - mlo).max())
    if size <= 0.0:
        raise BindError("the mesh has no extent to fit to the skeleton")
    s = float((hi - lo).max()) / size
    c_mesh, c_rig = (mlo + mhi) / 2.0, (lo + hi) / 2.0
    return (
        Matrix.Translation(c_rig.tolist())
        @ Matrix.Scale(s, 4)
        @ Matrix.Translation((-c_mesh).tolist())
    )


def read_group_weights(obj, names):
    """(V, len(names)) weights of the vertex groups named ``names`` (0 where
    a group is missing or does not hold the vertex)."""
    n = len(obj.data.vertices)
    w = np.zeros((n, len(names)))
    col = {obj.vertex_groups[nm].index: j for j, nm in enumerate(names) if nm in obj.vertex_groups}
    if not col:
        return w
    for v in obj.data.vertices:
        for g in v.groups:
            j = col.get(g.group)
            if j is not None:
                w[v.index, j] = g.weight
    return w


def _posed_armature(context, arm):
    """A throw-away copy of ``arm`` whose rest pose is ``arm``'s pose at the
    current frame (``pose.armature_apply``): Blender's automatic weights are
    computed against the rest pose, and the mesh stands over the rig as
    posed at the rest frame. The caller removes it (``_remove_armature``)."""
    copy = arm.copy()
    copy.data = arm.data.copy()
    context.scene.collection.objects.link(copy)
    view_layer = context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = copy
    try:
        with context.temp_override(active_object=copy, object=copy, selected_objects=[copy]):
            bpy.ops.object.mode_set(mode="POSE")
            bpy.ops.pose.armature_apply(selected=False)
            bpy.ops.object.mode_set(mode="OBJECT")
        copy.animation_data_clear()
        for pb in copy.pose.bones:
            for c in list(pb.constraints):
                pb.constraints.remove(c)
    except BaseException:
        _remove_armature(copy)
        raise
    finally:
        view_layer.objects.active = previous
    return copy


def _remove_armature(copy):
    data = copy.data
    bpy.data.objects.remove(copy)
    bpy.data.armatures.remove(data)


def _bare_copy(context, obj, matrix=None):
    """A throw-away copy of ``obj`` at its source coordinates, with no
    parent, modifiers, vertex groups or shape keys, linked to the scene."""
    copy = obj.copy()
    copy.data = obj.data.copy()
    copy.parent = None
    copy.matrix_world = obj.matrix_world if matrix is None else matrix
    copy.modifiers.clear()
    copy.vertex_groups.clear()
    if copy.data.shape_keys is not None:
        copy.shape_key_clear()
    co = source_coordinates(obj).astype(np.float32).ravel()
    copy.data.vertices.foreach_set("co", co)
    copy.data.update()
    context.scene.collection.objects.link(copy)
    return copy


def _remove_mesh_object(obj):
    data = obj.data
    bpy.data.objects.remove(obj)
    bpy.data.meshes.remove(data)


def _decimated_copy(context, obj, target):
    """A new object: ``obj``'s mesh through Blender's Decimate (collapse) to
    about ``target`` vertices, at ``obj``'s place; the caller removes it."""
    mod = obj.modifiers.new("quadrig_decimate", "DECIMATE")
    mod.decimate_type = "COLLAPSE"
    mod.ratio = min(1.0, target / max(1, len(obj.data.vertices)))
    try:
        deps = context.evaluated_depsgraph_get()
        me = bpy.data.meshes.new_from_object(obj.evaluated_get(deps))
    finally:
        obj.modifiers.remove(mod)
    low = bpy.data.objects.new(obj.name + "_decimated", me)
    low.matrix_world = obj.matrix_world
    context.scene.collection.objects.link(low)
    return low


def _transfer_weights(context, source, target):
    """Every vertex group of ``source`` onto ``target`` (created by name):
    Blender's Data Transfer, each target vertex taking the weights
    interpolated at the nearest point of the source's faces."""
    with context.temp_override(
        active_object=source,
        object=source,
        selected_objects=[source, target],
        selected_editable_objects=[source, target],
    ):
        bpy.ops.object.data_transfer(
            data_type="VGROUP_WEIGHTS",
            use_create=True,
            vert_mapping="POLYINTERP_NEAREST",
            layers_select_src="ALL",
            layers_select_dst="NAME",
            use_object_transform=True,
            mix_mode="REPLACE",
            mix_factor=1.0,
        )


def _auto_weights(context, obj, arm, kind, matrix=None, decimate_to=None):
    """Blender's automatic weights on a throw-away copy of ``obj`` at its
    source coordinates (``parent_set`` type ``ARMATURE_AUTO`` or
    ``ARMATURE_ENVELOPE``, which parents and adds groups: the copy takes
    that, the user's object not), against ``_posed_armature(arm)`` at the
    current frame; with ``decimate_to``, on a decimated copy of that copy,
    the weights transferred back (module doc). Returns (V, B) weights per
    bone of ``arm``."""
    bones = [b.name for b in arm.data.bones]
    copy = _bare_copy(context, obj, matrix)
    posed = low = None
    try:
        posed = _posed_armature(context, arm)
        if decimate_to is not None:
            low = _decimated_copy(context, copy, decimate_to)
        target = copy if low is None else low
        with context.temp_override(
            active_object=posed,
            object=posed,
            selected_objects=[target, posed],
            selected_editable_objects=[target, posed],
        ):
            bpy.ops.object.parent_set(type=kind)
        if low is not None:
            low.parent = None  # Data Transfer compares world positions
            low.matrix_world = copy.matrix_world
            _transfer_weights(context, low, copy)
        w = read_group_weights(copy, bones)
    finally:
        _remove_mesh_object(copy)
        if low is not None:
            _remove_mesh_object(low)
        if posed is not None:
            _remove_armature(posed)
    return w


def _heat_weights(context, obj, arm, matrix=None):
    """(weights (V, B), source, notes): bone heat on the mesh, or on a
    decimated copy above ``HEAT_VERTEX_LIMIT`` vertices (module doc)."""
    n = len(obj.data.vertices)
    if n <= HEAT_VERTEX_LIMIT:
        return _auto_weights(context, obj, arm, "ARMATURE_AUTO", matrix), HEAT_SOURCE, []
    w = _auto_weights(context, obj, arm, "ARMATURE_AUTO", matrix, decimate_to=HEAT_DECIMATED)
    note = (
        f"'{obj.name}' has {n} vertices (over {HEAT_VERTEX_LIMIT}): bone heat on a copy "
        f"decimated to about {HEAT_DECIMATED} vertices, the weights interpolated back from "
        "its nearest faces"
    )
    return w, HEAT_DECIMATED_SOURCE, [note]


def non_manifold_edges(me):
    """Number of edges with other than two faces (bone heat needs none)."""
    import bmesh

    bm = bmesh.new()
    try:
        bm.from_mesh(me)
        return sum(1 for e in bm.edges if not e.is_manifold)
    finally:
        bm.free()


def _our_groups(obj):
    rec = bind_record(obj) or {}
    return set(rec.get("groups", []))


def skin_weights(context, obj, arm, segment_names, matrix=None):
    """(weights (V, S), source, {bone: weights} to write, warnings, notes):
    see the module doc for the rule."""
    bones = [b.name for b in arm.data.bones]
    warnings = []
    ours = _our_groups(obj)
    user = [g.name for g in obj.vertex_groups if g.name not in ours]
    matched = [g for g in user if g in bones]
    unmatched = [g for g in user if g not in bones]
    n = len(obj.data.vertices)
    if matched:
        if unmatched:
            shown = ", ".join(unmatched[:8]) + (" ..." if len(unmatched) > 8 else "")
            warnings.append(
                f"{len(unmatched)} vertex group(s) of '{obj.name}' match no bone of "
                f"'{arm.name}' and are not used: {shown}"
            )
        w = read_group_weights(obj, segment_names)
        return w, "vertex groups", {}, warnings, []
    if ours and set(ours) <= set(bones):
        # A re-bind: the automatic weights of the earlier bind again (the
        # same numbers, no re-solve); they are rewritten as ours.
        w_all = read_group_weights(obj, sorted(ours))
        groups = {g: w_all[:, j] for j, g in enumerate(sorted(ours))}
        rec = bind_record(obj) or {}
        source = rec.get("weights", HEAT_SOURCE)
        return read_group_weights(obj, segment_names), source, groups, [], []
    if unmatched:
        shown = ", ".join(unmatched[:8]) + (" ..." if len(unmatched) > 8 else "")
        warnings.append(
            f"none of the {len(unmatched)} vertex group(s) of '{obj.name}' is named after a "
            f"bone of '{arm.name}' ({shown}): automatic weights instead"
        )
    heat, source, notes = _heat_weights(context, obj, arm, matrix)
    empty = heat.sum(axis=1) <= 0.0
    if empty.any():
        env = _auto_weights(context, obj, arm, "ARMATURE_ENVELOPE", matrix)
        nm = non_manifold_edges(obj.data)
        why = f"{nm} non-manifold edges" if nm else "a manifold mesh"
        if empty.all():
            heat, source = env, "envelope"
            warnings.append(
                f"bone heat failed on '{obj.name}' ({why}): envelope weights for all {n} vertices"
            )
        else:
            heat[empty] = env[empty]
            source = f"{source} + envelope"
            warnings.append(
                f"bone heat left {int(empty.sum())} of {n} vertices of '{obj.name}' unweighted "
                f"({why}): envelope weights for those"
            )
    left = heat.sum(axis=1) <= 0.0
    if left.all():
        raise BindError(
            f"no vertex of '{obj.name}' is near any bone of '{arm.name}': place the mesh over "
            "the rig at the rest frame (or use Fit to Skeleton)"
        )
    if left.any():
        warnings.append(
            f"{int(left.sum())} of {n} vertices of '{obj.name}' are near no bone: they stay "
            "where they are"
        )
    # Only bones that carry a segment get a group: the Armature modifier then
    # deforms with exactly the weights the core is given.
    segs = set(segment_names)
    groups = {b: heat[:, j] for j, b in enumerate(bones) if b in segs and heat[:, j].any()}
    col = {b: j for j, b in enumerate(bones)}
    w = np.stack([heat[:, col[s]] if s in col else np.zeros(n) for s in segment_names], axis=1)
    return w, source, groups, warnings, notes


def unweighted_segments(w, segment_names):
    """Segments whose column of ``w`` weights no vertex (their soft tissue
    does not reach the mesh): a warning for the user."""
    return [s for j, s in enumerate(segment_names) if not (w[:, j] > 0.0).any()]


def prepare(context, obj, arm, body, settings, matrix=None):
    """Read and check everything the bind needs; raises ``BindError``.
    ``matrix``: the object's world matrix to bind with (default its own; Fit
    to Skeleton gives the fitted one, written only by ``write``)."""
    if obj is None or obj.type != "MESH":
        raise BindError("no mesh to bind: pick a mesh object")
    if obj == arm or obj.get(rigwriter.FIT_ID):
        raise BindError(f"'{obj.name}' is part of a fitted rig, not a character mesh")
    if len(obj.data.vertices) == 0:
        raise BindError(f"mesh '{obj.name}' has no vertices")
    if obj.parent is not None and obj.parent_type == "ARMATURE":
        raise BindError(
            f"'{obj.name}' is parented to '{obj.parent.name}' with armature deform, which "
            "would deform it twice: clear its parent (Keep Transform) first"
        )
    start = int(arm.get("quadrig_frame_start", context.scene.frame_start))
    rest_index = int(settings.rest_frame) - start
    if not 0 <= rest_index < body.frames:
        raise BindError(
            f"rest frame {settings.rest_frame} is outside the fit's frames "
            f"{start}..{start + body.frames - 1}"
        )
    matrix = obj.matrix_world if matrix is None else matrix
    local = source_coordinates(obj)
    world = _transform(matrix, local)
    segs = list(body.bind_names)
    missing = [s for s in segs if s not in arm.data.bones]
    if missing:
        raise BindError(f"rig '{arm.name}' has no bone for segment(s) {', '.join(missing)}")
    scene = context.scene
    old = scene.frame_current
    scene.frame_set(int(settings.rest_frame))  # the pose the mesh stands over
    try:
        w, source, groups, warnings, notes = skin_weights(context, obj, arm, segs, matrix)
    finally:
        scene.frame_set(old)
    other = [g.name for g in obj.vertex_groups if g.name in arm.data.bones and g.name not in segs]
    if other:
        raise BindError(
            f"vertex group(s) {', '.join(other)} of '{obj.name}' name bones of '{arm.name}' "
            "that carry no segment: Blender would deform with them, the core not"
        )
    idle = unweighted_segments(w, segs)
    if idle:
        warnings.append(
            f"segment(s) {', '.join(idle)} weight no vertex of '{obj.name}': their soft "
            "tissue is not carried onto it"
        )
    vertices = _transform(np.linalg.inv(np.asarray(arm.matrix_world)), world)
    return BindInput(
        vertices, armature_weights(w), rest_index, local, source, groups, warnings, notes
    )


def armature_weights(w):
    """The weights Blender's Armature modifier deforms with: each vertex's
    group weights divided by their sum (``armature_deform``: a total at or
    below 1e-4 does not deform the vertex), as the core expects them (rows
    summing to 1, or all 0)."""
    total = w.sum(axis=1, keepdims=True)
    out = np.zeros_like(w)
    ok = total[:, 0] > 1e-4
    out[ok] = w[ok] / total[ok]
    return out


def run_core(body, inp, settings, progress=None):
    """The single call into the core; core errors become ``BindError``
    (``quadrig.Cancelled`` is passed on). ``progress(fraction)``: the core's
    callback (False stops it)."""
    try:
        bound = body.bind(
            np.ascontiguousarray(inp.vertices),
            np.ascontiguousarray(inp.weights),
            inp.rest_index,
            compress=bool(settings.compress),
            energy=float(settings.energy),
            attenuate=bool(settings.attenuate),
            progress=progress,
        )
    except (ValueError, TypeError) as e:
        raise BindError(str(e)) from None
    wrong = {s: b for s, b in dict(bound.bone_of).items() if s != b}
    if wrong:
        raise BindError(
            "the rig's bones are not named after their segments ("
            + ", ".join(f"{s} on {b}" for s, b in wrong.items())
            + "): the vertex groups would not match"
        )
    return bound


def check_bound(bound, n_vertices, n_frames):
    """Shapes and finiteness of the core's result, before anything is written."""
    basis = np.asarray(bound.basis, dtype=np.float64)
    offsets = np.asarray(bound.offsets, dtype=np.float64)
    values = np.asarray(bound.values, dtype=np.float64)
    keys = list(bound.keys)
    k = len(keys)
    for what, a, shape in (
        ("basis", basis, (n_vertices, 3)),
        ("offsets", offsets, (k, n_vertices, 3)),
        ("values", values, (n_frames, k)),
    ):
        if a.shape != shape or not np.isfinite(a).all():
            raise BindError(f"the core returned invalid {what}: shape {a.shape}, want {shape}")
    if len(set(keys)) != k:
        raise BindError("the core returned duplicate key names")
    return basis, offsets, values, keys


# -- removing an earlier bind ----------------------------------------------------


def unbind(obj):
    """Remove what an earlier bind wrote on ``obj`` (see the module doc) and
    restore its coordinates from ``SOURCE_ATTR``; the user's shape keys,
    groups, modifiers and materials stay. Returns True if it was bound."""
    rec = bind_record(obj)
    me = obj.data
    had = rec is not None
    mod = obj.modifiers.get(MODIFIER)
    if mod is not None:
        obj.modifiers.remove(mod)
    for name in (rec or {}).get("groups", []):
        g = obj.vertex_groups.get(name)
        if g is not None:
            obj.vertex_groups.remove(g)
    key = me.shape_keys
    if key is not None:
        ours = [kb for kb in key.key_blocks if kb.name.startswith(KEY_PREFIX)]
        _remove_curves(key, {f'key_blocks["{_esc(kb.name)}"].value' for kb in ours})
        for kb in ours:
            obj.shape_key_remove(kb)
        if (rec or {}).get("basis_added") and len(key.key_blocks) == 1:
            obj.shape_key_clear()
    if SOURCE_ATTR in me.attributes:
        _set_basis(obj, source_coordinates(obj))
    for name in (SOURCE_ATTR, DISPLACEMENT_ATTR, HEAT_ATTR):
        a = me.attributes.get(name)
        if a is not None:
            me.attributes.remove(a)
    k = me.materials.find(HEAT_MATERIAL)
    if k >= 0 and (rec or {}).get("material_added"):
        me.materials.pop(index=k)
    if BIND_RECORD in obj:
        del obj[BIND_RECORD]
    return had


def _esc(name):
    return bpy.utils.escape_identifier(name)


def _remove_curves(id_block, paths):
    ad = id_block.animation_data
    if ad is None or ad.action is None or not paths:
        return
    from bpy_extras import anim_utils

    action = ad.action
    bag = anim_utils.action_get_channelbag_for_slot(action, ad.action_slot)
    if bag is not None:
        for fc in [fc for fc in bag.fcurves if fc.data_path in paths]:
            bag.fcurves.remove(fc)
        if action.get(ACTION_TAG) and not len(bag.fcurves):
            ad.action = None
            bpy.data.actions.remove(action)


# -- writing ---------------------------------------------------------------------


def _set_basis(obj, local):
    """Make ``local`` (V, 3) the mesh's coordinates and basis; the user's
    shape keys relative to the basis move with it (their deltas stay)."""
    me = obj.data
    flat = np.ascontiguousarray(local, dtype=np.float32).ravel()
    key = me.shape_keys
    if key is not None:
        ref = key.reference_key
        old = np.empty_like(flat)
        ref.data.foreach_get("co", old)
        delta = flat - old
        for kb in key.key_blocks:
            if kb == ref:
                continue
            if kb.relative_key == ref or kb.name.startswith(KEY_PREFIX):
                co = np.empty_like(flat)
                kb.data.foreach_get("co", co)
                kb.data.foreach_set("co", co + delta)
        ref.data.foreach_set("co", flat)
    me.vertices.foreach_set("co", flat)
    me.update()


def _point_attr(me, name, kind, values, prop):
    a = me.attributes.get(name)
    if a is not None:
        me.attributes.remove(a)
    a = me.attributes.new(name, kind, "POINT")
    a.data.foreach_set(prop, np.ascontiguousarray(values, dtype=np.float32).ravel())
    return a


HEAT_PERCENTILE = 99.0
# Linear RGB stops, evenly spaced from 0 to the scale: blue, cyan, green,
# yellow, red.
HEAT_RAMP = np.array(
    [
        [0.02, 0.06, 0.60],
        [0.02, 0.45, 0.75],
        [0.10, 0.60, 0.12],
        [0.90, 0.75, 0.03],
        [0.80, 0.04, 0.02],
    ]
)


def heat_scale(d):
    """The displacement shown red: the 99th percentile of ``d`` (a few
    extreme vertices would leave everything else blue), else its largest
    value; 1 when nothing moves."""
    d = np.asarray(d, dtype=np.float64)
    if not d.size or d.max() <= 0.0:
        return 1.0
    top = float(np.percentile(d, HEAT_PERCENTILE))
    return top if top > 0.0 else float(d.max())


def heat_colours(d, top=None):
    """Linear RGBA colours of a per-vertex displacement ``d`` for the heat
    map: 0 = blue, then cyan, green, yellow, and ``top`` (default
    ``heat_scale(d)``) and above red (display only: the numbers are the core's
    ``max_displacement``, stored beside as ``DISPLACEMENT_ATTR``)."""
    d = np.asarray(d, dtype=np.float64)
    top = heat_scale(d) if top is None else float(top)
    t = np.clip(d / top, 0.0, 1.0)
    at = np.linspace(0.0, 1.0, len(HEAT_RAMP))
    rgb = np.stack([np.interp(t, at, HEAT_RAMP[:, c]) for c in range(3)], axis=1)
    return np.concatenate([rgb, np.ones((len(t), 1))], axis=1)


def heat_material():
    """The material showing ``HEAT_ATTR`` (made once, shared by bound meshes)."""
    mat = bpy.data.materials.get(HEAT_MATERIAL)
    if mat is not None:
        return mat
    mat = bpy.data.materials.new(HEAT_MATERIAL)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    bsdf = nodes.get("Principled BSDF")
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_type = "GEOMETRY"
    attr.attribute_name = HEAT_ATTR
    links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.55
    return mat


def _write_heat(obj, bound):
    me = obj.data
    d = np.asarray(bound.max_displacement(), dtype=np.float64)
    _point_attr(me, DISPLACEMENT_ATTR, "FLOAT", d, "value")
    _point_attr(me, HEAT_ATTR, "FLOAT_COLOR", heat_colours(d), "color")
    me.color_attributes.active_color = me.color_attributes[HEAT_ATTR]
    added = False
    if not len(me.materials):
        me.materials.append(heat_material())
        added = True
    return float(d.max(initial=0.0)), added


def _write_groups(obj, groups):
    """Vertex groups {name: (V,) weights}: one ``VertexGroup.add`` call per
    distinct weight (vertices a single bone holds fully share 1.0)."""
    for name, w in groups.items():
        g = obj.vertex_groups.get(name) or obj.vertex_groups.new(name=name)
        nz = np.flatnonzero(w > 0.0)
        if not len(nz):
            continue
        values, which = np.unique(w[nz], return_inverse=True)
        order = np.argsort(which, kind="stable")
        cuts = np.flatnonzero(np.diff(which[order])) + 1
        for value, idx in zip(values.tolist(), np.split(nz[order], cuts), strict=True):
            g.add(idx.tolist(), value, "REPLACE")


def _write_keys(obj, local_basis, offsets_local, values, keys, frames):
    """Shape keys relative to the basis, keyed per frame (the rig writer's
    slider rule: weights beyond Blender's ±10 scale the key instead)."""
    added = obj.data.shape_keys is None
    if added:
        obj.shape_key_add(name="Basis", from_mix=False)
    key = obj.data.shape_keys
    ad = key.animation_data
    action = ad.action if ad is not None and ad.action is not None else None
    if action is None:
        action = anim.new_action(key, f"{obj.name}_soft_tissue")
        action[ACTION_TAG] = True
    scales = []
    for k, name in enumerate(keys):
        w = values[:, k]
        c = rigwriter._key_scale(w.min(initial=0.0), w.max(initial=0.0), w)
        scales.append(c)
        kb = obj.shape_key_add(name=KEY_PREFIX + name, from_mix=False)
        kb.relative_key = key.reference_key
        co = local_basis + c * offsets_local[k]
        kb.data.foreach_set("co", co.astype(np.float32).ravel())
        w = w / c
        rigwriter._set_slider(kb, min(0.0, float(w.min())), max(1.0, float(w.max())))
        anim.write_curve(action, key, f'key_blocks["{_esc(kb.name)}"].value', 0, frames, w)
        kb.value = float(w[0])
    return scales, added


def _write_modifier(obj, arm):
    mod = obj.modifiers.new(MODIFIER, "ARMATURE")
    mod.object = arm
    mod.use_vertex_groups = True
    mod.use_bone_envelopes = False
    mod.use_deform_preserve_volume = False
    # First in the stack: the bones move the mesh before anything else.
    obj.modifiers.move(obj.modifiers.find(mod.name), 0)
    return mod


def write(context, obj, arm, inp, bound, settings, fit_id, n_frames, start, matrix=None):
    """Write a checked bind result onto ``obj`` (replacing an earlier one);
    ``matrix``: the world matrix bound with (``prepare``'s), set first."""
    n = len(obj.data.vertices)
    basis, offsets, values, keys = check_bound(bound, n, n_frames)
    if matrix is not None:
        obj.matrix_world = matrix
    # Rig space -> the object's space (points, then the linear part for offsets).
    to_local = np.linalg.inv(np.asarray(obj.matrix_world)) @ np.asarray(arm.matrix_world)
    local_basis = _transform(to_local, basis)
    lin = to_local[:3, :3]
    offsets_local = offsets @ lin.T
    source = inp.source_local
    unbind(obj)
    _point_attr(obj.data, SOURCE_ATTR, "FLOAT_VECTOR", source, "vector")
    _set_basis(obj, local_basis)
    _write_groups(obj, inp.new_groups)
    frames = start + np.arange(n_frames, dtype=np.float64)
    scales, basis_added = _write_keys(obj, local_basis, offsets_local, values, keys, frames)
    _write_modifier(obj, arm)
    top, added = _write_heat(obj, bound)
    record = {
        "rig": arm.name,
        "fit_id": fit_id,
        "rest_frame": int(settings.rest_frame),
        "compress": bool(settings.compress),
        "energy": float(settings.energy),
        "attenuate": bool(settings.attenuate),
        "weights": inp.weight_source,
        "groups": sorted(inp.new_groups),
        "keys": [KEY_PREFIX + k for k in keys],
        "key_scale": scales,
        "max_displacement": top,
        "material_added": added,
        "basis_added": basis_added,
        "components": _plain(getattr(bound, "components", {})),
        "residual": _plain(getattr(bound, "residual", {})),
        "limit": _plain(getattr(bound, "limit", {})),
    }
    obj[BIND_RECORD] = json.dumps(record)
    context.scene.frame_set(context.scene.frame_current)
    return record


def _plain(d):
    try:
        return {str(k): float(v) for k, v in dict(d).items()}
    except (TypeError, ValueError):
        return {}
