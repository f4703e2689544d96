"""Build the seed corpora for the fuzz targets from the real files.

Each C3D file is cut down to its header, parameters and 5 frames (header
last frame rewritten), so that seeds stay a few kB and libFuzzer runs fast;
TRC files are cut to their header and 10 rows. Usage (from the project
root): python fuzz/make_seeds.py [shared data dir]
"""

import os
import struct
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def shared_dir() -> Path:
    env = os.environ.get("QUADRIG_SHARED")
    if env:
        return Path(env)
    local = ROOT.parent / "shared"
    return local if local.exists() else Path("/work/shared")


def small_c3d(b: bytes, frames: int = 5) -> bytes:
    pblock = b[0]
    proc = b[(pblock - 1) * 512 + 3]
    big = proc == 86
    fmt = ">H" if big else "<H"
    word = lambda i: struct.unpack_from(fmt, b, 2 * i)[0]  # noqa: E731
    sign_byte = {84: 15, 85: 13, 86: 12}[proc]
    is_float = b[sign_byte] & 0x80 != 0
    points, analog, first, data_block = word(1), word(2), word(3), word(8)
    stride = (4 * points + analog) * (4 if is_float else 2)
    out = bytearray(b[: (data_block - 1) * 512 + frames * stride])
    struct.pack_into(fmt, out, 8, first + frames - 1)
    return bytes(out)


def main() -> None:
    data = Path(sys.argv[1]) if len(sys.argv) > 1 else shared_dir() / "data"
    c3d_dir = ROOT / "fuzz" / "corpus" / "c3d"
    trc_dir = ROOT / "fuzz" / "corpus" / "trc"
    c3d_dir.mkdir(parents=True, exist_ok=True)
    trc_dir.mkdir(parents=True, exist_ok=True)
    for f in sorted((data / "c3d").glob("*.c3d")) + sorted((ROOT / "tests/data").glob("*.c3d")):
        (c3d_dir / f.name).write_bytes(small_c3d(f.read_bytes()))
    trcs = list((data / "trc").glob("*.trc")) + list((data / "groundtruth").glob("*.trc"))
    for f in sorted(trcs) + sorted((ROOT / "tests/data").glob("*.trc")):
        lines = f.read_bytes().splitlines(keepends=True)
        (trc_dir / f.name).write_bytes(b"".join(lines[:16]))
    print(f"seeds in {c3d_dir} and {trc_dir}")


if __name__ == "__main__":
    main()
