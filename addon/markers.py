"""Read marker trajectories from animated empties, in bulk.

A marker is an empty whose location is keyed; a frame where the marker has
no key counts as missing. Keyframes are read with ``foreach_get``, never by
stepping the scene frame by frame.
"""

import numpy as np
from bpy_extras import anim_utils


def location_fcurves(obj):
    """The three location fcurves of an object's action, or None."""
    ad = obj.animation_data
    if ad is None or ad.action is None:
        return None
    bag = anim_utils.action_get_channelbag_for_slot(ad.action, ad.action_slot)
    if bag is None:
        return None
    curves = [bag.fcurves.find("location", index=k) for k in range(3)]
    return curves if all(curves) else None


def marker_empties(collection):
    """Empties of a collection (and its children) with keyed locations, by name."""
    objs = [o for o in collection.all_objects if o.type == "EMPTY" and location_fcurves(o)]
    return sorted(objs, key=lambda o: o.name)


def sample_markers(objects, frame_start, frame_end):
    """(F, P, 3) float64 world positions over [frame_start, frame_end], NaN
    where a marker has no key at that frame."""
    n_frames = frame_end - frame_start + 1
    out = np.full((n_frames, len(objects), 3), np.nan)
    for p, obj in enumerate(objects):
        curves = location_fcurves(obj)
        for k, fc in enumerate(curves):
            n = len(fc.keyframe_points)
            co = np.empty(2 * n)
            fc.keyframe_points.foreach_get("co", co)
            frames = np.rint(co[0::2]).astype(np.int64) - frame_start
            ok = (frames >= 0) & (frames < n_frames)
            out[frames[ok], p, k] = co[1::2][ok]
        # Only whole samples count: a frame missing any coordinate is missing.
        bad = np.isnan(out[:, p, :]).any(axis=1)
        out[bad, p, :] = np.nan
        if obj.parent is not None:
            # world = parent world · parent inverse · location (parent assumed static)
            m = np.array(obj.parent.matrix_world @ obj.matrix_parent_inverse)
            out[:, p, :] = out[:, p, :] @ m[:3, :3].T + m[:3, 3]
    return out
