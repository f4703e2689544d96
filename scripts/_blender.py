"""Headless Blender for the scripts (``demo.py``, ``render_cmu.py``): bpy with
a throw-away user folder (set before ``import bpy``, so no real profile is
touched), an empty scene, and the built extension (``dist/quadrig-*.zip``,
from ``scripts/build-addon``) installed and enabled."""

import glob
import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def start(prefix="quadrig-"):
    """(bpy, quadrig) with the extension installed; ``demo_render`` importable."""
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix=prefix)
    import bpy

    sys.path.insert(0, str(ROOT / "scripts"))
    zips = sorted(glob.glob(str(ROOT / "dist" / "quadrig-*.zip")))
    if not zips:
        raise SystemExit("dist/quadrig-*.zip not found: run scripts/build-addon first")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.extensions.package_install_files(
        filepath=zips[-1], repo="user_default", enable_on_install=True
    )
    import quadrig

    print(f"quadrig {quadrig.__version__} installed in Blender {bpy.app.version_string}")
    return bpy, quadrig
