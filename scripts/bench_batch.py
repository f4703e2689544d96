"""Batch throughput on a Dask LocalCluster (BENCH.md, "Batches on Dask").

Every shared capture that has a segment map in tests/data/segments is copied
COPIES times into a temporary folder with its map beside it (so
``segments="auto"`` finds it), then the whole folder is fitted with
``quadrig.batch.fit_many`` on a LocalCluster of 1 and of 2 workers (one
thread each, RAYON_NUM_THREADS=1), quadratic model, every take refitted
(``force=True``). The cluster's start is not timed. Prints takes per minute,
frames per second and the time a 2,600-take database (CMU's size) would take
on 1, 16 and 128 cores at the measured per-worker rate (linear: the takes are
independent; the scheduler's per-task cost, about a millisecond, is far below
a take's fit).

    .venv/bin/python scripts/bench_batch.py [COPIES]   (default 3)
"""

import pathlib
import shutil
import sys
import tempfile
import time

from quadrig import batch

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = pathlib.Path("/work/shared/data")
MAPS = ROOT / "tests" / "data" / "segments"


def inputs(folder: pathlib.Path, copies: int) -> int:
    n = 0
    for m in sorted(MAPS.glob("*.json")):
        found = [p for p in SHARED.rglob(m.stem + ".*") if p.suffix in (".c3d", ".trc")]
        for src in found[:1]:
            for k in range(copies):
                name = f"{src.stem}-{k}"
                shutil.copy(src, folder / (name + src.suffix))
                shutil.copy(m, folder / (name + ".segments.json"))
                n += 1
    return n


def main():
    copies = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    with tempfile.TemporaryDirectory(prefix="quadrig-bench-") as tmp:
        folder = pathlib.Path(tmp) / "takes"
        folder.mkdir()
        n = inputs(folder, copies)
        print(f"{n} takes ({copies} copies of each shared capture with a map)")
        rates = {}
        for workers in (1, 2):
            with batch.connect(f"local:{workers}", dashboard=False) as client:
                t0 = time.perf_counter()
                rows = batch.fit_many(
                    [folder], client=client, out=pathlib.Path(tmp) / "out", force=True
                )
                wall = time.perf_counter() - t0
            ok = [r for r in rows if r["status"] == "ok"]
            frames = sum(r["frames"] for r in ok)
            rates[workers] = len(rows) / wall * 60
            print(
                f"{workers} worker(s): {len(ok)}/{len(rows)} ok in {wall:.1f} s: "
                f"{rates[workers]:.1f} takes/min, {frames / wall:.0f} frames/s"
            )
            for r in rows:
                if r["status"] != "ok":
                    print(f"  failed {r['take']}: {r['error']}")
        per_core = rates[1]
        for cores in (1, 16, 128):
            minutes = 2600 / (per_core * cores)
            print(f"2,600 takes on {cores} cores: {minutes:.1f} min")


if __name__ == "__main__":
    main()
