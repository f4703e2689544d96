"""Shared fixtures: paths, real bpy with the built extension installed in a
throw-away user folder, and a clean scene per test."""

import glob
import os
import pathlib
import tempfile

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
