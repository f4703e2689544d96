"""The main job in headless Blender: install the built extension in a
throw-away user folder and run it on a bundled capture. Grows with the
product; prints what it did."""

import glob
import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main() -> int:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="quadrig-demo-")
    import bpy

    zips = sorted(glob.glob(str(ROOT / "dist" / "quadrig-*.zip")))
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.extensions.package_install_files(
        filepath=zips[-1], repo="user_default", enable_on_install=True
    )
    import quadrig

    print(f"quadrig {quadrig.__version__} installed in Blender {bpy.app.version_string}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
