"""Where a study's results go: columns in memory, CSV (and Parquet) files, resuming, the fingerprint.

Each finished chunk is appended to the output CSV in point order, flushed and synced, so a
study killed at any moment keeps every chunk written; on ``--resume`` the rows already there
are kept and only the missing points computed.  A fingerprint of the study (its points, the
model, the names, what is computed and with which settings) is written beside the output
(``FILE.study``), so a file is never completed with the points of another study.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from ..errors import RequestError

__all__ = ["StudyColumns", "header", "row", "read_done", "fingerprint", "write_parquet", "parquet_to_csv"]


class StudyColumns:
    """The results of a study in arrays, one entry per point: float columns (NaN where there is
    none) and text columns as codes into lists of texts.  A million points take tens of
    megabytes (dicts per point would take about a gigabyte).

    Parameters
    ----------
    size : int
        Points.
    floats, texts : sequence of str
        The names of the columns.
    """

    def __init__(self, size: int, floats=("critical_speed", "frequency_hz"), texts=("label", "status")):
        self.floats = {name: np.full(size, np.nan) for name in floats}
        self.codes = {name: np.zeros(size, dtype=np.int32) for name in texts}
        self.texts: dict[str, list[str]] = {name: [""] for name in texts}
        self._lookup: dict[str, dict[str, int]] = {name: {"": 0} for name in texts}

    def __getattr__(self, name):      # col.critical_speed, col.label (codes), ...
        d = self.__dict__
        if name in d.get("floats", {}):
            return d["floats"][name]
        if name in d.get("codes", {}):
            return d["codes"][name]
        raise AttributeError(name)

    def _code(self, kind: str, text: str) -> int:
        lookup = self._lookup[kind]
        c = lookup.get(text)
        if c is None:
            c = lookup[text] = len(self.texts[kind])
            self.texts[kind].append(text)
        return c

    def put(self, i: int, rec: dict) -> None:
        for name, arr in self.floats.items():
            v = rec.get(name)
            arr[i] = np.nan if v is None else v
        for name, arr in self.codes.items():
            arr[i] = self._code(name, rec.get(name, ""))

    def text(self, name: str) -> list[str]:
        """The texts of a text column, one per point."""
        t = self.texts[name]
        return [t[c] for c in self.codes[name].tolist()]

    def labels(self) -> list[str]:
        return self.text("label")

    def statuses(self) -> list[str]:
        return self.text("status")


def header(names, columns) -> list[str]:
    """The CSV header: the parameters, then the evaluator's columns, then ``point``."""
    return list(names) + list(columns) + ["point"]


def row(rec: dict, names, columns, floats) -> list[str]:
    def num(x):
        return "" if x is None else repr(float(x))
    return [num(rec[n]) for n in names] + [num(rec[c]) if c in floats else rec[c] for c in columns] + \
        [str(rec["point"])]


def read_done(path: Path, head: list[str], names, columns, floats) -> dict[int, dict]:
    """Records already in an output file; a torn last line (a kill mid-write) is cut off."""
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        raw = raw[:cut]
    text = raw.decode("utf-8")
    if not text.strip():
        return {}
    rows = list(csv.reader(io.StringIO(text)))
    if rows[0] != head:
        raise RequestError(f"--resume: {path} has the columns {rows[0]}, this study writes {head}")
    done = {}
    n = len(names)
    for r in rows[1:]:
        if len(r) != len(head):
            continue
        rec = {name: float(v) for name, v in zip(names, r)}
        for c, v in zip(columns, r[n:-1]):
            rec[c] = (float(v) if v else None) if c in floats else v
        rec["point"] = int(r[-1])
        done[rec["point"]] = rec
    return done


def fingerprint(points: np.ndarray, source, variant, overrides, names, settings: list) -> str:
    """A hash of everything that fixes a study's results: its points, the model named, the
    variant and overrides, the names, and what is computed with which settings."""
    return hashlib.sha256(np.ascontiguousarray(points).tobytes() + json.dumps(
        [str(source), variant, [list(map(str, o)) for o in overrides], list(names)] + list(settings)).encode()
    ).hexdigest()


def write_parquet(path: Path, names, points: np.ndarray, columns: StudyColumns, order) -> None:
    """The study as a Parquet table with the CSV's columns (nulls where there is no value)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {n: pa.array(points[:, k], pa.float64()) for k, n in enumerate(names)}
    for name in order:
        if name in columns.floats:
            values = columns.floats[name]
            cols[name] = pa.array(values, pa.float64(), mask=np.isnan(values))
        else:
            cols[name] = pa.array(columns.text(name), pa.string())
    cols["point"] = pa.array(np.arange(points.shape[0]), pa.int64())
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)   # never a half-written Parquet file


def parquet_to_csv(path: Path, csv_path: Path, head: list[str], names, columns, floats) -> None:
    import pyarrow.parquet as pq

    table = pq.read_table(path).to_pylist()
    with open(csv_path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(head)
        for rec in table:
            w.writerow(row(rec, names, columns, floats))
