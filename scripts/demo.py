"""The main job in headless Blender: install the built extension in a
throw-away user folder and run it on a bundled capture: import the markers,
fit the rig, export glTF, render a preview, save a .blend. Prints what it did.

Usage: scripts/demo [capture file]   (default: the STA ground-truth walking trial)
Writes into out/.
"""

import glob
import json
import os
import pathlib
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]


def shared_dir() -> pathlib.Path:
    env = os.environ.get("QUADRIG_SHARED")
    for cand in (env, ROOT.parent / "shared", "/work/shared"):
        if cand and pathlib.Path(cand, "data").is_dir():
            return pathlib.Path(cand)
    raise SystemExit("the shared data folder (../shared/data) was not found; set QUADRIG_SHARED")


def main(argv) -> int:
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="quadrig-demo-")
    import bpy

    zips = sorted(glob.glob(str(ROOT / "dist" / "quadrig-*.zip")))
    if not zips:
        raise SystemExit("dist/quadrig-*.zip not found: run scripts/build-addon first")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.extensions.package_install_files(
        filepath=zips[-1], repo="user_default", enable_on_install=True
    )
    import quadrig

    print(f"quadrig {quadrig.__version__} installed in Blender {bpy.app.version_string}")
    capture = (
        pathlib.Path(argv[0])
        if argv
        else shared_dir() / "data" / "groundtruth" / "sta_OTTAWA_walking.trc"
    )
    out = ROOT / "out"
    out.mkdir(exist_ok=True)

    bpy.ops.quadrig.import_markers(filepath=str(capture))
    scene = bpy.context.scene
    coll = scene.quadrig.source
    fps = scene.render.fps / scene.render.fps_base
    print(
        f"imported {len(coll.objects)} markers from {capture.name}: frames "
        f"{scene.frame_start}..{scene.frame_end} at {fps:g} fps"
    )
    bpy.ops.quadrig.find_segments()
    for s in scene.quadrig.segments:
        print(f"  segment {s.name}: {s.marker_count} markers {s.warning}")

    gltf = out / "quadrig_rig.glb"
    bpy.ops.quadrig.fit(export_gltf=str(gltf))
    res = json.loads(scene.quadrig.results_json)
    print(f"rig {scene.quadrig.last_rig}, glTF {gltf}")
    for name, seg in res.get("segments", {}).items():
        print(
            f"  {name}: error {seg.get('error_percent')}%, {seg.get('iterations')} iterations, "
            f"converged {seg.get('converged')}"
        )
    for j in res.get("joints", []):
        print(
            f"  joint {j.get('parent')} -> {j.get('child')}: {j.get('kind')}, "
            f"residual {j.get('residual')}"
        )

    bpy.ops.quadrig.render_preview(filepath=str(out / "quadrig_preview.png"), resolution=512)
    blend = out / "quadrig_demo.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    print(f"preview {out / 'quadrig_preview.png'}, scene {blend}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
