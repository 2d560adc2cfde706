"""The result file: an append-only CSV, one row per run, fsync'd row by row, one writer.

Why CSV and a lock rather than SQLite (docs/studies.md): one line per finished run is
greppable, diffable, read by pandas and spreadsheets, and a crash can damage at most the line
being written. Each row goes out in one ``os.write`` on an ``O_APPEND`` descriptor followed by
``os.fsync``; no value holds a newline (error texts are made one line), so every record is
exactly one physical line. A writer holds the file's lock (:mod:`.lock`) from opening to
closing, so nothing here ever changes bytes another process may be appending. On opening,
the file is read here, line by line with :mod:`csv`, not by pandas (:func:`read`): a final line
without its newline is what an interrupted write leaves, so it is cut off, reported, and its
run done again; any other line that is not a row this writer wrote (a hand-edited key, a note,
a metric that is not a number) is reported with its number and nothing is written.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ...exceptions import ProblemError
from .paths import check_file_path
from .schema import ADAPTIVE, IDENTITY, MARGINS, METRICS, OUTCOME

if TYPE_CHECKING:
    from .spec import Study


class StudyFileWarning(UserWarning):
    """What a reader set aside or a writer cut off in a result file (one line each)."""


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


_NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|nan|[+-]?inf")
#: Columns whose cells must be numbers (empty: missing, read as NaN).
NUMERIC = frozenset(
    (
        "replicate",
        "seed",
        "run_seed",
        "dither_seed",
        "dt",
        "t_end",
        "time_limit",
        "envelope",
        "wall_time_s",
        *METRICS,
        *MARGINS,
        *ADAPTIVE,
    )
)


@dataclass(frozen=True)
class Line:
    """A line of a result file that is not a good row: its number, why, and its first bytes."""

    number: int
    reason: str
    text: str

    def __str__(self) -> str:
        return f"line {self.number}: {self.reason} ({self.text!r})"


@dataclass
class Contents:
    """What :func:`read` found.

    ``rows`` are the good rows (``numbers`` their line numbers, ``raw`` their bytes);
    ``bad`` the complete lines that are not rows this writer wrote (a hand-edited key, a
    note, a metric that is not a number...); ``tail`` a last line without its newline (what an
    interrupted write leaves, or a row being written); ``good_bytes`` where the last complete
    line ends.
    """

    header: list[str]
    head: bytes = b""
    rows: list[list[str]] = field(default_factory=list)
    numbers: list[int] = field(default_factory=list)
    raw: list[bytes] = field(default_factory=list)
    bad: list[Line] = field(default_factory=list)
    tail: Line | None = None
    good_bytes: int = 0

    @property
    def dropped(self) -> int:
        """Lines that are not good rows (bad ones and an incomplete last one)."""
        return len(self.bad) + (self.tail is not None)

    def statuses(self) -> dict[str, str]:
        """``key -> status`` (the last row of a key wins)."""
        if not self.header:
            return {}
        ki, si = self.header.index("key"), self.header.index("status")
        return {r[ki]: r[si] for r in self.rows}

    def corrupt(
        self, path: str | Path, limit: int = 3, what: str = "out", hint: str = ""
    ) -> ProblemError:
        """The error for a file with bad lines: the first ``limit`` of them, by number."""
        more = f" (and {len(self.bad) - limit} more)" if len(self.bad) > limit else ""
        shown = "; ".join(str(b) for b in self.bad[:limit])
        return ProblemError(
            f"{what}: {path}: {len(self.bad)} line(s) that are not rows of this writer: {shown}"
            f"{more}; repair or remove them{' ' + hint if hint else ''} (nothing was changed)"
        )


def _preview(line: bytes) -> str:
    text = line.decode("utf-8", errors="replace")
    return text if len(text) <= 60 else text[:57] + "..."


def read(path: str | Path, what: str = "out") -> Contents:
    """Parse a result file line by line (without changing it).

    Line 1 must be a header with ``key`` and ``status`` columns (else :class:`ProblemError`).
    A later complete line goes to ``rows`` if it is UTF-8, has the header's field count, a
    64-hex key, a known status and a number in every numeric column (:data:`NUMERIC`), else to
    ``bad`` with its number and reason. A last line without its newline goes to ``tail``.
    """
    from .schema import STATUSES

    path = check_file_path(path, what, reading=True)
    data = path.read_bytes() if path.exists() else b""
    lines = data.split(b"\n")
    last = lines.pop()  # after the last newline: b"" when the file ends with one
    tail = Line(len(lines) + 1, "an incomplete last line", _preview(last)) if last else None
    if not lines:
        return Contents([], tail=tail)
    try:
        header = _fields(lines[0])
    except _Bad as err:
        raise ProblemError(f"{what}: {path} line 1: {err}") from None
    for needed in ("key", "status"):
        if needed not in header:
            raise ProblemError(
                f"{what}: {path} line 1: not an admc study file (no {needed} column)"
            )
    ki, si = header.index("key"), header.index("status")
    numeric = [(i, c) for i, c in enumerate(header) if c in NUMERIC]
    out = Contents(header, lines[0], tail=tail, good_bytes=len(data) - len(last))
    for number, line in enumerate(lines[1:], start=2):
        try:
            fields = _fields(line)
            if len(fields) != len(header):
                raise _Bad(f"{len(fields)} fields, the header has {len(header)}")
            if not _KEY.fullmatch(fields[ki]):
                raise _Bad(f"bad key {fields[ki][:70]!r}")
            if fields[si] not in STATUSES:
                raise _Bad(f"status {fields[si][:40]!r} is not one of {list(STATUSES)}")
            for i, name in numeric:
                if fields[i] and not _NUMBER.fullmatch(fields[i]):
                    raise _Bad(f"{name} = {fields[i][:40]!r} is not a number")
        except _Bad as err:
            out.bad.append(Line(number, str(err), _preview(line)))
            continue
        out.rows.append(fields)
        out.numbers.append(number)
        out.raw.append(line)
    return out


class _Bad(Exception):
    """Why a line is not a row (internal to :func:`read`)."""


def _fields(line: bytes) -> list[str]:
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        raise _Bad("not UTF-8") from None
    if "\r" in text or "\x00" in text:
        raise _Bad("a control character")
    try:
        parsed = list(csv.reader([text], strict=True))
    except csv.Error as err:
        raise _Bad(str(err)) from None
    return parsed[0] if parsed else []


class ResultFile:
    """An open result file, this process its only writer: :meth:`append` writes and fsyncs
    one row.

    Opening takes the file's lock (:class:`~admc.apps.study.lock.StudyLock`: another holder is
    :class:`~admc.apps.study.lock.StudyBusy` at once, or with ``wait`` a wait), then reads the
    file (:func:`read`): a header of other columns or a bad line is a :class:`ProblemError`
    and nothing is changed; an incomplete last line (an interrupted write: only a writer can
    leave one, and the writer is this process now) is cut off and said so in ``notes``; a new
    file gets its header by an atomic rename, so a reader never sees half of it.
    """

    def __init__(
        self,
        path: str | Path,
        header: Sequence[str],
        *,
        wait: bool = False,
        on_wait: Callable[[str], None] | None = None,
    ) -> None:
        from .lock import StudyLock

        self.path = check_file_path(path)
        self.header = list(header)
        self.notes: list[str] = []
        self._fd = -1
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = StudyLock(self.path, wait=wait, on_wait=on_wait)
        self._lock.acquire()
        try:
            self._open()
        except BaseException:
            self._lock.release()
            raise

    def _open(self) -> None:
        found = read(self.path)
        if found.header and found.header != self.header:
            extra = sorted(set(found.header) - set(self.header))
            missing = sorted(set(self.header) - set(found.header))
            raise ProblemError(
                f"out: {self.path} holds rows of other columns (only there: {extra}, only in "
                f"this study: {missing}): give another --out or move that file away"
            )
        if found.bad:
            raise found.corrupt(self.path)
        self.statuses = found.statuses()
        self.dropped = found.dropped
        if found.tail is not None:
            self.notes.append(
                f"{self.path} {found.tail}: cut off (an interrupted write); its run is done again"
            )
        if not found.header:
            self._create()
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        if found.header and found.tail is not None:
            os.ftruncate(self._fd, found.good_bytes)  # ours alone: the lock is held
            os.fsync(self._fd)

    def _create(self) -> None:
        """The header, written once: a temporary file renamed over the path (atomic)."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            _write_all(fd, format_row(self.header, {c: c for c in self.header}))
        finally:
            os.close(fd)
        os.replace(tmp, self.path)
        try:
            dfd = os.open(self.path.parent, os.O_RDONLY)
        except OSError:  # pragma: no cover - a platform without directory descriptors
            return
        try:
            os.fsync(dfd)
        except OSError:  # pragma: no cover
            pass
        finally:
            os.close(dfd)

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row (one line) and fsync it."""
        self.append_many([row])

    def append_many(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write rows (one line each) in one write and one fsync: a kill loses at most these
        rows, never half of one (a partial last line is cut off on the next open)."""
        if not rows:
            return
        _write_all(self._fd, b"".join(format_row(self.header, row) for row in rows))
        for row in rows:
            self.statuses[str(row["key"])] = str(row["status"])

    def close(self) -> None:
        """Close the file and release its lock."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self._lock.release()

    def __enter__(self) -> ResultFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]
    os.fsync(fd)
