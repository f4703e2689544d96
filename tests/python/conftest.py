"""Shared fixtures: paths, real bpy with the built extension installed in a
throw-away user folder, and a clean scene per test."""

import glob
import os
import pathlib
import tempfile

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def shared_dir() -> pathlib.Path:
    """../shared beside the project (QUADRIG_SHARED overrides)."""
    env = os.environ.get("QUADRIG_SHARED")
    for cand in (env, ROOT.parent / "shared", "/work/shared"):
        if cand and pathlib.Path(cand, "data").is_dir():
            return pathlib.Path(cand)
    raise RuntimeError("the shared data folder (../shared/data) was not found; set QUADRIG_SHARED")


@pytest.fixture(scope="session")
def shared() -> pathlib.Path:
    return shared_dir()


@pytest.fixture(scope="session")
def extension_zip() -> pathlib.Path:
    zips = sorted(glob.glob(str(ROOT / "dist" / "quadrig-*.zip")))
    if not zips:
        raise RuntimeError("dist/quadrig-*.zip not found: run scripts/build-addon first")
    return pathlib.Path(zips[-1])


_USER_RESOURCES = tempfile.mkdtemp(prefix="quadrig-blender-user-")


@pytest.fixture(scope="session")
def bpy_module():
    """bpy, imported once per test process, with a private user folder so
    tests never touch a real Blender profile."""
    os.environ["BLENDER_USER_RESOURCES"] = _USER_RESOURCES
    import bpy

    return bpy


def _repo_directory(bpy):
    return bpy.utils.user_resource("EXTENSIONS", path="user_default")


@pytest.fixture(scope="session")
def addon(bpy_module, extension_zip):
    """The built extension installed and enabled; uninstalled at the end."""
    bpy = bpy_module
    bpy.ops.wm.read_homefile(use_empty=True)
    res = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True
    )
    assert res == {"FINISHED"}, res
    assert hasattr(bpy.types, "QUADRIG_OT_check_markers"), "add-on did not register"
    yield bpy
    res = bpy.ops.extensions.package_uninstall(
        repo_directory=_repo_directory(bpy), pkg_id="quadrig"
    )
    assert res == {"FINISHED"}, res
    assert not hasattr(bpy.types, "QUADRIG_OT_check_markers"), "add-on still registered"
    assert not os.path.exists(os.path.join(_repo_directory(bpy), "quadrig"))


@pytest.fixture
def scene(addon):
    """A clean, empty scene with the add-on enabled."""
    bpy = addon
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


@pytest.fixture(scope="session")
def qr(addon):
    """The installed add-on package (``bl_ext.user_default.quadrig``), for
    calling its pure bpy functions directly."""
    import importlib

    return importlib.import_module("bl_ext.user_default.quadrig")


# -- a synthetic rig (contract B), built in numpy ---------------------------------


def quat_matrix(q):
    """3x3 rotation of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rigid(q, t):
    m = np.eye(4)
    m[:3, :3] = quat_matrix(np.asarray(q, dtype=np.float64))
    m[:3, 3] = t
    return m


def synthetic_rig(frames=5, seed=7, name="markers"):
    """A root bone and a hinge child, with rest and pose matrices consistent
    with the keyed basis values under Blender's formula
    pose = parent_pose @ (parent_rest^-1 @ rest) @ basis, and two meshes
    (5 vertices with faces on the root, a 4-point cloud with stretch on the
    child), 3 shape keys each with non-trivial weights."""
    rng = np.random.default_rng(seed)
    n = frames
    rest0 = rigid(rng.normal(size=4), [0.1, -0.2, 0.9])
    rest1 = rigid(rng.normal(size=4), [0.3, 0.1, 0.5])
    len0, len1 = 0.35, 0.42
    loc0 = rng.normal(scale=0.2, size=(n, 3))
    rot0 = rng.normal(size=(n, 4))
    rot0 /= np.linalg.norm(rot0, axis=1, keepdims=True)
    angle = np.linspace(0.1, 1.2, n)
    loc1 = np.zeros((n, 3))
    rot1 = np.stack([np.cos(angle / 2), np.sin(angle / 2), 0 * angle, 0 * angle], axis=1)
    pose0 = np.array([rest0 @ rigid(rot0[i], loc0[i]) for i in range(n)])
    pose1 = np.array(
        [pose0[i] @ np.linalg.inv(rest0) @ rest1 @ rigid(rot1[i], loc1[i]) for i in range(n)]
    )

    def bone(bname, parent, joint, rest, length, pose, loc, rot):
        return {
            "name": bname,
            "parent": parent,
            "joint": joint,
            "head": rest[:3, 3].copy(),
            "tail": rest[:3, 3] + length * rest[:3, 1],
            "rest": rest,
            "pose": pose,
            "basis_location": loc,
            "basis_rotation": rot,
        }

    def mesh(mname, b, nv, faces, stretch):
        verts = rng.normal(scale=0.1, size=(nv, 3))
        deltas = rng.normal(scale=0.02, size=(3, nv, 3))
        weights = rng.uniform(-1.5, 2.5, size=(n, 3))
        return {
            "name": mname,
            "bone": b,
            "offset": rigid(rng.normal(size=4), rng.normal(scale=0.05, size=3)),
            "vertices": verts,
            "faces": np.asarray(faces, dtype=np.int64).reshape(-1, 3),
            "marker_labels": [f"{mname}_M{k}" for k in range(nv)],
            "key_names": ["gamma_11", "gamma_12", "gamma_13"],
            "key_deltas": deltas,
            "key_min": weights.min(axis=0) - 0.25,
            "key_max": weights.max(axis=0) + 0.25,
            "weights": weights,
            "stretch": stretch,
        }

    return {
        "name": name,
        "rate": 100.0,
        "frames": n,
        "unit_to_metres": 1.0,
        "bones": [
            bone("pelvis", None, "root", rest0, len0, pose0, loc0, rot0),
            bone("thigh", 0, "hinge", rest1, len1, pose1, loc1, rot1),
        ],
        "meshes": [
            mesh("pelvis", 0, 5, [[0, 1, 2], [1, 3, 4]], None),
            mesh("thigh", 1, 4, [], 1.0 + 0.1 * np.sin(np.arange(n))),
        ],
    }


def expected_world(rig, m, i):
    """World vertices of mesh dict ``m`` at rig frame i (the contract formula)."""
    pose = rig["bones"][m["bone"]]["pose"][i]
    s = 1.0 if m["stretch"] is None else m["stretch"][i]
    v = m["vertices"] + np.tensordot(m["weights"][i], m["key_deltas"], axes=1)
    v = v * np.array([1.0, 1.0, s])
    mm = pose @ m["offset"]
    return v @ mm[:3, :3].T + mm[:3, 3]


def synthetic_report(rig):
    return {
        "segments": {
            m["name"]: {
                "error_percent": 1.5 + k,
                "iterations": 10 + k,
                "converged": True,
                "markers": m["marker_labels"],
                "unsolved_frames": [],
            }
            for k, m in enumerate(rig["meshes"])
        },
        "joints": [
            {
                "parent": "pelvis",
                "child": "thigh",
                "kind": "hinge",
                "residual": 0.002,
                "degenerate": False,
            }
        ],
        "root": "pelvis",
        "warnings": [],
    }


@pytest.fixture
def rigdata():
    """Builders for synthetic rigs: ``rigdata.rig()``, ``rigdata.world(rig, mesh, i)``,
    ``rigdata.report(rig)``."""

    class _R:
        rig = staticmethod(synthetic_rig)
        world = staticmethod(expected_world)
        report = staticmethod(synthetic_report)

    return _R
