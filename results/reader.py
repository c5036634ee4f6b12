"""The one reader of a run folder: summary.json typed by :class:`zswarm.records.Summary`,
scenario.json as the :class:`~zswarm.config.Scenario` it was written from, the CSV files
as numpy columns, and metrics.csv's rows as they are appended.

The report, the seeds table, the Python API's :class:`~zswarm.launch.api.Result`, the
launcher's progress, the env and the benches all read through here, so a key the summary
gains or a column metrics.csv gains is read the same way everywhere.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from zswarm import records
from zswarm.config import Scenario, from_json

__all__ = [
    "TEXT_COLUMNS",
    "read_columns",
    "read_metrics",
    "read_new_rows",
    "read_scenario",
    "read_summary",
    "read_summary_dict",
    "summary_dict",
]

#: run-folder CSV columns that hold text, not numbers (metrics.csv: the phase and the
#: tick's events; trajectory.csv: who flies each UAV)
TEXT_COLUMNS = ("phase", "events", "control")


def read_columns(path: Path | str) -> tuple[list[str], dict[str, np.ndarray]]:
    """(header, columns) of a run folder's CSV file (metrics.csv, trajectory.csv, seeds.csv):
    each column a float array ("" and "nan" are NaN) unless it is one of TEXT_COLUMNS or
    does not parse, then text. A last row caught mid-write (the run still going, or
    killed) and rows with the wrong number of fields are left out."""
    text = Path(path).read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        return [], {}
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    cols: dict[str, np.ndarray] = {}
    for k, name in enumerate(header):
        vals = [r[k] for r in body]
        try:
            if name in TEXT_COLUMNS:
                raise ValueError(name)
            cols[name] = np.array([float(v) if v != "" else np.nan for v in vals], dtype=float)
        except ValueError:
            cols[name] = np.array(vals, dtype="U64" if not vals else str)
    return header, cols


def read_metrics(path: Path | str) -> np.ndarray:
    """``metrics.csv`` as a numpy structured array, one field per column (``t`` [s],
    ``order``, ``groups``, …; ``phase`` as text). Empty (zero rows) when there is no data."""
    header, cols = read_columns(path)
    if not header:
        return np.zeros(0, dtype=[("t", float)])
    out = np.zeros(len(cols[header[0]]), dtype=[(name, cols[name].dtype) for name in header])
    for name in header:
        out[name] = cols[name]
    return out


def read_summary(path: Path | str) -> records.Summary:
    """A summary.json (or a world's exit record), decoded strictly: a key that
    :class:`~zswarm.records.Summary` does not know, or a wrong type, raises
    ``msgspec.ValidationError``; ``OSError`` if the file is missing."""
    return records.read_summary(Path(path))


def summary_dict(summary: records.Summary) -> dict[str, Any]:
    """The summary as the plain dict summary.json holds (fields left at their default
    omitted, as written)."""
    return msgspec.to_builtins(summary)


def read_summary_dict(path: Path | str) -> dict[str, Any]:
    """A summary.json as the plain dict it holds, checked as :func:`read_summary` checks it
    (an unknown key or a wrong type raises ``msgspec.ValidationError``)."""
    return summary_dict(read_summary(path))


def read_scenario(path: Path | str) -> Scenario:
    """A run folder's scenario.json (or its folder) as the resolved :class:`~zswarm.config.Scenario`
    the run flew, read strictly (its ``provenance`` record skipped): ScenarioError on a file
    zswarm did not write, ``OSError`` if it is missing."""
    path = Path(path)
    return from_json((path / "scenario.json" if path.is_dir() else path).read_bytes())


def read_scenario_provenance(path: Path | str) -> dict[str, Any] | None:
    """The ``provenance`` record a run folder's scenario.json (or that file) carries: who
    wrote the run, at which commit; None if it has none (older runs) or is not an object.
    ``OSError`` if it is missing, ``ValueError`` if it is not JSON."""
    path = Path(path)
    data = json.loads((path / "scenario.json" if path.is_dir() else path).read_bytes())
    prov = data.get("provenance") if isinstance(data, dict) else None
    return prov if isinstance(prov, dict) else None


def read_new_rows(path: Path | str, offset: int, columns: tuple[str, ...] | list[str]) -> tuple[list[dict[str, str]], int]:
    """The complete rows appended to a CSV file that is being written (metrics.csv as a run
    goes) since byte ``offset``: (each row a dict of its text by column name, the offset
    to read on from). A row being written (no newline yet) is left for the next call; the
    header and rows with fewer than ``len(columns) - 1`` fields are skipped (a column may
    be given to a row's end only); an unreadable file gives no rows."""
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            chunk = f.read()
    except OSError:
        return [], offset
    end = chunk.rfind(b"\n") + 1
    lines = chunk[:end].decode(errors="replace").splitlines()
    rows = [
        dict(zip(columns, vals)) for vals in csv.reader(lines) if vals and vals[0] != columns[0] and len(vals) >= len(columns) - 1
    ]
    return rows, offset + end
