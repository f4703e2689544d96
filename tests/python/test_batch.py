"""Batches (issue 16): one take function in threads and in Dask tasks, the
same numbers both ways, failures as rows, resumable after a killed client
or worker, and the summary table (Parquet or CSV)."""

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest
from helpers import write_trc
from quadrig import batch, outputs

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
QTM = DATA / "qtm_walking_hybrid_1_1.c3d"
MAP = QTM.with_suffix(".segments.json")
FIT = {"model": "rigid", "segments": str(MAP)}


def takes(folder, n, broken=False):
    """``n`` copies of the QTM take (672 frames, 25 markers) in ``folder``
    as ``take<k>.trc``, each a little different so their numbers differ."""
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        write_take(folder / f"take{k}.trc", 0.5 * k)
    if broken:
        (folder / "broken.c3d").write_bytes(b"\x02\x50" + b"\x00" * 10)
    return folder


def write_take(path, nudge_mm):
    """The QTM take as TRC with its first marker moved by ``nudge_mm``."""
    import quadrig

    cap = quadrig.read(str(QTM))
    pos = cap.positions.copy()
    pos[:, 0] += nudge_mm
    write_trc(path, pos, list(cap.labels), rate=cap.rate)


def numbers(report):
    """A report's fitted numbers (everything but times, paths, sources)."""
    return {
        "segments": {
            n: (s["error_percent"], s["iterations"], s["markers"])
            for n, s in report["segments"].items()
        },
        "joints": [(j["parent"], j["child"], j["kind"], j["residual"]) for j in report["joints"]],
        "frames": report["capture"]["frames"],
        "input": report["input"],
        "options": report["options"],
    }


def reports(out):
    dirs = [d for d in out.iterdir() if d.is_dir()]
    return {d.name: json.loads((d / "report.json").read_text()) for d in dirs}


def no_staging_left(out):
    return not list(out.rglob(outputs.STAGING_PREFIX + "*"))


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of 2 single-threaded worker processes (dashboard off)."""
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as c,
    ):
        yield c


# -- on the cluster ------------------------------------------------------------------


REAL = {  # real captures of three labs, each with its map beside it
    "qtm": DATA / "qtm_walking_hybrid_1_1.c3d",
    "c3dorg": DATA / "c3dorg_eb015pi_intel_int.c3d",
    "opensim": DATA / "opensim_rajagopal_markers_walk.trc",
}


def real_takes(folder):
    folder.mkdir(parents=True)
    for name, src in REAL.items():
        shutil.copy(src, folder / (name + src.suffix))
        shutil.copy(DATA / "segments" / (src.stem + ".json"), folder / f"{name}.segments.json")
    (folder / "broken.c3d").write_bytes(b"\x02\x50" + b"\x00" * 10)
    return folder


def test_cluster_reports_equal_the_serial_run_and_a_broken_file_is_a_row(client, tmp_path):
    folder = real_takes(tmp_path / "takes")
    serial = batch.fit_many([folder], out=tmp_path / "serial", jobs=1)
    dask = batch.fit_many([folder], client=client, out=tmp_path / "dask")
    assert [r["take"] for r in dask] == ["broken", "c3dorg", "opensim", "qtm"]
    assert [r["status"] for r in dask] == ["failed", "ok", "ok", "ok"]
    assert "broken.c3d" in dask[0]["error"] and dask[0]["frames"] is None
    a, b = reports(tmp_path / "serial"), reports(tmp_path / "dask")
    assert set(a) == set(b) == {"c3dorg", "opensim", "qtm"}
    for name in a:
        assert numbers(a[name]) == numbers(b[name])
        assert b[name]["capture"]["segments_from"].endswith(f"{name}.segments.json")
    for s, d in zip(serial, dask, strict=True):
        assert s["segment_errors"] == d["segment_errors"]
        assert s["joint_residuals"] == d["joint_residuals"]
    table = batch.read_summary(tmp_path / "dask" / "summary.parquet")
    assert [r["status"] for r in table] == ["failed", "ok", "ok", "ok"]
    assert [r["frames"] for r in table] == [None, 450, 238, 672]
    assert table[3]["segment_errors"] == dask[3]["segment_errors"]
    assert table[3]["markers"] == 25 and table[0]["error"] == dask[0]["error"]
    assert no_staging_left(tmp_path / "dask")


def test_a_worker_killed_mid_batch_loses_and_duplicates_nothing(client, tmp_path):
    folder = takes(tmp_path / "takes", 6)
    result = {}

    def go():
        result["rows"] = batch.fit_many(
            [folder], client=client, out=tmp_path / "out", model="quadratic", segments=str(MAP)
        )

    runner = threading.Thread(target=go)
    runner.start()
    pids = client.run(os.getpid)  # worker address -> pid
    deadline = time.monotonic() + 60
    running = {}
    while not running and time.monotonic() < deadline:
        # The takes each worker is executing right now (not only assigned).
        now = client.run(lambda dask_worker: [t.key for t in dask_worker.state.executing])
        running = {w: keys for w, keys in now.items() if keys}
        time.sleep(0.02)
    assert running, "no task ever ran"
    victim, keys = next(iter(running.items()))
    os.kill(pids[victim], signal.SIGKILL)
    runner.join(timeout=300)
    assert not runner.is_alive()
    # The killed worker's take was run again: its story on the scheduler
    # (source, key, start, finish, ...) goes to "processing" twice.
    story = client.story(*keys)
    assert any(sum(1 for s in story if s[1] == k and s[3] == "processing") >= 2 for k in keys)
    rows = result["rows"]
    assert sorted(r["take"] for r in rows) == [f"take{k}" for k in range(6)]
    assert [r["status"] for r in rows] == ["ok"] * 6
    got = reports(tmp_path / "out")
    assert set(got) == {f"take{k}" for k in range(6)}
    for name, rep in got.items():
        glb = tmp_path / "out" / name / "rig.glb"
        assert glb.read_bytes()[:4] == b"glTF"
        assert batch._sha256(glb) == rep["outputs"]["rig.glb"]
    assert no_staging_left(tmp_path / "out")
    assert len(batch.read_summary(tmp_path / "out" / "summary.parquet")) == 6


def _cli(*args):
    return [sys.executable, "-m", "quadrig.cli", *map(str, args)]


def test_an_interrupted_batch_resumes_where_it_stopped(tmp_path):
    folder = takes(tmp_path / "takes", 6)
    out = tmp_path / "out"
    args = ("fit", folder, "-o", out, "--segments", MAP, "--cluster", "local:2")
    # Its own process group: the client and its workers are killed at once.
    proc = subprocess.Popen(
        _cli(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
    )
    try:
        deadline = time.monotonic() + 240
        # The first take written whole (its report and its rig).
        while not list(out.glob("*/rig.glb")) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    done = {
        p.parent.name
        for p in out.glob("*/report.json")
        if batch._up_to_date(p.parent, json.loads(p.read_text())["input"], _record()) is not None
    }
    assert 1 <= len(done) < 6, "the kill came after the batch"
    assert not (out / "summary.parquet").exists()
    r = subprocess.run(_cli(*args), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"6 of 6 takes fitted, 0 failed, {len(done)} skipped as up to date" in r.stdout
    for name in done:
        assert f"skip   {folder / name}.trc" in r.stdout
    assert "dask: local cluster of 2 workers, dashboard http://" in r.stderr
    assert "6/6 takes" in r.stderr
    table = batch.read_summary(out / "summary.parquet")
    assert sorted(t["take"] for t in table) == [f"take{k}" for k in range(6)]
    assert {t["take"] for t in table if t["status"] == "skipped"} == done
    assert all(t["status"] in ("ok", "skipped") and t["frames"] == 672 for t in table)
    assert no_staging_left(out)


def _record():
    return batch._options_record({**batch.DEFAULTS, "segments": str(MAP)})


# -- resume rules (threads) -----------------------------------------------------------


def test_resume_skips_up_to_date_takes_and_refits_changed_ones(tmp_path):
    folder = takes(tmp_path / "takes", 2)
    out = tmp_path / "out"
    first = batch.fit_many([folder], out=out, **FIT)
    assert [r["status"] for r in first] == ["ok", "ok"]
    again = batch.fit_many([folder], out=out, **FIT)
    assert [r["status"] for r in again] == ["skipped", "skipped"]
    assert again[0]["segment_errors"] == first[0]["segment_errors"]
    assert again[0]["seconds"] == first[0]["seconds"]  # the earlier fit's row
    forced = batch.fit_many([folder], out=out, force=True, **FIT)
    assert [r["status"] for r in forced] == ["ok", "ok"]
    # Another option, another input, a replaced rig: refitted.
    other = batch.fit_many([folder], out=out, **{**FIT, "model": "weighted"})
    assert [r["status"] for r in other] == ["ok", "ok"]
    write_take(folder / "take1.trc", 7.0)
    (out / "take0" / "rig.glb").write_bytes(b"glTF not really")
    redo = batch.fit_many([folder], out=out, **{**FIT, "model": "weighted"})
    assert [r["status"] for r in redo] == ["ok", "ok"]
    report = json.loads((out / "take1" / "report.json").read_text())
    assert report["input"]["sha256"] == batch._sha256(folder / "take1.trc")
    assert report["options"]["model"] == "weighted"
    assert report["options"]["segments"]["segments"] == json.loads(MAP.read_text())


def test_a_changed_sidecar_map_refits_in_auto_mode(tmp_path):
    folder = takes(tmp_path / "takes", 1)
    shutil.copy(MAP, folder / "segments.json")
    out = tmp_path / "out"
    assert batch.fit_many([folder], out=out, model="rigid")[0]["status"] == "ok"
    assert batch.fit_many([folder], out=out, model="rigid")[0]["status"] == "skipped"
    m = json.loads(MAP.read_text())
    m.pop(next(iter(m)))
    (folder / "segments.json").write_text(json.dumps(m))
    row = batch.fit_many([folder], out=out, model="rigid")[0]
    assert row["status"] == "ok" and row["segments"] == len(m)


def test_a_stale_staging_folder_is_removed_when_the_take_runs_again(tmp_path):
    folder = takes(tmp_path / "takes", 2)
    stale = tmp_path / "out" / "take0" / (outputs.STAGING_PREFIX + "killed")
    stale.mkdir(parents=True)
    (stale / "rig.glb").write_bytes(b"half")
    rows = batch.fit_many([folder], out=tmp_path / "out", **FIT)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert no_staging_left(tmp_path / "out")


# -- the summary table -----------------------------------------------------------------


def test_summary_csv_and_parquet_hold_the_same_rows(tmp_path):
    folder = takes(tmp_path / "takes", 2, broken=True)
    rows = batch.fit_many([folder], out=tmp_path / "out", summary=tmp_path / "s.csv", **FIT)
    assert rows.path == tmp_path / "s.csv"
    assert rows.failed == [rows[0]] and "broken.c3d" in rows[0]["error"]
    pq_path = batch.write_summary(rows, tmp_path / "s.parquet")
    from_csv, from_pq = batch.read_summary(rows.path), batch.read_summary(pq_path)
    assert [r["take"] for r in from_csv] == ["broken", "take0", "take1"]
    for a, b, r in zip(from_csv, from_pq, rows, strict=True):
        assert set(a) == set(b) == set(batch.COLUMNS)
        for c in batch.COLUMNS:
            want = r[c]
            assert a[c] == pytest.approx(want) if isinstance(want, float) else a[c] == want, c
            assert b[c] == want, c
    frame = rows.frame()
    assert list(frame.columns) == list(batch.COLUMNS) and len(frame) == 3
    assert frame["status"].tolist() == ["failed", "ok", "ok"]


def test_without_pyarrow_the_default_summary_is_csv(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    assert batch.summary_path(tmp_path) == tmp_path / "summary.csv"
    monkeypatch.delitem(sys.modules, "pyarrow")
    assert batch.summary_path(tmp_path) == tmp_path / "summary.parquet"


def test_unknown_fit_option_is_named(tmp_path):
    with pytest.raises(TypeError, match="unknown fit options: modle"):
        batch.fit_many([QTM], out=tmp_path, modle="rigid")


# -- the command line ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "extra, message",
    [
        (("--cluster", "local:0"), "argument --cluster: must be at least 1"),
        (("--cluster", "nowhere"), "expected local:N or a scheduler address"),
        (("--cluster", "local:2", "--jobs", "2"), "argument --jobs: not with --cluster"),
    ],
)
def test_bad_cluster_options_exit_2(tmp_path, extra, message):
    r = subprocess.run(
        _cli("fit", QTM, "-o", tmp_path, *extra), capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and message in r.stderr, r.stderr


def test_an_unreachable_scheduler_exits_2_naming_it(tmp_path):
    r = subprocess.run(
        _cli("fit", QTM, "-o", tmp_path, "--cluster", "tcp://127.0.0.1:9"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.startswith("quadrig: error: --cluster tcp://127.0.0.1:9: cannot reach")
    assert "Traceback" not in r.stderr


def test_serial_cli_refits_and_writes_the_summary_when_asked(tmp_path):
    folder = takes(tmp_path / "takes", 2)
    args = ("fit", folder, "-o", tmp_path / "out", "--segments", MAP, "--model", "rigid")
    for _ in range(2):  # without --cluster: every take refitted, as before
        r = subprocess.run(
            _cli(*args, "--summary", tmp_path / "t.csv"), capture_output=True, text=True
        )
        assert r.returncode == 0, r.stdout + r.stderr
        assert "2 of 2 takes fitted, 0 failed\n" in r.stdout and "skip" not in r.stdout
    assert [t["status"] for t in batch.read_summary(tmp_path / "t.csv")] == ["ok", "ok"]
    assert not (tmp_path / "out" / "summary.parquet").exists()


def test_a_map_beside_a_full_body_take_keeps_method_auto_on_segments(shared, tmp_path):
    """Method auto fits a full-body marker set as a body, but a segment map
    beside the take is the user's own segments: it is fitted by them."""
    import quadrig

    src = shared / "data" / "c3d" / "vicon_pycgm2_cgm24_walking01.c3d"
    take = tmp_path / "walk.c3d"
    shutil.copy(src, take)
    labels = list(quadrig.read(str(take)).select_kinds().labels)
    assert quadrig.body_method(labels) == "body"  # CGM 2, so the map decides
    groups = {
        "pelvis": ["LASI", "RASI", "LPSI", "RPSI"],
        "L_thigh": ["LTHI", "LTHAP", "LTHAD"],
        "L_shank": ["LTIB", "LTIAP", "LTIAD"],
    }
    take.with_suffix(".segments.json").write_text(json.dumps(groups))
    row = batch.run_take(take, tmp_path / "out", {"model": "rigid"})
    assert row["status"] == "ok", row
    assert row["report"]["method"] == "segments"
    assert sorted(row["report"]["segments"]) == sorted(groups)
