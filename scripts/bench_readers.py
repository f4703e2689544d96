"""Time reading the largest shared capture file with quadrig, ezc3d and
py-c3d (median of several runs). Usage: python scripts/bench_readers.py [file]"""

import os
import statistics
import sys
import time
from pathlib import Path

import c3d as pyc3d
import ezc3d
import quadrig


def shared() -> Path:
    env = os.environ.get("QUADRIG_SHARED")
    if env:
        return Path(env)
    local = Path(__file__).resolve().parents[1].parent / "shared"
    return local if local.exists() else Path("/work/shared")


def largest() -> Path:
    files = [p for p in (shared() / "data").rglob("*") if p.suffix.lower() in (".c3d", ".trc")]
    return max(files, key=lambda p: p.stat().st_size)


def median_time(fn, runs: int) -> float:
    fn()  # warm the page cache and imports
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def py_c3d(path: Path) -> None:
    with open(path, "rb") as fh:
        for _ in pyc3d.Reader(fh).read_frames():
            pass


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else largest()
    print(f"{path.name}: {path.stat().st_size / 1e6:.2f} MB")
    q = median_time(lambda: quadrig.read(path).positions, 20)
    print(f"quadrig.read  {q * 1e3:8.2f} ms  (including the numpy positions array)")
    if path.suffix.lower() == ".c3d":
        e = median_time(lambda: ezc3d.c3d(str(path)), 5)
        print(f"ezc3d.c3d     {e * 1e3:8.2f} ms  ({e / q:.0f}x quadrig)")
        try:
            c = median_time(lambda: py_c3d(path), 3)
            print(f"py-c3d        {c * 1e3:8.2f} ms  ({c / q:.0f}x quadrig)")
        except (AssertionError, ValueError) as e:
            print(f"py-c3d        fails: {str(e).splitlines()[0]}")


if __name__ == "__main__":
    main()
