"""The README's picture of the whole-body fit, in headless Blender: install the
built extension in a throw-away user folder, import the CMU database's take
01_01 (41 markers, 120 Hz) with the add-on, run Fit Rig with Skeleton: Body
(``bpy.ops.quadrig.fit(method="body")``: one connected armature of the CMU
marker set's 15 bones) over a part of the take, and render one frame of the
armature with the captured markers (``demo_render.render_showcase``,
Workbench: a skin per bone, the bones as sticks with a ball at each joint,
the markers as white dots, two earlier frames as faint copies, a floor).

Usage: scripts/demo --cmu [--frames START END] [--at FRAME] [--out PATH]
(or ``python scripts/render_cmu.py ...`` with the wheel and extension built).
Frames are the file's frame numbers (the importer keeps them: 40..2790 for
01_01). Default: the whole take (since 22 Dec 2026, session 14; before,
its first 300 frames, too few to place the left elbow: the fit carried
it 290 mm from LELB, and named it in a warning, `kinematic::drift`), the
picture at the take's 150th frame (189 for 01_01; ``--at``, else the
middle of ``--frames``), written to docs/cmu_body.png; the CMU file is read
from the shared data folder (``../shared/data/c3d``, ``QUADRIG_SHARED``).
Prints the skeleton, the fit and the render times.
"""

import argparse
import os
import pathlib
import sys
import time

import _blender

ROOT = pathlib.Path(__file__).resolve().parents[1]
SIZE = (720, 504)
# The picture's frame by default: the take's 150th (module docs).
DEFAULT_AT = 150


def main(argv) -> int:
    ap = argparse.ArgumentParser(prog="scripts/demo --cmu", description=__doc__.split("\n")[0])
    ap.add_argument("--frames", nargs=2, type=int, default=None, metavar=("START", "END"))
    ap.add_argument("--at", type=int, default=None, metavar="FRAME")
    ap.add_argument("--out", default=str(ROOT / "docs" / "cmu_body.png"))
    ap.add_argument("--capture", default=None, help="default: <shared>/data/c3d/cmu_01_01.c3d")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    bpy, _ = _blender.start("quadrig-cmu-")
    import demo_render

    # The shared data as the tests find it: QUADRIG_SHARED, else ../shared.
    shared = pathlib.Path(os.environ.get("QUADRIG_SHARED") or ROOT.parent / "shared")
    capture = pathlib.Path(args.capture or shared / "data" / "c3d" / "cmu_01_01.c3d")
    if bpy.ops.quadrig.import_markers(filepath=str(capture), segment_map=False) != {"FINISHED"}:
        raise SystemExit(f"could not import {capture}")
    scene = bpy.context.scene
    coll = scene.quadrig.source
    first, last = scene.frame_start, scene.frame_end
    start, end = args.frames or (first, last)
    start, end = max(start, first), min(end, last)
    if start > end:
        raise SystemExit(f"frames {args.frames} miss the take's {first}..{last}")
    scene.frame_start, scene.frame_end = start, end
    fps = scene.render.fps / scene.render.fps_base
    print(
        f"imported {len(coll.all_objects)} markers from {capture.name} (frames {first}..{last} "
        f"at {fps:g} fps); fitting frames {start}..{end}"
    )
    t1 = time.monotonic()
    if bpy.ops.quadrig.fit(method="body") != {"FINISHED"}:
        raise SystemExit("the fit failed")
    arm = bpy.data.objects[scene.quadrig.last_rig]
    sk = quadrig_skeleton(bpy, arm)
    print(f"Fit Rig (Skeleton: Body) in {time.monotonic() - t1:.1f} s: {sk}")
    connected = [b.name for b in arm.data.bones if b.use_connect]
    print(f"  {len(arm.data.bones)} bones, connected: {', '.join(connected)}")

    # The picture's frame, with two earlier ones (0.3 s apart) as faint copies.
    if args.at is not None:
        frame = args.at
    elif args.frames:
        frame = (start + end) // 2
    else:
        frame = first + DEFAULT_AT - 1
    if not start <= frame <= end:
        raise SystemExit(f"--at {frame} is outside the fitted frames {start}..{end}")
    step = max(1, round(0.3 * fps))
    ghosts = [g for g in (frame - 2 * step, frame - step) if g >= start]
    # The camera faces the motion of the 2.5 s around the picture.
    lo, hi = max(start, frame - 150), min(end, frame + 150)
    t1 = time.monotonic()
    out = pathlib.Path(args.out)
    demo_render.render_showcase(
        bpy.context,
        arm,
        coll,
        str(out),
        frame,
        ghosts=ghosts,
        walk_frames=list(range(lo, hi + 1, max(1, (hi - lo) // 20))),
        size=SIZE,
    )
    print(
        f"rendered frame {frame} in {time.monotonic() - t1:.1f} s: {out} "
        f"({out.stat().st_size // 1024} KB)"
    )
    print(f"took {time.monotonic() - t0:.1f} s")
    return 0


def quadrig_skeleton(bpy, arm):
    """One line about the fitted skeleton: source, bones, LM termination."""
    import importlib

    fitting = importlib.import_module("bl_ext.user_default.quadrig.fitting")
    body = fitting.body_of(bpy.context, arm)
    sk = body.skeleton
    return (
        f"{sk['source']}, {len(sk['bones'])} bones, {sk['iterations']} LM iterations "
        f"({sk['termination']}), "
        f"bone RMS {min(x for x in sk['bone_rms'] if x == x) * 1000:.1f}–"
        f"{max(x for x in sk['bone_rms'] if x == x) * 1000:.1f} mm"
    )


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
