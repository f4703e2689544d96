"""Bulk keyframe writing for Blender 5.0 slotted actions.

Every curve is written in one go: ``keyframe_points.add(n)`` then
``foreach_set`` of the coordinates and the interpolation, never one
``keyframe_insert`` per frame.
"""

import numpy as np

# Keyframe.interpolation / handle type enum values (RNA order, checked in bpy 5.0).
INTERPOLATION = {"CONSTANT": 0, "LINEAR": 1, "BEZIER": 2}
_AUTO_CLAMPED = 4


def new_action(id_block, name, tag=None):
    """A new action assigned to ``id_block`` (an Object, Key, ...). ``tag``
    is stored as the ``quadrig_fit_id`` custom property, so the action can be
    found and removed with the rest of a rig."""
    import bpy

    action = bpy.data.actions.new(name)
    if tag is not None:
        action["quadrig_fit_id"] = tag
    ad = id_block.animation_data or id_block.animation_data_create()
    ad.action = action
    return action


def write_curve(
    action, id_block, data_path, index, frames, values, interpolation="LINEAR", group=""
):
    """Key ``values`` at ``frames`` on ``id_block.<data_path>[index]``.

    Frames with a NaN value are left unkeyed. Returns the F-curve, or None
    when nothing was keyed."""
    frames = np.asarray(frames, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    ok = ~np.isnan(values)
    n = int(ok.sum())
    if n == 0:
        return None
    fc = action.fcurve_ensure_for_datablock(id_block, data_path, index=index, group_name=group)
    pts = fc.keyframe_points
    if len(pts):
        pts.clear()
    pts.add(n)
    # Keyframes are float32 in Blender; float32 buffers take foreach_set's fast path.
    co = np.empty(2 * n, dtype=np.float32)
    co[0::2] = frames[ok]
    co[1::2] = values[ok]
    pts.foreach_set("co", co)
    pts.foreach_set("interpolation", np.full(n, INTERPOLATION[interpolation], dtype=np.int32))
    if interpolation == "BEZIER":
        handles = np.full(n, _AUTO_CLAMPED, dtype=np.int32)
        pts.foreach_set("handle_left_type", handles)
        pts.foreach_set("handle_right_type", handles)
    fc.update()
    return fc


def write_vector(action, id_block, data_path, frames, values, interpolation="LINEAR", group=""):
    """Key every component of an (F, C) array of values (one curve per column)."""
    values = np.asarray(values, dtype=np.float64)
    return [
        write_curve(action, id_block, data_path, k, frames, values[:, k], interpolation, group)
        for k in range(values.shape[1])
    ]


def read_curve(fcurve):
    """(frames, values) of an F-curve's keyframes, as float64 arrays."""
    n = len(fcurve.keyframe_points)
    co = np.empty(2 * n, dtype=np.float32)
    fcurve.keyframe_points.foreach_get("co", co)
    co = co.astype(np.float64)
    return co[0::2], co[1::2]
