"""A sweep's results folder: the run log that makes it resumable, and the tables made from it.

``runs.jsonl`` gets one line per finished run, written and flushed to disk as the run ends, so a
sweep killed at any moment keeps every run it finished (a torn last line is ignored). A re-run
skips the runs whose key has an ``ok`` line and retries the rest; the newest line of a key wins.
``results.csv`` and ``results.parquet`` hold one row per planned run in plan order (so they do not
depend on which executor ran what, or in which order), columns: run, key, the axes, status,
error, then the metrics (:func:`excavator_batch.metrics.run_metrics`). ``sweep.json`` records the
axes and the report's defaults for ``excavator-sweep report``.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

LOG = "runs.jsonl"
CSV = "results.csv"
PARQUET = "results.parquet"
SWEEP = "sweep.json"


class ResultsError(ValueError):
    """A results folder or table cannot be read; the message says what is missing."""


class RunLog:
    """The append-only log of finished runs in a results folder."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / LOG
        self.rows: dict[str, dict[str, Any]] = {}
        self.torn = 0
        if self.path.exists():
            for line in self.path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    self.torn += 1          # the last line of a sweep killed while writing it
                    continue
                if isinstance(row, dict) and isinstance(row.get("key"), str):
                    self.rows[row["key"]] = row

    def done(self, key: str) -> bool:
        return self.rows.get(key, {}).get("status") == "ok"

    def append(self, row: Mapping[str, Any]) -> None:
        """Record a finished run, on disk before this returns."""
        self.rows[str(row["key"])] = dict(row)
        with self.path.open("a") as f:
            f.write(json.dumps(row, allow_nan=True) + "\n")
            f.flush()
            os.fsync(f.fileno())


def columns(rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> list[str]:
    """run, key, the axes, status, error, then every other column in order of first appearance."""
    lead = ["run", "key", *axes, "status", "error"]
    seen = dict.fromkeys(lead)
    for row in rows:
        seen.update(dict.fromkeys(row))
    return list(seen)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    if isinstance(value, list | tuple | dict):
        return json.dumps(value)
    return str(value)


def write_tables(folder: Path, rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> list[Path]:
    """``results.csv`` and, with pyarrow installed, ``results.parquet``; the paths written."""
    names = columns(rows, axes)
    written = [folder / CSV]
    with (folder / CSV).open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for row in rows:
            writer.writerow([_cell(row.get(n)) for n in names])
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    arrays = {n: [_arrow_value(row.get(n)) for row in rows] for n in names}
    table = pa.table({n: pa.array(v, type=_arrow_type(v)) for n, v in arrays.items()})
    pq.write_table(table, folder / PARQUET)
    return [*written, folder / PARQUET]


def _arrow_value(value: Any) -> Any:
    return json.dumps(value) if isinstance(value, list | tuple | dict) else value


def _arrow_type(values: Iterable[Any]) -> Any:
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def read_table(path: Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The rows of a results folder or table file (Parquet or CSV) and its sweep description."""
    folder = path if path.is_dir() else path.parent
    table = path if path.is_file() else next((folder / n for n in (PARQUET, CSV) if (folder / n).exists()), None)
    if table is None:
        raise ResultsError(f"{path}: no {PARQUET} or {CSV} here; run excavator-sweep SPEC.yaml first")
    sweep = json.loads((folder / SWEEP).read_text()) if (folder / SWEEP).exists() else {}
    if table.suffix == ".parquet":
        import pyarrow.parquet as pq
        return pq.read_table(table).to_pylist(), sweep
    with table.open(newline="") as f:
        return [{k: _parse(v) for k, v in row.items()} for row in csv.DictReader(f)], sweep


def _parse(text: str) -> Any:
    if text == "":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
