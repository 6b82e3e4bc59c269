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
from collections import Counter
from pathlib import Path

import numpy as np

from ..errors import RequestError

__all__ = ["StudyColumns", "header", "row", "read_done", "rewrite_rows", "fingerprint", "write_parquet",
           "parquet_to_csv", "text_cell", "read_text_cell", "OutputLock"]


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


#: First characters that make a spreadsheet evaluate a cell (a formula), and the quote that escapes them.
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r", "'")


def text_cell(text: str) -> str:
    """A text cell as written: prefixed with ``'`` when it begins with ``= + - @``, a tab, a carriage
    return or ``'`` itself, so that a spreadsheet shows it as text instead of evaluating it;
    :func:`read_text_cell` gives the text back unchanged."""
    return "'" + text if text.startswith(_FORMULA_START) else text


def read_text_cell(cell: str) -> str:
    """The text of a cell written by :func:`text_cell`."""
    return cell[1:] if cell.startswith("'") else cell


def row(rec: dict, names, columns, floats) -> list[str]:
    def num(x):
        return "" if x is None else repr(float(x))
    return [num(rec[n]) for n in names] + [num(rec[c]) if c in floats else text_cell(rec[c]) for c in columns] + \
        [str(rec["point"])]


def read_done(path: Path, head: list[str], names, columns, floats, points: np.ndarray | None = None):
    """Records already in an output file, checked against the study's points, and the rows refused.

    A torn last line (a kill mid-write) is cut off.  A row is refused, and its point computed
    again, when it does not have the header's number of fields, a field does not parse, its
    ``point`` is not an index of the study, its parameters differ from that point's, its status is
    empty, or its point appears on another row too.

    Returns
    -------
    done : dict
        point -> record of the rows kept.
    refused : list of (int, str)
        Line number (1-based, the header is line 1) and the reason, of every row refused.
    """
    raw = path.read_bytes()
    if raw and not raw.endswith(b"\n"):
        cut = raw.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        raw = raw[:cut]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RequestError(f"--resume: {path} is not a study's CSV file (not UTF-8 text: {exc.reason})") from None
    if not text.strip():
        return {}, []
    try:
        rows = list(csv.reader(io.StringIO(text)))
    except csv.Error as exc:
        raise RequestError(f"--resume: {path} is not a study's CSV file ({exc})") from None
    if rows[0] != head:
        raise RequestError(f"--resume: {path} has the columns {rows[0]}, this study writes {head}")
    refused: list[tuple[int, str]] = []
    parsed: list[tuple[int, dict]] = []
    n = len(names)
    size = None if points is None else points.shape[0]
    for line, r in enumerate(rows[1:], start=2):
        rec, why = _parse_row(r, head, names, columns, floats, n, size, points)
        if rec is None:
            refused.append((line, why))
        else:
            parsed.append((line, rec))
    times = Counter(rec["point"] for _, rec in parsed)
    done: dict[int, dict] = {}
    for line, rec in parsed:
        p = rec["point"]
        if times[p] > 1:         # the same point on several rows: none of them is trusted
            refused.append((line, f"point {p} is on {times[p]} rows"))
        else:
            done[p] = rec
    return done, sorted(refused)


def _parse_row(r, head, names, columns, floats, n, size, points):
    """(record, "") of a row, or (None, the reason it is refused)."""
    if len(r) != len(head):
        return None, f"{len(r)} fields, the header has {len(head)}"
    try:
        p = int(r[-1])
    except ValueError:
        return None, f"point {r[-1]!r} is not an integer"
    if size is not None and not 0 <= p < size:
        return None, f"point {p} is not an index of this study's {size} points"
    rec: dict = {}
    for k, (name, v) in enumerate(zip(names, r)):
        try:
            rec[name] = float(v)
        except ValueError:
            return None, f"{name} = {v!r} is not a number"
        if points is not None and rec[name] != points[p, k]:
            return None, f"{name} = {v} differs from point {p}'s value {float(points[p, k])!r}"
    for c, v in zip(columns, r[n:-1]):
        if c in floats:
            try:
                rec[c] = float(v) if v else None
            except ValueError:
                return None, f"{c} = {v!r} is not a number"
        else:
            rec[c] = read_text_cell(v)
    if "status" in rec and not rec["status"]:
        return None, "no status"
    rec["point"] = p
    return rec, ""


def rewrite_rows(path: Path, head: list[str], records, names, columns, floats) -> None:
    """Replace a CSV file by the header and ``records`` (atomically: a kill leaves the old or the new file)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(head)
            for rec in records:
                w.writerow(row(rec, names, columns, floats))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise RequestError(f"--output {path}: the rows kept cannot be written back ({tmp.name}: {exc.strerror}); "
                           "the file is unchanged") from None


def fingerprint(points: np.ndarray, model_digest: str, variant, overrides, names, settings: list) -> str:
    """A hash of everything that fixes a study's results: its points, the *content* of the model
    file (its SHA-256, not its path), the variant and overrides, the names, what is computed with
    which settings (range, tolerance, verification), and the version of railstab."""
    from ..version import __version__

    doc = {"railstab": __version__, "model": model_digest, "variant": variant,
           "overrides": [list(map(str, o)) for o in overrides], "names": list(names), "settings": list(settings)}
    return hashlib.sha256(np.ascontiguousarray(points).tobytes() + json.dumps(doc).encode()).hexdigest()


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

    try:
        table = pq.read_table(path).to_pylist()
        with open(csv_path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(head)
            for rec in table:
                w.writerow(row(rec, names, columns, floats))
    except OSError as exc:
        raise RequestError(f"--resume: {path} cannot be read back into {csv_path.name} ({exc})") from None


class OutputLock:
    """An OS lock on a study's fingerprint file (``FILE.study``), held while the study writes FILE.

    ``flock`` is released by the OS when the process ends in any way (SIGKILL included), so a
    killed study never leaves a stale lock; a second study on the same file is refused at once.
    The fingerprint is read and written through the locked descriptor.  Where the OS has no
    ``flock`` (Windows), the study runs unlocked.

    Parameters
    ----------
    path : Path
        The fingerprint file (created if missing).
    output : Path
        The output it guards (named in the message).

    Raises
    ------
    RequestError
        When another process holds the lock, or the file cannot be created.
    """

    def __init__(self, path: Path, output: Path):
        self.path = path
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise RequestError(f"--output {output}: cannot write beside it ({path.name}: {exc.strerror})") from None
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            raise RequestError(f"--output {output}: another study is writing this file now (it holds the lock on "
                               f"{path.name}); wait for it to end, or write to another file") from None

    def read(self) -> str:
        """The fingerprint written there ("" for a new file)."""
        os.lseek(self.fd, 0, os.SEEK_SET)
        chunks = []
        while True:
            b = os.read(self.fd, 65536)
            if not b:
                break
            chunks.append(b)
        return b"".join(chunks).decode("utf-8", "replace").strip()

    def write(self, stamp: str) -> None:
        """Replace the fingerprint (synced)."""
        try:
            os.ftruncate(self.fd, 0)
            os.lseek(self.fd, 0, os.SEEK_SET)
            os.write(self.fd, (stamp + "\n").encode())
            os.fsync(self.fd)
        except OSError as exc:
            raise RequestError(f"--output: the study's fingerprint {self.path.name} cannot be written "
                               f"({exc.strerror})") from None

    def release(self) -> None:
        """Unlock (closing the descriptor); idempotent."""
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None
