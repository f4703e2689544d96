"""Hostile input through the Python module (issue 13): non-regular files,
damaged TRC text, absurd rates and coordinates, oversized synthetic takes,
and atomic writes under a file-size limit. Bad files are built in tmp
folders; reads that could hang (FIFOs) and writes under RLIMIT_FSIZE run in
a child process with a timeout."""

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import quadrig
from helpers import demo_glb

DATA = Path(__file__).resolve().parents[1] / "data"
INT_C3D = DATA / "c3dorg_eb015pi_intel_int.c3d"
TIMEOUT = 60


def child(code: str, *args: str, limit: int | None = None) -> subprocess.CompletedProcess:
    """Run `code` in a fresh interpreter (argv[1:] = args), optionally
    under RLIMIT_FSIZE = `limit` bytes; a hang fails after TIMEOUT s."""

    def pre():
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
        preexec_fn=pre,
    )


READ_IN_CHILD = """
import sys, quadrig
try:
    quadrig.read(sys.argv[1])
except ValueError as e:
    print("ValueError:", e)
except OSError as e:
    print("OSError:", e)
else:
    print("read")
"""


def special(tmp: Path, kind: str) -> Path:
    if kind.startswith("fifo"):
        p = tmp / ("pipe." + kind.split("_")[1])
        os.mkfifo(p)
    elif kind.startswith("zero"):
        p = tmp / ("zero." + kind.split("_")[1])
        p.symlink_to("/dev/zero")
    elif kind == "dir_c3d":
        p = tmp / "folder.c3d"
        p.mkdir()
    elif kind == "link_to_fifo":
        os.mkfifo(tmp / "real_pipe")
        p = tmp / "pipe_link.trc"
        p.symlink_to(tmp / "real_pipe")
    else:
        raise AssertionError(kind)
    return p


@pytest.mark.parametrize(
    "kind, words",
    [
        ("fifo_trc", "is a FIFO (named pipe), not a capture file"),
        ("fifo_c3d", "is a FIFO (named pipe), not a capture file"),
        ("zero_c3d", "is a device, not a capture file"),
        ("zero_trc", "is a device, not a capture file"),
        ("dir_c3d", "is a directory, not a capture file"),
        ("link_to_fifo", "is a FIFO"),
    ],
)
def test_non_regular_files_are_refused_without_hanging(tmp_path, kind, words):
    path = special(tmp_path, kind)
    r = child(READ_IN_CHILD, str(path))
    assert r.returncode == 0, r.stderr
    out = r.stdout.strip()
    assert out.startswith("ValueError:") and words in out and path.name in out, out


@pytest.mark.parametrize("name", ["empty.c3d", "empty.trc"])
def test_empty_files(tmp_path, name):
    p = tmp_path / name
    p.write_bytes(b"")
    with pytest.raises(ValueError, match=f"{name}: file is empty"):
        quadrig.read(p)


def test_missing_file_is_oserror_naming_it(tmp_path):
    with pytest.raises(OSError, match="nothing.trc"):
        quadrig.read(tmp_path / "nothing.trc")


def trc_text(values: str = "100\t100\t3\t3\tmm", rows: str | None = None) -> str:
    if rows is None:
        rows = "".join(
            f"{f}\t{f / 100}\t" + "\t".join(str(10 * f + k) for k in range(1, 10)) + "\n"
            for f in (1, 2, 3)
        )
    return (
        "PathFileType\t4\t(X/Y/Z)\tt.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
        f"{values}\n"
        "Frame#\tTime\tA\t\t\tB\t\t\tC\t\t\n"
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\tX3\tY3\tZ3\n\n"
        f"{rows}"
    )


def write(tmp: Path, text: str, name: str = "t.trc", encoding: str = "utf-8") -> Path:
    p = tmp / name
    p.write_bytes(text.encode(encoding))
    return p


def test_trc_middle_marker_dropped_is_an_error_naming_the_line(tmp_path):
    text = trc_text().replace("24\t25\t26\t", "")
    with pytest.raises(ValueError, match=r"t\.trc: line 8: row has 8 fields, fewer than the 11"):
        quadrig.read(write(tmp_path, text))


@pytest.mark.parametrize(
    "variant",
    ["bom", "crlf", "bom_crlf", "utf-8-sig"],
)
def test_trc_bom_and_crlf_read_as_plain(tmp_path, variant):
    plain = quadrig.read(write(tmp_path, trc_text(), "plain.trc"))
    if variant == "utf-8-sig":
        p = write(tmp_path, trc_text(), encoding="utf-8-sig")
    else:
        text = trc_text()
        if "crlf" in variant:
            text = text.replace("\n", "\r\n")
        if "bom" in variant:
            text = "\ufeff" + text
        p = write(tmp_path, text)
    c = quadrig.read(p)
    np.testing.assert_array_equal(c.positions, plain.positions)
    assert c.labels == ["A", "B", "C"] and c.warnings == []


@pytest.mark.parametrize(
    "frames, words",
    [
        ((1, 3, 2), "frame 3 after 1"),
        ((1, 1, 2), "frame 1 after 1"),
        ((5, 6, 9), "frame 9 after 6"),
    ],
)
def test_trc_frame_numbers_out_of_order_are_warned(tmp_path, frames, words):
    rows = "".join(
        f"{f}\t{i / 100}\t" + "\t".join(str(k) for k in range(1, 10)) + "\n"
        for i, f in enumerate(frames)
    )
    c = quadrig.read(write(tmp_path, trc_text(rows=rows)))
    assert c.positions.shape == (3, 3, 3) and c.first_frame == frames[0]
    assert any(words in w and "do not count up by one" in w for w in c.warnings), c.warnings


@pytest.mark.parametrize("rate", ["0", "-1", "1e-30", "1e9", "NaN", "inf"])
def test_trc_absurd_rates_are_rejected(tmp_path, rate):
    p = write(tmp_path, trc_text(values=f"{rate}\t100\t3\t3\tmm"))
    with pytest.raises(ValueError, match=r"t\.trc: line 3: .*DataRate"):
        quadrig.read(p)


@pytest.mark.parametrize("value", ["1e308", "-1e308", "2e7", "inf", "1e309"])
def test_trc_absurd_coordinates_are_missing_with_a_warning(tmp_path, value):
    text = trc_text().replace("\t24\t", f"\t{value}\t")
    c = quadrig.read(write(tmp_path, text))
    pos = c.positions
    assert np.isnan(pos[1, 1]).all()
    assert np.isfinite(pos[1, 0]).all() and np.isfinite(pos[1, 2]).all()
    assert np.isfinite(pos[[0, 2]]).all()
    assert c.warnings, "a warning says why the sample is missing"


def test_c3d_with_flipped_scale_sign_reads_as_before(tmp_path):
    good = INT_C3D.read_bytes()
    want = quadrig.read(INT_C3D)
    # POINT:SCALE is the only float parameter equal to the header scale.
    header_scale = good[12:16]
    start = (good[0] - 1) * 512
    at = good.index(b"SCALE", start)
    at = good.index(header_scale, at)
    flipped = bytearray(good)
    flipped[at + 3] ^= 0x80  # sign bit (little-endian float)
    p = tmp_path / "flipped.c3d"
    p.write_bytes(bytes(flipped))
    c = quadrig.read(p)
    np.testing.assert_array_equal(c.positions, want.positions)
    assert any("disagree in sign" in w and "int16" in w for w in c.warnings), c.warnings


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: quadrig.synthetic_cube(frames=10**8), "synthetic cube: 100000000 frames"),
        (lambda: quadrig.synthetic_cube(frames=0), "at least 1"),
        (
            lambda: quadrig.synthetic_chain("leg", frames=10**9),
            "synthetic chain: 1000000000 frames",
        ),
        (
            lambda: quadrig.synthetic_chain("legs", frames=10**9, markers_per_segment=64),
            "more than the 10000000 samples",
        ),
    ],
)
def test_synthetic_generators_raise_on_oversized_takes(make, words):
    with pytest.raises(ValueError, match=words):
        make()


def test_synthetic_generators_still_make_small_takes():
    assert quadrig.synthetic_cube(frames=30)["positions"].shape == (30, 156, 3)
    assert quadrig.synthetic_chain("arm", frames=40)["positions"].shape[0] == 40


def tree(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


EXPORT_IN_CHILD = """
import sys, quadrig
c = quadrig.synthetic_chain(kind="leg", frames=int(sys.argv[2]), soft_tissue_mm=5.0, seed=3)
body = quadrig.fit_body(c["positions"], c["labels"], units="mm")
try:
    body.export_gltf(sys.argv[1], rate=c["rate"])
except OSError as e:
    print("OSError:", e)
else:
    print("written")
"""

WRITE_IN_CHILD = """
import sys, quadrig
try:
    quadrig.write_atomic(sys.argv[1], b"x" * int(sys.argv[2]))
except OSError as e:
    print("OSError:", e)
else:
    print("written")
"""


def test_failed_glb_export_leaves_the_earlier_file_byte_for_byte(tmp_path):
    out = tmp_path / "rig.glb"
    demo_glb(out, frames=24)
    before = out.read_bytes()
    # A re-export far over 100 kB under RLIMIT_FSIZE = 100 kB fails...
    r = child(EXPORT_IN_CHILD, str(out), "1500", limit=100_000)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("OSError:") and "rig.glb" in r.stdout, r.stdout
    # ... and leaves the old file whole, with no temporary file beside it.
    assert out.read_bytes() == before
    assert tree(tmp_path) == ["rig.glb"]
    # Without the limit the same export replaces it whole.
    r = child(EXPORT_IN_CHILD, str(out), "1500")
    assert r.stdout.strip() == "written", r.stdout + r.stderr
    after = out.read_bytes()
    assert len(after) > 100_000 and int.from_bytes(after[8:12], "little") == len(after)
    assert tree(tmp_path) == ["rig.glb"]


def test_failed_gltf_export_leaves_gltf_and_bin(tmp_path):
    out = tmp_path / "rig.gltf"
    demo_glb(out, frames=24)
    before = {n: (tmp_path / n).read_bytes() for n in tree(tmp_path)}
    assert sorted(before) == ["rig.bin", "rig.gltf"]
    r = child(EXPORT_IN_CHILD, str(out), "1500", limit=100_000)
    assert r.stdout.startswith("OSError:"), r.stdout + r.stderr
    assert {n: (tmp_path / n).read_bytes() for n in tree(tmp_path)} == before


@pytest.mark.parametrize("size", [100_001, 1_000_000])
def test_write_atomic_under_a_size_limit_keeps_the_old_file(tmp_path, size):
    out = tmp_path / "report.json"
    quadrig.write_atomic(out, b'{"old": true}')
    r = child(WRITE_IN_CHILD, str(out), str(size), limit=100_000)
    assert r.stdout.startswith("OSError:") and "report.json" in r.stdout, r.stdout + r.stderr
    assert out.read_bytes() == b'{"old": true}'
    assert tree(tmp_path) == ["report.json"]


def test_write_atomic_replaces_and_names_bad_paths(tmp_path):
    out = tmp_path / "report.json"
    quadrig.write_atomic(out, b"first, longer content")
    quadrig.write_atomic(str(out), b"second")
    assert out.read_bytes() == b"second" and tree(tmp_path) == ["report.json"]
    with pytest.raises(OSError, match="no_such_folder"):
        quadrig.write_atomic(tmp_path / "no_such_folder" / "r.json", b"x")
    (tmp_path / "taken").mkdir()
    with pytest.raises(OSError, match="taken: is a directory"):
        quadrig.write_atomic(tmp_path / "taken", b"x")
    with pytest.raises(TypeError):
        quadrig.write_atomic(out, "text, not bytes")
