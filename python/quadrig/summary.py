"""The summary table of a batch: one row per take (``COLUMNS``), written as
Parquet (pyarrow) or CSV, whole or not at all (``quadrig.outputs``).

Rows come from ``quadrig.batch.run_take``; a failed take is a row with its
message and no numbers. Per-segment errors (%) and joint residuals (capture
units) are JSON objects in one cell each, in both formats.
"""

from __future__ import annotations

import csv
import json
import pathlib

# The summary table's columns, in order. Per-segment errors (%) and joint
# residuals (capture units) are JSON objects in one column each.
COLUMNS = (
    "take",
    "file",
    "out",
    "status",  # "ok", "skipped" (an up-to-date report was there), "failed"
    "error",
    "frames",
    "markers",
    "segments",
    "segment_errors",
    "max_segment_error",
    "joint_residuals",
    "max_joint_residual",
    "units",
    "seconds",  # the fit's time (for a skipped take, the earlier fit's)
)


def row(path, out_dir, status, report=None, error=None) -> dict:
    """The row of one take: its numbers from ``report`` (None if failed)."""
    r = dict.fromkeys(COLUMNS)
    r.update(take=pathlib.Path(path).stem, file=str(path), out=str(out_dir), status=status)
    r["error"] = error
    if report is not None:
        errors = {n: s["error_percent"] for n, s in report["segments"].items()}
        residuals = {f"{j['parent']}->{j['child']}": j["residual"] for j in report["joints"]}
        r.update(
            frames=report["capture"]["frames"],
            markers=report["capture"]["markers"],
            segments=len(errors),
            segment_errors=errors,
            max_segment_error=max(errors.values(), default=None),
            joint_residuals=residuals,
            max_joint_residual=max(residuals.values(), default=None),
            units=report["capture"]["units"],
            seconds=report["seconds"],
        )
    return r


def summary_path(out, summary=None) -> pathlib.Path:
    """``summary`` if given, else ``OUT/summary.parquet`` (pyarrow
    installed) or ``OUT/summary.csv``."""
    if summary is not None:
        return pathlib.Path(summary)
    try:
        import pyarrow  # noqa: F401

        return pathlib.Path(out) / "summary.parquet"
    except ImportError:
        return pathlib.Path(out) / "summary.csv"


def _cell(value):
    return json.dumps(value) if isinstance(value, dict) else value


def write_summary(rows: list[dict], path) -> pathlib.Path:
    """The table of ``rows`` (``COLUMNS``) as Parquet (``.parquet``, needs
    pyarrow) or CSV (any other suffix), written whole or not at all."""
    from quadrig import outputs

    path = pathlib.Path(path)
    table = [{c: _cell(r.get(c)) for c in COLUMNS} for r in rows]
    with outputs.Staging(path.parent) as stage:
        tmp = stage.path(path.name)
        if path.suffix.lower() == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.Table.from_pylist(table, schema=_schema(pa)), tmp)
        else:
            with open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=COLUMNS)
                w.writeheader()
                w.writerows(table)
        stage.commit()
    return path


def _schema(pa):
    kinds = {"frames": pa.int64(), "markers": pa.int64(), "segments": pa.int64()}
    for c in ("max_segment_error", "max_joint_residual", "seconds"):
        kinds[c] = pa.float64()
    return pa.schema([(c, kinds.get(c, pa.string())) for c in COLUMNS])


def read_summary(path) -> list[dict]:
    """The rows of a summary written by ``write_summary`` (JSON columns
    decoded; CSV cells typed back)."""
    path = pathlib.Path(path)
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq

        rows = pq.read_table(path).to_pylist()
    else:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        for r in rows:
            for c in ("frames", "markers", "segments"):
                r[c] = int(r[c]) if r[c] else None
            for c in ("max_segment_error", "max_joint_residual", "seconds"):
                r[c] = float(r[c]) if r[c] else None
            for c in ("error", "units", "segment_errors", "joint_residuals"):
                r[c] = r[c] or None
    for r in rows:
        for c in ("segment_errors", "joint_residuals"):
            if r[c] is not None:
                r[c] = json.loads(r[c])
    return rows


class Summary(list):
    """The rows of a batch (dicts with ``COLUMNS``); ``frame()`` is the
    same as a pandas DataFrame."""

    path: pathlib.Path | None = None

    @property
    def failed(self) -> list[dict]:
        return [r for r in self if r["status"] == "failed"]

    def frame(self):
        import pandas as pd

        return pd.DataFrame(list(self), columns=list(COLUMNS))
