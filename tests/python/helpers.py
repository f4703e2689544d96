"""Small helpers shared by the tests (bpy and the module)."""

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


# -- an articulated body (quadrig.Animation), built in numpy ----------------------

# (name, parent, joint, offset, tail) in metres, Z up: the fixture of
# tests/common/articulated.rs scaled to metres.
ARTICULATED_BONES = [
    ("pelvis", None, "free", (0, 0, 0), (0, 0, 0.12)),
    ("spine", 0, "spherical", (0, 0, 0.12), (0, 0.01, 0.18)),
    ("chest", 1, "spherical", (0, 0.01, 0.18), (0, 0, 0.2)),
    ("head", 2, "spherical", (0, 0, 0.2), (0, 0.02, 0.22)),
    ("upperarm_l", 2, "spherical", (-0.18, 0, 0.16), (-0.28, 0, 0)),
    ("forearm_l", 4, "hinge", (-0.28, 0, 0), (-0.25, 0, 0)),
    ("upperarm_r", 2, "spherical", (0.18, 0, 0.16), (0.28, 0, 0)),
    ("thigh_r", 0, "spherical", (0.09, 0, -0.06), (0, 0, -0.42)),
    ("shank_r", 7, "hinge", (0, 0, -0.42), (0, 0, -0.4)),
    ("foot_r", 8, "spherical", (0, 0, -0.4), (0, 0.15, -0.04)),
    ("thigh_l", 0, "spherical", (-0.09, 0, -0.06), (0, 0, -0.42)),
    ("shank_l", 10, "hinge2", (0, 0, -0.42), (0, 0, -0.4)),
]


def _axis_angle_quat(axis, angle):
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def articulated_arrays(frames=20):
    """Keyword arguments of ``quadrig.Animation`` for the 12-bone body: known
    local rotations following each joint model, a root walking along +x."""
    names = [b[0] for b in ARTICULATED_BONES]
    axes = np.zeros((len(names), 2, 3))
    axes[5, 0] = (0, 1, 0)  # elbow
    axes[8, 0] = (1, 0, 0)  # knee
    axes[11] = [(1, 0, 0), (0, 1, 0)]  # two-dof knee
    rot = np.zeros((frames, len(names), 4))
    for i in range(frames):
        for b, (_, _, joint, _, _) in enumerate(ARTICULATED_BONES):
            t = 0.13 * i + 0.7 * b
            if joint in ("free", "spherical"):
                v = np.array(
                    [0.6 * np.sin(1.1 * t), 0.4 * np.cos(0.7 * t + 0.3), 0.9 * np.sin(0.5 * t)]
                )
                rot[i, b] = _axis_angle_quat(v, np.linalg.norm(v))
            elif joint == "hinge":
                rot[i, b] = _axis_angle_quat(axes[b, 0], 0.2 + 1.1 * abs(np.sin(t)))
            else:
                rot[i, b] = quat_mul(
                    _axis_angle_quat(axes[b, 0], 0.9 * abs(np.sin(t))),
                    _axis_angle_quat(axes[b, 1], 0.15 * np.cos(t)),
                )
    k = np.arange(frames)
    root = np.stack([0.012 * k, 0.03 * np.sin(0.2 * k), 0.95 + 0.02 * np.cos(0.4 * k)], axis=1)
    return {
        "names": names,
        "parents": [b[1] for b in ARTICULATED_BONES],
        "joints": [b[2] for b in ARTICULATED_BONES],
        "offsets": np.array([b[3] for b in ARTICULATED_BONES], dtype=np.float64),
        "tails": np.array([b[4] for b in ARTICULATED_BONES], dtype=np.float64),
        "rotations": rot,
        "root_translation": root,
        "axes": axes,
    }


def articulated_markers():
    """(label, bone, offset) triples: markers on the pelvis, thighs, shanks."""
    out = []
    for bone, n in (("pelvis", 4), ("thigh_r", 3), ("shank_r", 3), ("thigh_l", 3)):
        for k in range(n):
            a = 2.1 * k + len(bone)
            out.append(
                (
                    f"{bone}_M{k}",
                    bone,
                    np.array([0.06 * np.cos(a), 0.05 * np.sin(a), 0.01 - 0.04 * k]),
                )
            )
    return out


def write_trc(path, positions, labels, first_frame=1, rate=100.0):
    """A TRC file of ``positions`` (F, M, 3) in mm, NaN as empty cells."""
    rows = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames",
        f"{rate:g}\t{rate:g}\t{positions.shape[0]}\t{len(labels)}\tmm\t{rate:g}\t{first_frame}"
        f"\t{positions.shape[0]}",
        "Frame#\tTime\t" + "\t\t\t".join(labels),
        "\t\t" + "\t".join(f"X{k + 1}\tY{k + 1}\tZ{k + 1}" for k in range(len(labels))),
    ]
    for f in range(positions.shape[0]):
        vals = "\t".join("" if np.isnan(v) else f"{v:.5f}" for v in positions[f].ravel())
        rows.append(f"{first_frame + f}\t{f / rate:.5f}\t{vals}")
    path.write_text("\n".join(rows) + "\n")
    return path
