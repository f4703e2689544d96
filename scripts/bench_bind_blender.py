"""Benchmark of the whole Bind Character operator in headless Blender (#15),
not part of the test suite.

Installs the built extension (dist/quadrig-*.zip, `scripts/build-addon`) in
a throw-away user folder, imports CMU 01_01 (2,751 frames at 120 Hz), fits
it with the panel's defaults, builds the stand-in character at the middle
frame (the voxel size sets the vertex count: `--voxels` per median bone
length; 20 is the add-on's default, 16,450 vertices here; 14 gives ~8,000
and 35 ~50,000) and runs
`bpy.ops.quadrig.bind_character` on it, printing each stage's wall time
(the add-on's functions wrapped with timers here, the add-on unchanged),
then the same mesh again with the weights as its own vertex groups (the
user's-groups path). Then the evaluated playback: `scene.frame_set` over
`--playback` frames with the character's evaluated mesh fetched from the
depsgraph each frame, in frames per second, for the whole scene and with
parts switched off (the character hidden, its keys muted, its Armature
modifier off, or everything but the character and its armature hidden:
with its keys, as plain skinning, as the bare mesh; then the character
with each kind of the other objects, the markers or the rig's segment
meshes, shown again), so the cost of shape keys, armature and the rest of
the scene can be told apart. It prints the vertex groups per vertex too
(the Armature modifier's work per vertex).

    .venv/bin/python scripts/bench_bind_blender.py [--voxels 14 35] [--playback 240] [--zip Z]
        [--method segments|body]

The add-on imports the first `quadrig` on sys.path: with the venv's own
install (`pip install dist/wheel/...`) that one, whatever the zip holds;
to measure another build, put its unpacked wheel first with PYTHONPATH.
"""

from __future__ import annotations

import argparse
import functools
import glob
import json
import os
import pathlib
import sys
import tempfile
import time
from collections import defaultdict

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from bench import shared  # noqa: E402

STAGES = (
    "skin_weights",
    "_auto_weights",
    "_heat_weights",
    "_decimated_copy",
    "_transfer_weights",
    "read_group_weights",
    "non_manifold_edges",
    "run_core",
    "write",
    "unbind",
    "_set_basis",
    "_write_groups",
    "_write_keys",
    "_write_modifier",
    "_write_heat",
)


class Timers:
    """Wall time per wrapped function of a module (cumulative, with calls)."""

    def __init__(self):
        self.total = defaultdict(float)
        self.calls = defaultdict(int)

    def wrap(self, module, names):
        for name in names:
            fn = getattr(module, name, None)
            if fn is None or getattr(fn, "_bench_wrapped", False):
                continue

            def timed(*a, _fn=fn, _name=name, **k):
                t0 = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    self.total[_name] += time.perf_counter() - t0
                    self.calls[_name] += 1

            functools.update_wrapper(timed, fn)
            timed._bench_wrapped = True
            setattr(module, name, timed)

    def reset(self):
        self.total.clear()
        self.calls.clear()

    def show(self, indent="    "):
        for name in STAGES:
            if name in self.total:
                n = self.calls[name]
                print(f"{indent}{name:<20} {self.total[name]:7.2f} s  ({n} call{'s' * (n > 1)})")


def playback(bpy, scene, obj, frames):
    """Frames per second of frame_set with the evaluated mesh fetched."""
    deps = bpy.context.evaluated_depsgraph_get()
    scene.frame_set(frames[0])
    t0 = time.perf_counter()
    n = 0
    for f in frames:
        scene.frame_set(f)
        ev = obj.evaluated_get(deps)
        n += len(ev.data.vertices)
    dt = time.perf_counter() - t0
    assert n == len(frames) * len(obj.data.vertices)
    return len(frames) / dt


def playback_split(bpy, scene, obj, frames):
    key = obj.data.shape_keys
    ours = [kb for kb in key.key_blocks if kb.name.startswith("QR ")] if key else []
    mod = obj.modifiers.get("QuadRig Armature")
    out = {"scene": playback(bpy, scene, obj, frames)}
    # Each key restricted to its segment's vertex group (Blender then
    # weighs every vertex by the group: the loop still runs over all).
    for kb in ours:
        seg = kb.name[3:].split(":")[0]
        if seg in obj.vertex_groups:
            kb.vertex_group = seg
    out["keys in segment groups"] = playback(bpy, scene, obj, frames)
    for kb in ours:
        kb.vertex_group = ""
    for kb in ours:
        kb.mute = True
    out["keys muted"] = playback(bpy, scene, obj, frames)
    mod.show_viewport = False
    out["keys muted, armature off"] = playback(bpy, scene, obj, frames)
    for kb in ours:
        kb.mute = False
    out["armature off"] = playback(bpy, scene, obj, frames)
    mod.show_viewport = True
    obj.hide_viewport = True
    out["character hidden"] = playback(bpy, scene, obj, frames)
    obj.hide_viewport = False
    # The character and its armature alone: markers and rig meshes hidden.
    others = [
        o for o in scene.objects if o is not obj and o.type != "ARMATURE" and not o.hide_viewport
    ]
    for o in others:
        o.hide_viewport = True
    out["only character + armature"] = playback(bpy, scene, obj, frames)
    # Blender's own floor for this mesh: plain skinning (our keys muted),
    # then the bare mesh (armature off as well), nothing else evaluated.
    for kb in ours:
        kb.mute = True
    out["only character, keys muted"] = playback(bpy, scene, obj, frames)
    mod.show_viewport = False
    out["only character, bare mesh"] = playback(bpy, scene, obj, frames)
    mod.show_viewport = True
    for kb in ours:
        kb.mute = False
    kinds = defaultdict(list)
    for o in others:
        kinds[o.type].append(o)
    for kind, objs in kinds.items():
        for o in objs:
            o.hide_viewport = False
        out[f"character + {len(objs)} {kind}"] = playback(bpy, scene, obj, frames)
        for kb in ours:
            kb.mute = True
        out[f"character + {len(objs)} {kind}, keys muted"] = playback(bpy, scene, obj, frames)
        for kb in ours:
            kb.mute = False
        for o in objs:
            o.hide_viewport = True
    for o in others:
        o.hide_viewport = False
    out["scene again"] = playback(bpy, scene, obj, frames)
    return out


def compare_heat(bpy, qr, obj, arm, body, rest):
    """Bone heat on the whole mesh against the weights the bind wrote."""
    import numpy as np

    segs = list(body.segment_names)
    bones = [b.name for b in arm.data.bones]
    bpy.context.scene.frame_set(rest)
    t0 = time.perf_counter()
    full = qr.binding._auto_weights(bpy.context, obj, arm, "ARMATURE_AUTO")
    dt = time.perf_counter() - t0
    full = full[:, [bones.index(s) for s in segs]]
    got = qr.binding.read_group_weights(obj, segs)

    def norm(w):
        t = w.sum(axis=1, keepdims=True)
        return np.divide(w, t, out=np.zeros_like(w), where=t > 0)

    full, got = norm(full), norm(got)
    moved = np.abs(full - got).sum(axis=1) / 2
    same = (full.argmax(axis=1) == got.argmax(axis=1)).mean()
    print(
        f"  bone heat on all {len(obj.data.vertices)} vertices: {dt:.2f} s; against it the "
        f"weights bound have the same dominant segment on {100 * same:.1f} % of vertices, "
        f"weight moved mean {moved.mean():.4f}, 95th percentile "
        f"{np.percentile(moved, 95):.4f}, max {moved.max():.4f}"
    )


def own_groups_copy(bpy, qr, obj):
    """A copy of the bound ``obj`` that keeps its weights as the user's own
    vertex groups and nothing else of the bind (its source coordinates)."""
    copy = obj.copy()
    copy.data = obj.data.copy()
    copy.name = obj.name + "_own_groups"
    bpy.context.scene.collection.objects.link(copy)
    del copy[qr.binding.BIND_RECORD]  # the groups become the user's
    copy.data.shape_keys.animation_data_clear()  # the action is shared with obj's
    qr.binding.unbind(copy)
    return copy


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--voxels", type=float, nargs="+", default=[14.0, 35.0])
    ap.add_argument("--zip", help="the extension to install (default: dist/quadrig-*.zip)")
    ap.add_argument("--playback", type=int, default=240, help="frames per playback run")
    ap.add_argument("--frames", type=int, default=0, help="fit only the first N frames")
    ap.add_argument("--no-own-groups", action="store_true")
    ap.add_argument("--exact", action="store_true", help="exact keys (18 per segment)")
    ap.add_argument(
        "--method", choices=("segments", "body"), default="segments", help="Fit Rig's Skeleton"
    )
    ap.add_argument(
        "--compare-heat",
        action="store_true",
        help="also bone heat on the whole mesh, compared with the weights bound",
    )
    args = ap.parse_args()

    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="quadrig-bench-")
    import bpy
    import numpy as np

    zips = [args.zip] if args.zip else sorted(glob.glob(str(ROOT / "dist" / "quadrig-*.zip")))
    if not zips:
        raise SystemExit("dist/quadrig-*.zip not found: run scripts/build-addon first")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.extensions.package_install_files(
        filepath=zips[-1], repo="user_default", enable_on_install=True
    )
    import importlib

    qr = importlib.import_module("bl_ext.user_default.quadrig")
    timers = Timers()
    timers.wrap(qr.binding, STAGES)

    path = shared() / "data" / "c3d" / "cmu_01_01.c3d"
    assert bpy.ops.quadrig.import_markers(filepath=str(path)) == {"FINISHED"}
    scene = bpy.context.scene
    if args.frames:
        scene.frame_end = scene.frame_start + args.frames - 1
    scene.quadrig.method = args.method
    t0 = time.perf_counter()
    assert bpy.ops.quadrig.fit() == {"FINISHED"}
    t_fit = time.perf_counter() - t0
    arm = bpy.data.objects[scene.quadrig.last_rig]
    body = qr.fitting.body_of(bpy.context, arm)
    rate = scene.render.fps / scene.render.fps_base
    print(
        f"CMU 01_01 in Blender {bpy.app.version_string}: {body.frames} frames at {rate:g} Hz, "
        f"{len(body.segment_names)} segments, Fit Rig {t_fit:.1f} s; "
        f"threads {os.environ.get('RAYON_NUM_THREADS', os.cpu_count())}"
    )
    import quadrig

    # bpy runs in this interpreter: a quadrig on sys.path (the venv's, or
    # PYTHONPATH) is the one the add-on imports, not the extension's wheel.
    print(f"core module: {quadrig.__file__}")
    start, end = scene.frame_start, scene.frame_end
    rest = (start + end) // 2
    n_play = min(args.playback, end - start + 1)
    play_frames = list(range(start, start + n_play))
    lengths = [pb.length for pb in arm.pose.bones if pb.length > 1e-6]
    for k in args.voxels:
        scene.frame_set(rest)
        t0 = time.perf_counter()
        obj = qr.standin.build_standin(
            bpy.context, arm, voxel_size=float(np.median(lengths)) / k, name=f"standin_{k:g}"
        )
        t_st = time.perf_counter() - t0
        nv = len(obj.data.vertices)
        print(f"\nstand-in, {k:g} voxels per median bone: {nv} vertices (built in {t_st:.1f} s)")
        timers.reset()
        t0 = time.perf_counter()
        assert bpy.ops.quadrig.bind_character(
            mesh=obj.name, rig=arm.name, compress=not args.exact
        ) == {"FINISHED"}
        t_op = time.perf_counter() - t0
        rec = json.loads(obj[qr.binding.BIND_RECORD])
        print(
            f"  Bind Character: {t_op:.2f} s, weights from {rec['weights']}, "
            f"{len(rec['keys'])} keys"
        )
        timers.show()
        per_vertex = np.array([len(v.groups) for v in obj.data.vertices])
        print(
            f"  vertex groups per vertex: mean {per_vertex.mean():.2f}, "
            f"max {per_vertex.max()}, {100 * (per_vertex > 4).mean():.1f} % above 4"
        )
        if args.compare_heat:
            compare_heat(bpy, qr, obj, arm, body, rest)
        fps = playback_split(bpy, scene, obj, play_frames)
        print(f"  playback over {n_play} frames (take {rate:g} Hz), frames/s:")
        for what, v in fps.items():
            print(f"    {what:<26} {v:7.1f}  ({1000.0 / v:6.1f} ms/frame)")
        if args.no_own_groups:
            continue
        own = own_groups_copy(bpy, qr, obj)
        obj.hide_viewport = True
        scene.frame_set(rest)
        timers.reset()
        t0 = time.perf_counter()
        assert bpy.ops.quadrig.bind_character(mesh=own.name, rig=arm.name) == {"FINISHED"}
        t_op = time.perf_counter() - t0
        rec = json.loads(own[qr.binding.BIND_RECORD])
        print(
            f"  Bind Character, the mesh's own groups: {t_op:.2f} s, weights from {rec['weights']}"
        )
        timers.show()
        own.hide_viewport = True


if __name__ == "__main__":
    main()
