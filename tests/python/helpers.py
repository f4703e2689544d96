"""Small helpers shared by the bpy tests."""

import numpy as np


def world_vertices(bpy, obj):
    """World positions (V, 3) of an object's evaluated mesh (modifiers, shape
    keys, parenting) at the current frame."""
    deps = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(deps)
    me = ev.to_mesh()
    co = np.empty(3 * len(me.vertices))
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    m = np.array(ev.matrix_world)
    return co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
