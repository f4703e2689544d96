"""Hostile input to the ``quadrig`` command line (issue 13): every bad
argument exits 2 with a message naming it, a broken take or map fails that
take only (exit 1, the others written), takes sharing a stem get folders of
their own, and a take's outputs are replaced together or not at all. No
case prints a traceback."""

import json
import os
import pathlib
import resource
import shutil
import subprocess
import sys

import numpy as np
import pytest
import quadrig
from helpers import write_trc
from quadrig import cli, outputs


def run(*args, cwd=None, limit_bytes=None):
    def preexec():  # a full disk, for this process only
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    r = subprocess.run(
        [sys.executable, "-m", "quadrig.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        preexec_fn=preexec if limit_bytes else None,
    )
    assert "Traceback" not in r.stdout + r.stderr, r.stdout + r.stderr
    return r


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    """A small leg take (pelvis, thigh, shank by prefix) that fits in well
    under a second with --model rigid."""
    c = quadrig.synthetic_chain(kind="leg", frames=40, soft_tissue_mm=0.0, noise=0.2, seed=3)
    return write_trc(tmp_path_factory.mktemp("take") / "leg.trc", c["positions"], c["labels"])


FIT = ("--model", "rigid", "--up-axis", "Z", "--segments", "prefix")


def _copy(take, dest):
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(take, dest)
    return dest


# -- bad arguments: exit 2, the argument named -----------------------------------


@pytest.mark.parametrize(
    "args, message",
    [
        (("--jobs", "-1"), "argument --jobs: must be at least 1, got -1"),
        (("--jobs", "0"), "argument --jobs: must be at least 1, got 0"),
        (("--jobs", "abc"), "argument --jobs: expected a whole number, got 'abc'"),
        (("--jobs", "1.5"), "argument --jobs: expected a whole number, got '1.5'"),
        (("--bound", "-1"), "argument --bound: must be a positive finite number, got -1"),
        (("--bound", "0"), "argument --bound: must be a positive finite number, got 0"),
        (("--bound", "nan"), "argument --bound: expected a finite number, got nan"),
        (("--bound", "inf"), "argument --bound: expected a finite number, got inf"),
        (("--bound=-inf",), "argument --bound: expected a finite number, got -inf"),
        (("--bound", "half"), "argument --bound: expected a number, got 'half'"),
        (("--bound", "1"), "argument --bound: must be below 1 with the volume constraint"),
        (("--bound", "2.5"), "argument --bound: must be below 1 with the volume constraint"),
        (("-o", ""), "argument -o/--out: must name a folder, got an empty path"),
        (("--out", "  "), "argument -o/--out: must name a folder, got an empty path"),
        (("--model", "cubic"), "argument --model: invalid choice: 'cubic'"),
        (("--joint-types", "ball"), "argument --joint-types: invalid choice: 'ball'"),
        (("--up-axis", "X"), "argument --up-axis: invalid choice: 'X'"),
        (("--frobnicate",), "unrecognized arguments: --frobnicate"),
        (("--jobs",), "argument --jobs: expected one argument"),
    ],
)
def test_bad_option_exits_2_naming_it(take, tmp_path, args, message):
    r = run("fit", take, "-o", tmp_path / "out", *args)
    assert r.returncode == 2, r.stdout + r.stderr
    assert message in r.stderr
    assert not (tmp_path / "out").exists()  # nothing fitted, nothing written


def test_bound_of_1_or_more_is_fine_without_the_volume_constraint(take, tmp_path):
    r = run("fit", take, "-o", tmp_path, *FIT, "--bound", "1.5", "--no-volume")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 of 1 takes fitted" in r.stdout


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda d: "nope.json", "--segments: nope.json is neither 'prefix' nor a JSON file"),
        (lambda d: "", "--segments:  is neither 'prefix' nor a JSON file"),
        (lambda d: str(d), "is neither 'prefix' nor a JSON file"),
        (lambda d: _file(d / "m.json", "{"), "not valid JSON"),
        (lambda d: _file(d / "m.json", "[1, 2]"), "--segments: "),
        (lambda d: _file(d / "m.json", '{"pelvis": 5}'), "--segments: "),
        (lambda d: _file(d / "m.json", "[" * 100_000 + "]" * 100_000), "--segments: "),
        (lambda d: _bytes(d / "m.json", b"\xff\xfe{\x00"), "--segments: "),
    ],
)
def test_bad_segments_argument_exits_2(take, tmp_path, make, message):
    r = run("fit", take, "-o", tmp_path / "out", "--segments", make(tmp_path))
    assert r.returncode == 2, r.stdout + r.stderr
    assert message in r.stderr and r.stderr.startswith("quadrig: error: ")


def _file(path, text):
    path.write_text(text)
    return path


def _bytes(path, data):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(
    "captures, message",
    [
        (lambda d: ["no-such.c3d"], "no-such.c3d: no such file or folder"),
        (lambda d: [""], "an empty capture path was given"),
        (lambda d: [_dir(d / "empty")], "no .c3d or .trc files in this folder"),
        (lambda d: ["/dev/null"], "/dev/null: not a regular file or folder"),
    ],
)
def test_bad_capture_argument_exits_2(tmp_path, captures, message):
    r = run("fit", *captures(tmp_path), "-o", tmp_path / "out")
    assert r.returncode == 2
    assert r.stderr.startswith("quadrig: error: ") and r.stderr.endswith(f"{message}\n")
    assert r.stderr.count("\n") == 1


def _dir(path):
    path.mkdir()
    return path


def test_no_captures_and_no_command_exit_2(tmp_path):
    r = run("fit", "-o", tmp_path)
    assert r.returncode == 2 and "the following arguments are required: CAPTURE" in r.stderr
    r = run("frobnicate")
    assert r.returncode == 2 and "invalid choice: 'frobnicate'" in r.stderr


@pytest.mark.parametrize(
    "out, message",
    [
        (lambda d: _file(d / "a-file", "x"), "exists and is not a folder"),
        (lambda d: "/proc/quadrig-out", "--out: /proc/quadrig-out: cannot write here"),
        (
            lambda d: _file(d / "f", "x") / "sub",
            "--out: {d}/f/sub: cannot write here: {d}/f is not a folder",
        ),
    ],
)
def test_unwritable_out_exits_2_before_fitting(take, tmp_path, out, message):
    r = run("fit", take, "-o", out(tmp_path), *FIT)
    assert r.returncode == 2, r.stdout + r.stderr
    assert message.format(d=tmp_path) in r.stderr
    assert "takes fitted" not in r.stdout  # refused before any fit


def test_out_folder_is_made_with_its_parents(take, tmp_path):
    r = run("fit", take, "-o", tmp_path / "a" / "b", *FIT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(os.listdir(tmp_path / "a" / "b")) == ["report.json", "rig.glb"]


# -- info ------------------------------------------------------------------------


def test_info_on_a_zero_frame_file_is_clean(tmp_path):
    path = write_trc(tmp_path / "zero.trc", np.zeros((0, 2, 3)), ["A", "B"])
    r = run("info", path)
    assert r.returncode == 0, r.stderr
    assert "2 markers, 0 frames at 100 Hz (0.00 s)" in r.stdout
    assert "no frames: nothing to check" in r.stdout
    assert "nan" not in r.stdout.lower() and r.stderr == ""


def test_info_reports_a_broken_file_and_goes_on(take, tmp_path):
    bad = _file(tmp_path / "bad.trc", "PathFileType\t4\n garbage")
    r = run("info", bad, take)
    assert r.returncode == 1
    assert r.stderr.startswith(f"error: {bad}: ") and r.stderr.count(str(bad)) == 1
    assert f"{take}: " in r.stdout and " 40 frames at 100 Hz" in r.stdout


# -- a batch with broken takes: only those fail -----------------------------------

BROKEN_MAPS = {
    "truncated": "{",
    "a list": "[1, 2, 3]",
    "labels not a list": '{"pelvis": 5}',
    "nested deep": "[" * 100_000 + "]" * 100_000,
    "not utf-8": b"\xff\xfe{\x00",
    "empty": "",
    "unknown labels": '{"pelvis": ["NOPE1", "NOPE2", "NOPE3"]}',
}


@pytest.mark.parametrize("kind", sorted(BROKEN_MAPS))
def test_batch_keeps_going_past_a_broken_sidecar_map(take, tmp_path, kind):
    a = _copy(take, tmp_path / "takes" / "a.trc")
    b = _copy(take, tmp_path / "takes" / "b.trc")
    text = BROKEN_MAPS[kind]
    sidecar = tmp_path / "takes" / "b.segments.json"
    sidecar.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    r = run("fit", a, b, "-o", out, "--model", "rigid", "--up-axis", "Z")
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"FAILED {b}: " in r.stdout
    assert "1 of 2 takes fitted, 1 failed" in r.stdout
    assert sorted(os.listdir(out / "a")) == ["report.json", "rig.glb"]
    assert not (out / "b").exists()


@pytest.mark.parametrize(
    "content",
    [b"", b"\x02\x50" + b"\x00" * 10, b"PathFileType\t4\t(X/Y/Z)\n1\t2\n", b"\x00" * 4096],
    ids=["empty", "c3d-header", "trc-header", "zeros"],
)
def test_batch_keeps_going_past_a_broken_capture(take, tmp_path, content):
    good = _copy(take, tmp_path / "takes" / "good.trc")
    suffix = ".c3d" if content[:1] in (b"\x02", b"\x00") else ".trc"
    bad = tmp_path / "takes" / f"bad{suffix}"
    bad.write_bytes(content)
    r = run("fit", tmp_path / "takes", "-o", tmp_path / "out", *FIT)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"FAILED {bad}: " in r.stdout and "1 of 2 takes fitted, 1 failed" in r.stdout
    assert (tmp_path / "out" / good.stem / "rig.glb").is_file()


def test_a_folder_named_like_a_capture_is_not_a_take(take, tmp_path):
    _copy(take, tmp_path / "takes" / "walk.trc")
    (tmp_path / "takes" / "odd.c3d").mkdir()
    r = run("fit", tmp_path / "takes", "-o", tmp_path / "out", *FIT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 of 1 takes fitted" in r.stdout


def test_an_unexpected_error_fails_its_take_only(take, tmp_path, monkeypatch, capsys):
    """Any exception in a take (here a KeyError from a broken fit) is that
    take's failure, reported with its type; the other take is written."""
    a = _copy(take, tmp_path / "a.trc")
    b = _copy(take, tmp_path / "b.trc")
    real = quadrig.fit_body

    def flaky(positions, *args, **kw):
        if flaky.calls == 1:
            raise KeyError("thigh")
        flaky.calls += 1
        return real(positions, *args, **kw)

    flaky.calls = 0
    monkeypatch.setattr(quadrig, "fit_body", flaky)
    code = cli.main(["fit", str(a), str(b), "-o", str(tmp_path / "out"), *FIT, "--jobs", "1"])
    out = capsys.readouterr().out
    assert code == 1
    assert f"FAILED {b}: KeyError: 'thigh'" in out
    assert (tmp_path / "out" / "a" / "rig.glb").is_file()


# -- takes sharing a stem ---------------------------------------------------------


def test_same_stem_in_two_folders_gets_two_output_folders(take, tmp_path):
    a = _copy(take, tmp_path / "a" / "walk.trc")
    b = _copy(take, tmp_path / "b" / "walk.trc")
    out = tmp_path / "out"
    r = run("fit", a, b, "-o", out, *FIT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 of 2 takes fitted" in r.stdout
    assert sorted(os.listdir(out)) == ["walk", "walk-2"]
    assert json.loads((out / "walk" / "report.json").read_text())["capture"]["file"] == str(a)
    assert json.loads((out / "walk-2" / "report.json").read_text())["capture"]["file"] == str(b)
    assert f"{b} -> {out / 'walk-2'}/rig.glb" in r.stdout


@pytest.mark.parametrize(
    "names, want",
    [
        (["a/walk.trc", "b/walk.trc", "c/walk.trc"], ["walk", "walk-2", "walk-3"]),
        (["walk.trc", "walk.c3d"], ["walk", "walk-2"]),
        (["Walk.trc", "b/walk.trc"], ["Walk", "walk-2"]),
        (["a/walk.trc", "walk-2.trc", "b/walk.trc"], ["walk", "walk-2", "walk-3"]),
        (["run.trc", "walk.trc"], ["run", "walk"]),
    ],
)
def test_take_folder_names(tmp_path, names, want):
    paths = [tmp_path / n for n in names]
    dirs = cli._take_dirs(paths, tmp_path / "out")
    assert [dirs[p].name for p in paths] == want
    assert len({d.name.casefold() for d in dirs.values()}) == len(paths)


def test_one_take_goes_straight_into_out(tmp_path):
    p = tmp_path / "walk.trc"
    assert cli._take_dirs([p], tmp_path / "out") == {p: tmp_path / "out"}


def test_the_same_file_twice_is_one_take(take, tmp_path):
    r = run("fit", take, take, take.parent, "-o", tmp_path / "out", *FIT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 of 1 takes fitted" in r.stdout


# -- outputs replaced together or not at all -------------------------------------


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture
def fitted(take, tmp_path):
    """An output folder with a first fit's rig.glb and report.json."""
    out = tmp_path / "out"
    r = run("fit", take, "-o", out, *FIT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert sorted(os.listdir(out)) == ["report.json", "rig.glb"]
    return out


def test_full_disk_keeps_the_earlier_outputs_byte_for_byte(take, fitted):
    before = _snapshot(fitted)
    limit = len(before["rig.glb"]) // 2  # the new rig.glb cannot be written whole
    r = run("fit", take, "-o", fitted, *FIT, "--model", "weighted", limit_bytes=limit)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"FAILED {take}: " in r.stdout and "File too large" in r.stdout
    assert _snapshot(fitted) == before  # no staging folder left either


def test_unwritable_report_keeps_the_earlier_outputs(take, fitted, monkeypatch, capsys):
    before = _snapshot(fitted)
    real = pathlib.Path.write_text

    def failing(self, *a, **kw):
        if self.name == "report.json":
            raise OSError(28, "No space left on device", str(self))
        return real(self, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "write_text", failing)
    code = cli.main(["fit", str(take), "-o", str(fitted), *FIT, "--model", "weighted"])
    out = capsys.readouterr().out
    assert code == 1 and f"FAILED {take}: " in out and "No space left on device" in out
    assert _snapshot(fitted) == before


def test_a_folder_where_the_report_goes_fails_the_take(take, fitted):
    (fitted / "report.json").unlink()
    (fitted / "report.json").mkdir()
    (fitted / "report.json" / "keep.txt").write_text("mine")
    before_glb = (fitted / "rig.glb").read_bytes()
    r = run("fit", take, "-o", fitted, *FIT, "--model", "weighted")
    assert r.returncode == 1
    assert "report.json: is a folder, not replaced by a file" in r.stdout
    assert (fitted / "rig.glb").read_bytes() == before_glb
    assert (fitted / "report.json" / "keep.txt").read_text() == "mine"


def test_a_second_fit_replaces_both_outputs(take, fitted):
    before = _snapshot(fitted)
    r = run("fit", take, "-o", fitted, *FIT, "--model", "weighted")
    assert r.returncode == 0, r.stdout + r.stderr
    after = _snapshot(fitted)
    assert set(after) == {"report.json", "rig.glb"}
    assert after["rig.glb"] != before["rig.glb"] and after["report.json"] != before["report.json"]


# -- outputs.Staging itself --------------------------------------------------------


def test_staging_rolls_back_when_a_rename_fails(tmp_path, monkeypatch):
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "b.txt").write_text("old b")
    stage = outputs.Staging(tmp_path)
    stage.path("a.txt").write_text("new a")
    stage.path("b.txt").write_text("new b")
    stage.path("c.txt").write_text("new c")
    real = os.replace

    def flaky(src, dst):
        if pathlib.Path(dst).name == "c.txt" and str(stage.dir) in str(src):
            raise OSError(5, "Input/output error", str(dst))
        return real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(outputs.OutputError, match="c.txt: cannot replace: Input/output error"):
        stage.commit()
    assert _snapshot(tmp_path) == {"a.txt": b"old a", "b.txt": b"old b"}


def test_staging_discarded_on_error_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), outputs.Staging(tmp_path) as stage:
        stage.path("rig.glb").write_bytes(b"half")
        raise RuntimeError("the writer failed")
    assert os.listdir(tmp_path) == []


def test_staging_in_an_unwritable_place_names_it():
    with pytest.raises(outputs.OutputError, match="/proc/quadrig: cannot write here"):
        outputs.Staging("/proc/quadrig")


def test_a_file_where_a_take_folder_goes_fails_that_take(take, tmp_path):
    a = _copy(take, tmp_path / "in" / "a.trc")
    b = _copy(take, tmp_path / "in" / "b.trc")
    out = _dir(tmp_path / "out")
    (out / "b").write_text("not a folder")
    r = run("fit", a, b, "-o", out, *FIT)
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"FAILED {b}: {out / 'b'}: cannot write here: {out / 'b'} is not a folder" in r.stdout
    assert (out / "b").read_text() == "not a folder"
    assert sorted(os.listdir(out / "a")) == ["report.json", "rig.glb"]
