"""Write a fitted rig (contract B: a plain dict from ``body.rig(...)``) into
Blender: an armature with one bone per rig bone, keyed pose bones, and one
mesh per segment parented to its bone with one shape key per deformation
mode. Only copies numbers; every transform comes from the core.

Blender conventions used (checked by tests/python/test_addon_rig.py):
- ``EditBone.matrix`` is the bone frame -> armature space at rest (y = head -> tail);
  ``use_connect`` where the core marks a bone ``connected`` (head on the parent's
  tail: the articulated rig of ``quadrig.Animation.rig``); Blender then ignores a
  connected bone's location, and the core gives none (``basis_location`` None);
- pose_bone.matrix = parent_pose @ (parent_rest^-1 @ rest) @ basis, where basis is
  Translation(location) @ rotation_quaternion; the core computes location/rotation;
- an object parented to a bone (parent_type 'BONE') is attached at the bone *tail*:
  world = armature_world @ pose_bone.matrix @ Translation(0, length, 0)
          @ matrix_parent_inverse @ matrix_basis,
  so matrix_parent_inverse = Translation(0, -length, 0) makes it the bone frame;
- shape keys are relative to "Basis": mesh = basis + sum_k value_k * (key_k - basis),
  with value clamped to [slider_min, slider_max] (itself within [-10, 10]).
"""

import json

import bpy
import numpy as np
from mathutils import Matrix

from . import anim

FIT_ID = "quadrig_fit_id"
HINGE_CONSTRAINT = "QuadRig hinge"
_SLIDER_LIMIT = 10.0  # Blender's hard range of ShapeKey.slider_min/max
_MIN_BONE_LENGTH = 1e-4  # Blender deletes zero-length bones when leaving edit mode


class RigError(ValueError):
    """A rig dict that does not follow the contract."""


def _arr(x, shape, what):
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        raise RigError(f"{what}: expected shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise RigError(f"{what}: contains NaN or infinite values")
    return a


def validate_rig(rig):
    """Check keys, shapes and indices of a rig dict before anything is
    written. Returns the number of frames."""
    try:
        return _validate(rig)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        if isinstance(e, RigError):
            raise
        raise RigError(f"rig dict: missing or malformed entry {e}") from None


def _validate(rig):
    n = int(rig["frames"])
    bones = rig["bones"]
    meshes = rig["meshes"]
    if not bones:
        raise RigError("rig has no bones")
    names = set()
    for i, b in enumerate(bones):
        name = b["name"]
        if name in names:
            raise RigError(f"duplicate bone name {name!r}")
        names.add(name)
        p = b.get("parent")
        if p is not None and not 0 <= int(p) < i:
            raise RigError(f"bone {name!r}: parent {p} must be an earlier bone")
        if b.get("joint", "root") not in ("root", "universal", "hinge"):
            raise RigError(f"bone {name!r}: unknown joint {b['joint']!r}")
        _arr(b["head"], (3,), f"bone {name!r} head")
        _arr(b["tail"], (3,), f"bone {name!r} tail")
        _arr(b["rest"], (4, 4), f"bone {name!r} rest")
        if b.get("connected") and p is None:
            raise RigError(f"bone {name!r}: connected but has no parent")
        if b.get("basis_location") is None:
            if not b.get("connected"):
                raise RigError(
                    f"bone {name!r}: basis_location missing on a bone that is not connected"
                )
        else:
            _arr(b["basis_location"], (n, 3), f"bone {name!r} basis_location")
        _arr(b["basis_rotation"], (n, 4), f"bone {name!r} basis_rotation")
    for m in meshes:
        mname = m["name"]
        if not 0 <= int(m["bone"]) < len(bones):
            raise RigError(f"mesh {mname!r}: bone index {m['bone']} out of range")
        v = np.asarray(m["vertices"], dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or not np.isfinite(v).all():
            raise RigError(f"mesh {mname!r}: vertices must be a finite (V, 3) array")
        nv = v.shape[0]
        f = np.asarray(m.get("faces", []))
        if f.size and (f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= nv):
            raise RigError(f"mesh {mname!r}: faces must be (T, 3) indices below {nv}")
        _arr(m["offset"], (4, 4), f"mesh {mname!r} offset")
        k = len(m.get("key_names", []))
        if k:
            _arr(m["key_deltas"], (k, nv, 3), f"mesh {mname!r} key_deltas")
            _arr(m["key_min"], (k,), f"mesh {mname!r} key_min")
            _arr(m["key_max"], (k,), f"mesh {mname!r} key_max")
            _arr(m["weights"], (n, k), f"mesh {mname!r} weights")
        if m.get("stretch") is not None:
            _arr(m["stretch"], (n,), f"mesh {mname!r} stretch")
    return n


# -- finding and removing a previous rig -----------------------------------------


def rig_ids(fit_id):
    """Every data-block written for ``fit_id``: (objects, collections, actions)."""
    objs = [o for o in bpy.data.objects if o.get(FIT_ID) == fit_id]
    colls = [c for c in bpy.data.collections if c.get(FIT_ID) == fit_id]
    acts = [a for a in bpy.data.actions if a.get(FIT_ID) == fit_id]
    return objs, colls, acts


def find_rig(fit_id):
    """The armature object of the rig written for ``fit_id``, or None."""
    objs, _, _ = rig_ids(fit_id)
    arms = [o for o in objs if o.type == "ARMATURE"]
    return arms[0] if arms else None


def remove_rig(fit_id):
    """Remove the objects, their armature/mesh data (with shape keys), the
    actions and the collection of the rig written for ``fit_id``. Nothing
    else is touched. Returns the number of objects removed."""
    objs, colls, acts = rig_ids(fit_id)
    datas = [o.data for o in objs if o.data is not None]
    for o in objs:
        bpy.data.objects.remove(o)
    for d in datas:
        if d.users == 0:
            if isinstance(d, bpy.types.Mesh):
                bpy.data.meshes.remove(d)
            elif isinstance(d, bpy.types.Armature):
                bpy.data.armatures.remove(d)
    for a in acts:
        bpy.data.actions.remove(a)
    for c in colls:
        bpy.data.collections.remove(c)
    return len(objs)


# -- writing -------------------------------------------------------------------------


def _esc(name):
    return bpy.utils.escape_identifier(name)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def report_json(report):
    """The fit report as a JSON string (numpy values converted, NaN -> null)."""
    return json.dumps(_jsonable(report or {}))


def _ensure_object_mode(context):
    obj = context.view_layer.objects.active
    if obj is not None and obj.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")


def _build_bones(context, arm_obj, bones):
    """Edit bones from the rest matrices; returns {name: length in Blender}."""
    view_layer = context.view_layer
    previous = view_layer.objects.active
    view_layer.objects.active = arm_obj
    with context.temp_override(active_object=arm_obj, object=arm_obj):
        bpy.ops.object.mode_set(mode="EDIT")
        ebs = arm_obj.data.edit_bones
        made = []
        for b in bones:
            length = float(np.linalg.norm(np.subtract(b["tail"], b["head"])))
            eb = ebs.new(b["name"])
            eb.head = (0.0, 0.0, 0.0)
            eb.tail = (0.0, max(length, _MIN_BONE_LENGTH), 0.0)
            eb.matrix = Matrix(np.asarray(b["rest"], dtype=np.float64).tolist())
            eb.use_connect = False
            made.append(eb)
        for b, eb in zip(bones, made, strict=True):
            if b.get("parent") is not None:
                eb.parent = made[int(b["parent"])]
                # The core says the head is on the parent's tail (RigBone.connected).
                eb.use_connect = bool(b.get("connected", False))
        bpy.ops.object.mode_set(mode="OBJECT")
    if previous is not None and previous.name in view_layer.objects:
        view_layer.objects.active = previous
    return {b.name: b.length for b in arm_obj.data.bones}


def set_hinge_limits(arm_obj, enforce):
    """Mute (default) or unmute the hinge Limit Rotation constraints."""
    for pb in arm_obj.pose.bones:
        c = pb.constraints.get(HINGE_CONSTRAINT)
        if c is not None:
            c.mute = not enforce


def _add_hinge_limit(pb, enforce):
    # A hinge turns about its bone X axis only: lock local Y and Z rotation.
    # Muted by default: the keyed motion is the measured one, and an active limit
    # would move the bone away from it wherever the measured joint is not a
    # perfect hinge. "Enforce hinge limits" unmutes it (for hand animation).
    c = pb.constraints.new("LIMIT_ROTATION")
    c.name = HINGE_CONSTRAINT
    c.owner_space = "LOCAL"
    c.use_limit_y = True
    c.use_limit_z = True
    c.min_y = c.max_y = c.min_z = c.max_z = 0.0
    c.mute = not enforce


def _key_pose(arm_obj, bones, frames, fit_id, names, base):
    action = anim.new_action(arm_obj, f"{base}_motion", fit_id)
    names.append((action, f"{base}_motion"))
    for b in bones:
        pb = arm_obj.pose.bones[b["name"]]
        pb.rotation_mode = "QUATERNION"
        path = f'pose.bones["{_esc(b["name"])}"]'
        rot = np.asarray(b["basis_rotation"], dtype=np.float64)
        anim.write_vector(
            action, arm_obj, path + ".rotation_quaternion", frames, rot, group=b["name"]
        )
        pb.rotation_quaternion = rot[0]
        # Connected bones have no location channel (None from the core).
        if b.get("basis_location") is not None:
            loc = np.asarray(b["basis_location"], dtype=np.float64)
            anim.write_vector(action, arm_obj, path + ".location", frames, loc, group=b["name"])
            pb.location = loc[0]


def _key_scale(k_min, k_max, w):
    """Factor c so that weights / c fit Blender's [-10, 10] slider range (1 if
    they already do); the key delta is multiplied by c, so the shape is exact."""
    lim = max(abs(k_min), abs(k_max), float(np.abs(w).max(initial=0.0)))
    return lim / _SLIDER_LIMIT if lim > _SLIDER_LIMIT else 1.0


def _set_slider(kb, lo, hi):
    # Set max first (it must stay above min), then min, then max again.
    kb.slider_max = hi
    kb.slider_min = lo
    kb.slider_max = hi


def _write_mesh(coll, arm_obj, m, bone_name, bone_length, frames, fit_id, report, names):
    verts = np.asarray(m["vertices"], dtype=np.float64)
    faces = np.asarray(m.get("faces", []), dtype=np.int64).reshape(-1, 3)
    me = bpy.data.meshes.new(m["name"])
    me.from_pydata(verts.tolist(), [], faces.tolist())
    me.update()
    obj = bpy.data.objects.new(m["name"], me)
    names += [(me, m["name"]), (obj, m["name"])]
    obj[FIT_ID] = fit_id
    coll.objects.link(obj)
    obj.parent = arm_obj
    obj.parent_type = "BONE"
    obj.parent_bone = bone_name
    obj.matrix_parent_inverse = Matrix.Translation((0.0, -bone_length, 0.0))
    obj.rotation_mode = "QUATERNION"
    obj.matrix_basis = Matrix(np.asarray(m["offset"], dtype=np.float64).tolist())
    seg = (report or {}).get("segments", {}).get(m["name"])
    if seg is not None and seg.get("error_percent") is not None:
        obj["quadrig_error_percent"] = float(seg["error_percent"])
    obj["quadrig_markers"] = list(m.get("marker_labels", []))

    if m.get("stretch") is not None:
        action = anim.new_action(obj, f"{m['name']}_stretch", fit_id)
        names.append((action, f"{m['name']}_stretch"))
        anim.write_curve(action, obj, "scale", 2, frames, np.asarray(m["stretch"]))
        obj.scale[2] = float(m["stretch"][0])

    key_names = list(m.get("key_names", []))
    if not key_names:
        return obj
    obj.shape_key_add(name="Basis", from_mix=False)
    deltas = np.asarray(m["key_deltas"], dtype=np.float64)
    weights = np.asarray(m["weights"], dtype=np.float64)
    kmin = np.asarray(m["key_min"], dtype=np.float64)
    kmax = np.asarray(m["key_max"], dtype=np.float64)
    key = me.shape_keys
    key.name = f"{m['name']}_keys"
    names.append((key, f"{m['name']}_keys"))
    action = anim.new_action(key, f"{m['name']}_weights", fit_id)
    names.append((action, f"{m['name']}_weights"))
    scales = []
    for k, name in enumerate(key_names):
        c = _key_scale(kmin[k], kmax[k], weights[:, k])
        scales.append(c)
        kb = obj.shape_key_add(name=name, from_mix=False)
        kb.data.foreach_set("co", (verts + c * deltas[k]).astype(np.float32).ravel())
        w = weights[:, k] / c
        # The slider range also covers the keyed weights: Blender clamps the value.
        _set_slider(kb, min(kmin[k] / c, w.min()), max(kmax[k] / c, w.max()))
        anim.write_curve(action, key, f'key_blocks["{_esc(name)}"].value', 0, frames, w)
        kb.value = float(w[0])
    obj["quadrig_key_scale"] = scales
    return obj


def write_rig(context, rig, report, source_collection, fit_id, frame_start=None, enforce=False):
    """Create (or replace) the rig of ``source_collection``: a collection and an
    armature object both named ``<source>_rig`` and one mesh per segment.

    rig: contract B dict; report: ``body.to_dict()`` (stored as JSON);
    fit_id: the id marking every data-block of this rig, so a re-run removes
    exactly these (``remove_rig``); frame i of the rig is scene frame
    ``frame_start + i`` (default the scene start). Returns the armature object.
    """
    return build_pending(
        context, rig, report, source_collection, fit_id, frame_start, enforce
    ).commit()


class PendingRig:
    """A rig written beside the old one under a pending id (``build_pending``).
    ``commit()`` removes the old rig and gives the new one its final names and
    id; ``discard()`` removes the new one. Either leaves one rig in the scene."""

    def __init__(self, context, arm_obj, fit_id, names, start):
        self.context, self.arm_obj, self.fit_id = context, arm_obj, fit_id
        self.names, self.start = names, start
        self.pending = f"pending:{fit_id}"

    def commit(self):
        scene = self.context.scene
        remove_rig(self.fit_id)
        for id_block, name in self.names:
            id_block.name = name
        for id_block in sum(rig_ids(self.pending), []):
            id_block[FIT_ID] = self.fit_id
        self.arm_obj["quadrig_frame_start"] = int(self.start)
        scene.frame_set(scene.frame_current)
        return self.arm_obj

    def discard(self):
        remove_rig(self.pending)


def build_pending(context, rig, report, source_collection, fit_id, frame_start=None, enforce=False):
    """Write the rig of ``write_rig`` under a pending id next to the old rig,
    which stays as it is until ``commit()``; a failure half way removes what
    was written (the scene is as it was) and raises. Returns a ``PendingRig``."""
    n = validate_rig(rig)
    scene = context.scene
    start = scene.frame_start if frame_start is None else frame_start
    frames = start + np.arange(n, dtype=np.float64)
    base = f"{source_collection.name}_rig"
    _ensure_object_mode(context)
    pending = f"pending:{fit_id}"
    names = []
    try:
        arm_obj = _build(
            context, rig, report, source_collection, pending, frames, base, names, enforce
        )
    except Exception:
        remove_rig(pending)
        raise
    return PendingRig(context, arm_obj, fit_id, names, start)


def _build(context, rig, report, source, fit_id, frames, base, names, enforce):
    scene = context.scene
    coll = bpy.data.collections.new(base)
    coll[FIT_ID] = fit_id
    scene.collection.children.link(coll)
    arm_data = bpy.data.armatures.new(base)
    arm_data.display_type = "STICK"
    arm_obj = bpy.data.objects.new(base, arm_data)
    names += [(coll, base), (arm_data, base), (arm_obj, base)]
    arm_obj[FIT_ID] = fit_id
    arm_obj["quadrig_source"] = source.name
    arm_obj["quadrig_report"] = report_json(report)
    coll.objects.link(arm_obj)

    bones = rig["bones"]
    lengths = _build_bones(context, arm_obj, bones)
    for b in bones:
        if b.get("joint") == "hinge":
            _add_hinge_limit(arm_obj.pose.bones[b["name"]], enforce)
    _key_pose(arm_obj, bones, frames, fit_id, names, base)
    for m in rig["meshes"]:
        bone_name = bones[int(m["bone"])]["name"]
        _write_mesh(coll, arm_obj, m, bone_name, lengths[bone_name], frames, fit_id, report, names)
    return arm_obj
