"""The result file: an append-only CSV, one row per run, fsync'd row by row.

Why CSV (docs/studies.md): one line per finished run is greppable, diffable, read by pandas and
spreadsheets, and a crash can damage at most the line being written. Each row goes out in one
``os.write`` on an ``O_APPEND`` descriptor followed by ``os.fsync``; no value holds a newline
(error texts are made one line), so every record is exactly one physical line. On resume the
file is read here, line by line with :mod:`csv`, not by pandas: a final line without its newline
or with the wrong field count is what an interrupted write leaves, so it is cut off (the file is
truncated to the last whole line) and its run is done again; a bad line anywhere else is not
something this writer produces, so it is reported with its line number and nothing is written.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ...exceptions import ProblemError
from .schema import ADAPTIVE, IDENTITY, MARGINS, METRICS, OUTCOME

if TYPE_CHECKING:
    from .spec import Study

_KEY = re.compile(r"[0-9a-f]{64}")


def columns(study: Study) -> list[str]:
    """The header of ``study``'s result file: identity, settings (sorted), outcome, metrics."""
    settings = sorted(k for k in {*study.grid, *study.fixed} if k not in ("dt", "t_end"))
    out = [*IDENTITY, *settings, *OUTCOME, *METRICS]
    if study.margins:
        out += MARGINS
    if study.controller == "admc":
        out += ADAPTIVE
    return out


def format_value(value: Any) -> str:
    """A cell: floats by ``repr`` (exact round trip), None empty, tables as JSON, one line."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, int | str):
        text = str(value)
    else:
        text = json.dumps(value, sort_keys=True, default=str)
    return " ".join(text.split()) if ("\n" in text or "\r" in text) else text


def format_row(header: Sequence[str], row: Mapping[str, Any]) -> bytes:
    """One CSV line (with its newline) of ``row`` in the order of ``header``."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([format_value(row.get(c)) for c in header])
    return buf.getvalue().encode("utf-8")


class Contents:
    """What :func:`read` found: the header, the good rows and where the good part ends."""

    def __init__(self, header: list[str], rows: list[list[str]], good_bytes: int, dropped: int):
        self.header = header
        self.rows = rows
        self.good_bytes = good_bytes
        self.dropped = dropped

    def statuses(self) -> dict[str, str]:
        """``key -> status`` (the last row of a key wins)."""
        if not self.header:
            return {}
        ki, si = self.header.index("key"), self.header.index("status")
        return {r[ki]: r[si] for r in self.rows}


def read(path: str | Path) -> Contents:
    """Parse a result file line by line.

    A final line without newline, or with the wrong field count, is dropped (``dropped`` = 1).
    A header without key/status, a line that is not UTF-8, has the wrong field count or a bad
    key anywhere before the last line raises :class:`ProblemError` with its line number.
    """
    path = Path(path)
    data = path.read_bytes() if path.exists() else b""
    lines = data.split(b"\n")
    tail = lines.pop()  # after the last newline: b"" when the file ends with one
    dropped = 1 if tail else 0
    if not lines:
        return Contents([], [], 0, dropped)
    header = _fields(path, 1, lines[0])
    for needed in ("key", "status"):
        if needed not in header:
            raise ProblemError(f"out: {path} line 1: not an admc study file (no {needed} column)")
    ki = header.index("key")
    rows: list[list[str]] = []
    good = len(lines[0]) + 1
    for i, line in enumerate(lines[1:], start=2):
        last = i == len(lines) and not tail
        try:
            fields = _fields(path, i, line)
            if len(fields) != len(header):
                raise ProblemError(
                    f"out: {path} line {i}: {len(fields)} fields, the header has {len(header)}"
                )
            if not _KEY.fullmatch(fields[ki]):
                raise ProblemError(f"out: {path} line {i}: bad key {fields[ki][:70]!r}")
        except ProblemError as err:
            if last:  # what an interrupted write leaves: dropped, run again
                dropped += 1
                break
            raise ProblemError(f"{err}; the file is corrupt: repair or remove it") from None
        rows.append(fields)
        good += len(line) + 1
    return Contents(header, rows, good, dropped)


def _fields(path: Path, number: int, line: bytes) -> list[str]:
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError(f"out: {path} line {number}: not UTF-8") from None
    if "\r" in text or "\x00" in text:
        raise ProblemError(f"out: {path} line {number}: a control character")
    try:
        parsed = list(csv.reader([text], strict=True))
    except csv.Error as err:
        raise ProblemError(f"out: {path} line {number}: {err}") from None
    return parsed[0] if parsed else []


class ResultFile:
    """An open result file: :meth:`append` writes and fsyncs one row."""

    def __init__(self, path: str | Path, header: Sequence[str]) -> None:
        """Open ``path`` for appending rows of ``header``: create it, or check its header
        and cut off a partial last line (see :func:`read`)."""
        self.path = Path(path)
        self.header = list(header)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        found = read(self.path)
        if found.header and found.header != self.header:
            extra = sorted(set(found.header) - set(self.header))
            missing = sorted(set(self.header) - set(found.header))
            raise ProblemError(
                f"out: {self.path} holds rows of other columns (only there: {extra}, only in "
                f"this study: {missing}): give another --out or move that file away"
            )
        self.statuses = found.statuses()
        self.dropped = found.dropped
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if found.good_bytes < os.fstat(self._fd).st_size:
            os.ftruncate(self._fd, found.good_bytes)
        if not found.header:
            self._write(format_row(self.header, {c: c for c in self.header}))

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        os.fsync(self._fd)

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row (one line) and fsync it."""
        self._write(format_row(self.header, row))
        self.statuses[str(row["key"])] = str(row["status"])

    def close(self) -> None:
        """Close the file descriptor."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> ResultFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
