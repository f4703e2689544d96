"""The main job in headless Blender: install the built extension in a
throw-away user folder and run it on a bundled capture: import the markers,
fit the rig, export glTF (Fit Rig's export: the core's writer, the one the
``quadrig fit`` command uses, not Blender's exporter), build the stand-in
character (capsules per bone, voxel-remeshed) at the pictured frame and bind
it to the rig (Bind Character: bone-heat weights, Armature modifier, soft
tissue as keyed shape keys) and export it to glTF too, save a .blend, render
a picture (``demo_render``: per-segment skin, bones, markers, the gait, a
floor, and beside the rig the bound character coloured by its largest
soft-tissue displacement). Prints what it did.

Usage: scripts/demo [capture file [segments.json]]
Default: the bundled Qualisys walking sample tests/data/qtm_walking_hybrid_1_1.c3d
(c3d.org sample 26) with its segment map beside it (applied by the importer).
A segment map given as second argument is applied with the panel's From Map
operator: one child collection per segment; without any, the add-on finds
segments by label prefix.
Writes out/<name>.blend, out/<name>.glb, out/<name>_character.glb,
out/<name>.png and out/<name>.txt (another folder with QUADRIG_DEMO_OUT).
"""

import json
import os
import pathlib
import sys
import time

import _blender

ROOT = pathlib.Path(__file__).resolve().parents[1]


def main(argv) -> int:
    t0 = time.monotonic()
    bpy, quadrig = _blender.start("quadrig-demo-")
    import demo_render

    capture = (
        pathlib.Path(argv[0]) if argv else ROOT / "tests" / "data" / "qtm_walking_hybrid_1_1.c3d"
    )
    seg_file = pathlib.Path(argv[1]) if len(argv) > 1 else capture.with_suffix(".segments.json")
    name = capture.stem
    out = pathlib.Path(os.environ.get("QUADRIG_DEMO_OUT", ROOT / "out"))
    out.mkdir(parents=True, exist_ok=True)

    # The importer groups the markers by the segment map beside the capture
    # (<take>.segments.json); a map given on the command line is applied
    # with the panel's "From Map" operator instead.
    explicit = len(argv) > 1
    if bpy.ops.quadrig.import_markers(filepath=str(capture), segment_map=not explicit) != {
        "FINISHED"
    }:
        raise SystemExit(f"could not import {capture}")
    scene = bpy.context.scene
    coll = scene.quadrig.source
    if explicit:
        if bpy.ops.quadrig.group_by_map(filepath=str(seg_file)) != {"FINISHED"}:
            raise SystemExit(f"could not apply {seg_file}")
    if coll.children:
        print(f"segments from {seg_file.name}: one child collection each")
    fps = scene.render.fps / scene.render.fps_base
    print(
        f"imported {len(coll.all_objects)} markers from {capture.name}: frames "
        f"{scene.frame_start}..{scene.frame_end} at {fps:g} fps"
    )
    bpy.ops.quadrig.find_segments()
    for s in scene.quadrig.segments:
        print(f"  segment {s.name}: {s.marker_count} markers {s.warning}")

    gltf = out / f"{name}.glb"
    if bpy.ops.quadrig.fit(export_gltf=str(gltf)) != {"FINISHED"}:
        raise SystemExit("the fit failed")
    res = json.loads(scene.quadrig.results_json)
    lines = [f"quadrig {quadrig.__version__}: {capture.name}, rig {scene.quadrig.last_rig}"]
    for seg_name, seg in res.get("segments", {}).items():
        lines.append(
            f"  segment {seg_name:<10} {len(seg['markers'])} markers  error "
            f"{seg['error_percent']:6.3f}%  {seg['iterations']} iterations ({seg['termination']})"
            + ("" if seg["converged"] else "  (not converged)")
            + (f"  {len(seg['unsolved_frames'])} unsolved frames" if seg["unsolved_frames"] else "")
        )
    for j in res.get("joints", []):
        lines.append(
            f"  joint {j['parent']} -> {j['child']}: {j['kind']}, residual "
            f"{j['residual'] * 1000:.1f} mm over {j['frames_used']} frames"
            + ("  (degenerate)" if j["degenerate"] else "")
        )
    for w in res.get("warnings", []):
        lines.append(f"  warning: {w}")
    # Render a frame where every segment was solved, nearest the middle, with
    # two earlier ones (0.3 s apart) as faint copies: the gait.
    unsolved = set()
    for seg in res.get("segments", {}).values():
        unsolved.update(seg["unsolved_frames"])
    n = scene.frame_end - scene.frame_start + 1
    good = [i for i in range(n) if i not in unsolved] or list(range(n))
    frame = min(good, key=lambda i: abs(i - n // 2))
    step = max(1, round(0.3 * fps))
    ghosts = []
    for k in (2, 1):
        g = min(good, key=lambda i, k=k: abs(i - (frame - k * step)))
        if g < frame and g not in ghosts and abs(g - (frame - k * step)) < step // 3:
            ghosts.append(g)

    # The stand-in character, built and bound at the pictured frame.
    t1 = time.monotonic()
    scene.frame_set(scene.frame_start + frame)
    if bpy.ops.quadrig.make_standin() != {"FINISHED"}:
        raise SystemExit("could not build the stand-in character")
    character = scene.quadrig.bind_mesh
    char_glb = out / f"{name}_character.glb"
    if bpy.ops.quadrig.bind_character(export_gltf=str(char_glb)) != {"FINISHED"}:
        raise SystemExit("could not bind the stand-in character")
    bind = json.loads(character["quadrig_bind"])
    lines.append(
        f"  character {character.name}: {len(character.data.vertices)} vertices bound at frame "
        f"{scene.frame_start + frame} in {time.monotonic() - t1:.1f} s, weights from "
        f"{bind['weights']}, {len(bind['keys'])} shape keys, largest soft-tissue displacement "
        f"{1000 * bind['max_displacement']:.1f} mm"
    )
    report = "\n".join(lines)
    print(report)
    (out / f"{name}.txt").write_text(report + "\n")

    blend = out / f"{name}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))

    arm = bpy.data.objects[scene.quadrig.last_rig]
    png = out / f"{name}.png"
    t1 = time.monotonic()
    demo_render.render_showcase(
        bpy.context,
        arm,
        coll,
        str(png),
        scene.frame_start + frame,
        ghosts=[scene.frame_start + g for g in ghosts],
        walk_frames=[scene.frame_start + i for i in good[:: max(1, len(good) // 20)]],
        character=character,
    )
    print(f"rendered frame {scene.frame_start + frame} in {time.monotonic() - t1:.1f} s")
    print(f"wrote {blend}, {gltf}, {char_glb}, {png}, {out / (name + '.txt')}")
    print(f"demo took {time.monotonic() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
