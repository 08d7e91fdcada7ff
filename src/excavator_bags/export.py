"""Export bag topics to CSV or Parquet tables for pandas, MATLAB and spreadsheets.

One table per topic, one row per message: ``log_time_ns`` (the recorder's receive time) and the
message's fields flattened with dotted names (``pose.pose.position.x``); fixed and variable
arrays become indexed columns (``position.0``, ``position.1``, ...; shorter messages leave
them empty); arrays of messages (e.g. ``DiagnosticArray.status``) become one JSON text column.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from excavator_bags.format import BagError
from excavator_bags.reader import BagReader

FORMATS = ("csv", "parquet")


def _plain(value: Any) -> Any:
    """A message or value as JSON-compatible data."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def flatten(message: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted column name, scalar value) pairs of one message."""
    for f in dataclasses.fields(message):
        if f.name == "__msgtype__":
            continue
        value = getattr(message, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            yield from flatten(value, f"{name}.")
        elif isinstance(value, np.ndarray):
            for i, item in enumerate(value.tolist()):
                yield f"{name}.{i}", item
        elif isinstance(value, (list, tuple)):
            if value and dataclasses.is_dataclass(value[0]):
                yield name, json.dumps(_plain(value))
            else:
                for i, item in enumerate(value):
                    yield f"{name}.{i}", item
        else:
            yield name, value


def table_name(topic: str) -> str:
    """A file name for a topic: ``/machine/odom`` -> ``machine_odom``."""
    return re.sub(r"[^A-Za-z0-9_]+", "_", topic).strip("_") or "root"


def collect(bag: Path, topics: set[str] | None = None) -> tuple[dict[str, tuple[list[str], list[dict[str, Any]]]],
                                                                   list[str]]:
    """Per topic: (column names in first-seen order, rows); and the reader's problems."""
    reader = BagReader(bag)
    tables: dict[str, tuple[list[str], list[dict[str, Any]]]] = {}
    for topic, t_ns, message in reader.decoded(topics):
        columns, rows = tables.setdefault(topic, (["log_time_ns"], []))
        row: dict[str, Any] = {"log_time_ns": t_ns}
        for name, value in flatten(message):
            row[name] = value
        for name in row:
            if name not in columns:
                columns.append(name)
        rows.append(row)
    return tables, reader.problems


def export(bag: Path, out: Path, fmt: str = "csv",
           topics: set[str] | None = None) -> tuple[dict[str, Path], list[str]]:
    """Write one table per topic into ``out``; returns (topic -> file, problems reading the bag)."""
    if fmt not in FORMATS:
        raise BagError(f"unknown export format {fmt!r}; choose one of {list(FORMATS)}")
    if fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError as exc:
            raise BagError("Parquet export needs pyarrow: .venv/bin/pip install 'excavator-teleop[parquet]'") from exc
    tables, problems = collect(bag, topics)
    if topics:
        missing = sorted(topics - set(tables))
        if missing:       # refused before anything is written: a typo must not pass as an empty export
            present = sorted(set(collect(bag)[0]))
            raise BagError(f"no messages on {', '.join(missing)} in {bag}; topics with messages: "
                           f"{', '.join(present) or 'none'}")
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for topic, (columns, rows) in tables.items():
        path = out / f"{table_name(topic)}.{fmt}"
        if fmt == "csv":
            with path.open("w", newline="") as stream:
                writer = csv.DictWriter(stream, fieldnames=columns, restval="")
                writer.writeheader()
                writer.writerows(rows)
        else:
            pq.write_table(pa.table({name: [row.get(name) for row in rows] for name in columns}), path)
        written[topic] = path
    return written, problems
