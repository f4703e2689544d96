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


class FakeModalOp:
    """Stands in for a running ``QUADRIG_OT_fit`` (headless bpy cannot run a
    modal operator): the class's methods, bound to this object."""

    def __init__(self, op_cls, job):
        self._op_cls, self._job, self._timer = op_cls, job, None
        self.reports = []

    def report(self, kind, msg):
        self.reports.append((kind, msg))

    def modal(self, context, event_type, value="PRESS"):
        import types

        event = types.SimpleNamespace(type=event_type, value=value)
        return self._op_cls.modal(self, context, event)

    def __getattr__(self, name):
        return getattr(self._op_cls, name).__get__(self)


def datablock_counts(bpy):
    """Number of data-blocks of every kind in bpy.data."""
    kinds = (
        "actions armatures cameras collections images lights materials meshes objects "
        "scenes shape_keys texts worlds node_groups"
    ).split()
    return {k: len(getattr(bpy.data, k)) for k in kinds}


def demo_glb(path, up_axis="Z", frames=24, name="demo"):
    """A real rig as glTF for the tests that need one: a fitted synthetic
    leg (pelvis, thigh, shank; quadratic) written by the core's writer.
    Returns the body."""
    import quadrig

    c = quadrig.synthetic_chain(kind="leg", frames=frames, soft_tissue_mm=5.0, noise=0.2, seed=3)
    body = quadrig.fit_body(c["positions"], c["labels"], units="mm")
    body.export_gltf(str(path), name=name, rate=c["rate"], up_axis=up_axis)
    return body
