"""The README's main job (``scripts/demo.py`` in headless Blender on the
bundled capture, after the extension is built): it must keep working."""

import json
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_demo_writes_blend_glb_png_and_report(tmp_path):
    env = dict(os.environ, QUADRIG_DEMO_OUT=str(tmp_path))
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "demo.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    stem = "qtm_walking_hybrid_1_1"
    mapping = json.loads((ROOT / "tests" / "data" / f"{stem}.segments.json").read_text())
    assert "imported 25 markers" in r.stdout
    report = (tmp_path / f"{stem}.txt").read_text()
    for seg in mapping:
        assert f"segment {seg} " in report
    assert report.count("  joint ") == len(mapping) - 1
    assert (tmp_path / f"{stem}.glb").read_bytes()[:4] == b"glTF"
    # The stand-in character, bound and exported by the core's writer.
    assert "  character " in report and "weights from bone heat" in report
    assert (tmp_path / f"{stem}_character.glb").read_bytes()[:4] == b"glTF"
    # The core's writer, not Blender's exporter (whose warnings these were).
    assert "has no primitives" not in r.stdout + r.stderr
    assert "Baking animation" not in r.stdout + r.stderr
    assert "(the core's writer)" in r.stdout
    assert (tmp_path / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / f"{stem}.png").stat().st_size > 50_000
    # Blender 5 saves zstd-compressed .blend files by default.
    head = (tmp_path / f"{stem}.blend").read_bytes()[:7]
    assert head == b"BLENDER" or head[:4] == b"\x28\xb5\x2f\xfd", head
