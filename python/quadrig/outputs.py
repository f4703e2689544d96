"""Replace a set of output files together or not at all.

Used by the ``quadrig fit`` CLI (a take's ``rig.glb`` + ``report.json``) and
by the Blender add-on (the exported glTF, ``.gltf`` + ``.bin``, and the
preview PNG), so that a failure half way never leaves a mix of new and old
files:

1. every file is first written into a staging folder made beside the
   targets (same folder, so same file system: renames are atomic);
2. only when all are written, each existing target is renamed into the
   staging folder (kept as a backup), then each new file renamed into
   place, in a fixed order;
3. if a rename fails, the files already moved in are taken out again and
   the backups renamed back, so the earlier outputs are intact, byte for
   byte; the staging folder is removed in every case.

A crash (power loss, kill -9) between two renames of step 2 can leave some
targets missing, never a truncated file.
"""

from __future__ import annotations

import os
import pathlib
import shutil
import tempfile

STAGING_PREFIX = ".quadrig-staging-"


class OutputError(OSError):
    """An output could not be written; the message names the file."""


def _describe(e: OSError) -> str:
    return e.strerror or str(e)


class Staging:
    """A staging folder beside ``out_dir`` (created, with its parents, if
    needed). Write files into ``path(name)``; ``commit()`` moves them all into
    ``out_dir``; ``discard()`` (also done by ``commit``) removes the folder.

    As a context manager: discarded on exit, so an exception before
    ``commit()`` leaves ``out_dir`` as it was."""

    def __init__(self, out_dir):
        self.out_dir = pathlib.Path(out_dir)
        above = self.out_dir
        while not above.exists() and above != above.parent:
            above = above.parent
        if above.exists() and not above.is_dir():
            raise OutputError(f"{self.out_dir}: cannot write here: {above} is not a folder")
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self.dir = pathlib.Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.out_dir))
        except OSError as e:
            raise OutputError(f"{self.out_dir}: cannot write here: {_describe(e)}") from e

    def path(self, name: str) -> pathlib.Path:
        return self.dir / name

    def names(self) -> list[str]:
        """The files written so far, sorted (the order of ``commit``)."""
        return sorted(p.name for p in self.dir.iterdir() if not p.name.endswith(".old"))

    def commit(self) -> list[pathlib.Path]:
        """Move every staged file into ``out_dir`` (see the module doc);
        returns the targets. Raises ``OutputError`` with the earlier outputs
        restored."""
        try:
            return _swap_in(self.dir, self.out_dir, self.names())
        finally:
            self.discard()

    def discard(self):
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.discard()
        return False


def _swap_in(stage: pathlib.Path, out_dir: pathlib.Path, names: list[str]) -> list[pathlib.Path]:
    targets = [out_dir / n for n in names]
    for t in targets:
        if t.is_dir() and not t.is_symlink():
            raise OutputError(f"{t}: is a folder, not replaced by a file")
    backups: list[tuple[pathlib.Path, pathlib.Path]] = []
    moved: list[pathlib.Path] = []
    try:
        for t in targets:
            if t.exists() or t.is_symlink():
                b = stage / (t.name + ".old")
                os.replace(t, b)
                backups.append((b, t))
        for n, t in zip(names, targets, strict=True):
            os.replace(stage / n, t)
            moved.append(t)
    except OSError as e:
        for t in moved:
            try:
                t.unlink()
            except OSError:
                pass
        for b, t in backups:
            try:
                os.replace(b, t)
            except OSError:
                pass
        raise OutputError(f"{e.filename or out_dir}: cannot replace: {_describe(e)}") from e
    return targets


def stage_bvh(stage: Staging, animation, name: str = "rig.bvh", **options) -> pathlib.Path:
    """Write ``animation`` (a ``quadrig.Animation``) as BVH into ``stage``,
    to be committed with the take's other outputs (``Staging.commit``).
    ``options`` are ``Animation.write_bvh``'s (``up_axis``, ``scale``,
    ``order``). A bad option raises before anything is committed."""
    path = stage.path(name)
    animation.write_bvh(str(path), **options)
    return path
