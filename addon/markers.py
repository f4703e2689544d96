"""Read marker trajectories from Blender data, in bulk.

Two kinds of marker sources are read:

- empties whose location is keyed (as made by this add-on's importer or by
  hand); a frame where the marker has no key counts as missing;
- *marker armatures*: an armature with one bone per marker whose pose bone
  locations are keyed (as made by the io_anim_c3d importer add-on).

Keyframes are read with ``foreach_get``, never by stepping the scene frame by
frame. Parents are assumed static over the frame range (their transform is
taken at the current frame).

Placeholders: a keyed frame whose three location values are all exactly 0.0
is read as missing (``PLACEHOLDER``): exporters key (0, 0, 0) for a gap
(C3D's convention for an invalid point, often on frames also keyed hidden),
while a measured marker never sits at the origin to the last bit. The
callers report how many were dropped (``placeholder_warnings``).
"""

import re

import numpy as np
from bpy_extras import anim_utils
from mathutils import Matrix

# The subject's measurements a marker collection carries (ID property set
# by the importer from ``Capture.subject``: C3D PROCESSING, e.g. LKneeWidth
# in mm), for ``fit_body(subject=...)``.
SUBJECT_KEY = "quadrig_subject"


def subject_of(id_block):
    """The subject's measurements stored on a marker source (name → float),
    or None when it has none."""
    stored = id_block.get(SUBJECT_KEY) if id_block is not None else None
    if not stored:
        return None
    return {str(k): float(v) for k, v in stored.to_dict().items()}


# Labels that mocap software gives to markers it could not identify:
# empty, "*12" (Vicon), "M017"/"M17" (generic numbered), "Unlabeled 3" (Qualisys).
_UNLABELED = re.compile(r"^(\s*|\*\d*|M\d+|unlabel(l)?ed.*|uname\*?\d*)$", re.IGNORECASE)


def is_unlabeled(label):
    """True for labels that name no real marker (see ``_UNLABELED``)."""
    return bool(_UNLABELED.match(label or ""))


def marker_label(obj):
    """The capture label of a marker empty: the stored ``quadrig_label`` (the
    object name may carry a ``.001`` suffix), else the object name."""
    label = obj.get("quadrig_label")
    return str(label) if label else obj.name


def channelbag(id_block):
    """The channelbag of the action slot animating ``id_block``, or None."""
    ad = id_block.animation_data
    if ad is None or ad.action is None:
        return None
    return anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)


def location_fcurves(obj):
    """The three location fcurves of an object's action, or None."""
    bag = channelbag(obj)
    if bag is None:
        return None
    curves = [bag.fcurves.find("location", index=k) for k in range(3)]
    return curves if all(curves) else None


def marker_empties(collection, recursive=True):
    """Empties of a collection (and, if ``recursive``, its children) with keyed
    locations, sorted by name; modeled markers imported from a file (tagged
    ``quadrig_kind``: computed positions, not measurements) are left out."""
    objs = collection.all_objects if recursive else collection.objects
    objs = [
        o for o in objs if o.type == "EMPTY" and "quadrig_kind" not in o and location_fcurves(o)
    ]
    return sorted(objs, key=lambda o: o.name)


PLACEHOLDER = (0.0, 0.0, 0.0)


def _keys(fc):
    """(frames, values) of an fcurve's keyframes, float64."""
    n = len(fc.keyframe_points)
    # float32 like Blender's keyframes: foreach_get's fast path.
    co = np.empty(2 * n, dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    co = co.astype(np.float64)
    return co[0::2], co[1::2]


def _keyed_rows(curves, frame_start, n_frames):
    """(n_frames, 3) keyed values of three fcurves as keyed (NaN unkeyed)."""
    out = np.full((n_frames, 3), np.nan)
    for k, fc in enumerate(curves):
        if fc is None:
            continue
        frames, values = _keys(fc)
        frames = np.rint(frames).astype(np.int64) - frame_start
        ok = (frames >= 0) & (frames < n_frames)
        out[frames[ok], k] = values[ok]
    return out


def _placeholders(rows):
    """(F,) True where a keyed frame is the (0, 0, 0) placeholder."""
    return (rows == 0.0).all(axis=1)


def _sample_curves(curves, frame_start, n_frames):
    """(n_frames, 3) keyed values of three fcurves, NaN where any is unkeyed
    or the frame is a placeholder (module doc)."""
    out = _keyed_rows(curves, frame_start, n_frames)
    # Only whole samples count: a frame missing any coordinate is missing.
    out[np.isnan(out).any(axis=1) | _placeholders(out)] = np.nan
    return out


def _source_curves(source):
    """[(label, three location fcurves)] of a collection's marker empties or a
    marker armature's bones."""
    import bpy

    if isinstance(source, bpy.types.Collection):
        return [(marker_label(o), location_fcurves(o)) for o in marker_empties(source)]
    if isinstance(source, bpy.types.Object) and source.type == "ARMATURE":
        bag = channelbag(source)
        return [(n, _bone_location_curves(bag, n)) for n in marker_bones(source)]
    return []


def keyed_range(source):
    """(first, last) whole frames keyed on any marker of ``source`` (a
    collection or a marker armature), or None when nothing is keyed."""
    lo, hi = np.inf, -np.inf
    for _, curves in _source_curves(source):
        for fc in curves:
            if fc is not None and len(fc.keyframe_points):
                frames, _ = _keys(fc)
                lo, hi = min(lo, frames.min()), max(hi, frames.max())
    if lo > hi:
        return None
    return int(np.floor(lo)), int(np.ceil(hi))


def placeholder_counts(source, frame_start, frame_end):
    """{label: number of (0, 0, 0) placeholder frames in the range}, for the
    markers that have any."""
    n_frames = frame_end - frame_start + 1
    out = {}
    for label, curves in _source_curves(source):
        n = int(_placeholders(_keyed_rows(curves, frame_start, n_frames)).sum())
        if n:
            out[label] = n
    return out


def placeholder_warnings(source, frame_start, frame_end):
    """The warning (a list of one, or empty) that placeholder frames were read
    as missing, naming the markers."""
    counts = placeholder_counts(source, frame_start, frame_end)
    if not counts:
        return []
    shown = ", ".join(f"{lab} ({n})" for lab, n in sorted(counts.items())[:8])
    more = " ..." if len(counts) > 8 else ""
    return [
        f"{sum(counts.values())} keyed frames of {len(counts)} markers at exactly (0, 0, 0) "
        f"read as missing (an exporter's placeholder for a gap): {shown}{more}"
    ]


def parent_matrix(obj):
    """World matrix of the space an object's ``location`` is given in (the
    parent part of ``matrix_world``), at the current frame."""
    parent = obj.parent
    if parent is None:
        return Matrix.Identity(4)
    if obj.parent_type == "BONE" and parent.type == "ARMATURE" and obj.parent_bone:
        pb = parent.pose.bones.get(obj.parent_bone)
        if pb is not None:
            # Bone parenting attaches at the bone tail.
            tail = Matrix.Translation((0.0, pb.bone.length, 0.0))
            return parent.matrix_world @ pb.matrix @ tail @ obj.matrix_parent_inverse
    return parent.matrix_world @ obj.matrix_parent_inverse


def _to_world(xyz, m):
    m = np.array(m)
    return xyz @ m[:3, :3].T + m[:3, 3]


def sample_markers(objects, frame_start, frame_end):
    """(F, P, 3) float64 world positions over [frame_start, frame_end], NaN
    where a marker has no key at that frame."""
    n_frames = frame_end - frame_start + 1
    out = np.full((n_frames, len(objects), 3), np.nan)
    for p, obj in enumerate(objects):
        xyz = _sample_curves(location_fcurves(obj), frame_start, n_frames)
        if obj.parent is not None:
            xyz = _to_world(xyz, parent_matrix(obj))
        out[:, p, :] = xyz
    return out


# -- marker armatures ---------------------------------------------------------


def _bone_location_curves(bag, name):
    path = f'pose.bones["{name}"].location'
    return [bag.fcurves.find(path, index=k) for k in range(3)]


def marker_bones(arm_obj):
    """Names of the bones of a marker armature that have keyed locations,
    sorted. Bones with a parent are skipped (their heads move with it)."""
    bag = channelbag(arm_obj)
    if bag is None:
        return []
    names = [
        b.name
        for b in arm_obj.data.bones
        if b.parent is None and any(_bone_location_curves(bag, b.name))
    ]
    return sorted(names)


def is_marker_armature(obj):
    """An armature with at least one unparented bone whose location is keyed."""
    return obj is not None and obj.type == "ARMATURE" and bool(marker_bones(obj))


def sample_marker_armature(arm_obj, frame_start, frame_end, names=None):
    """(labels, (F, P, 3) world head positions) of a marker armature's bones.

    The head of an unparented pose bone with only its location keyed is
    ``rest_head + rest_rotation @ location`` in armature space; keys are read
    from the fcurves, the rest from the bones, no frame stepping. Frames where
    a bone's location is unkeyed are NaN."""
    names = marker_bones(arm_obj) if names is None else list(names)
    bag = channelbag(arm_obj)
    n_frames = frame_end - frame_start + 1
    out = np.full((n_frames, len(names), 3), np.nan)
    world = arm_obj.matrix_world
    for p, name in enumerate(names):
        loc = _sample_curves(_bone_location_curves(bag, name), frame_start, n_frames)
        bone = arm_obj.data.bones[name]
        out[:, p, :] = _to_world(loc, world @ bone.matrix_local)
    return names, out


def gap_fraction(positions):
    """(P,) fraction of frames where each marker is missing."""
    if positions.shape[0] == 0:
        return np.zeros(positions.shape[1])
    return np.isnan(positions).any(axis=2).mean(axis=0)
