"""Helpers around native solver calls: reading their iterates and silencing their output.

:func:`usable` and :func:`without_sentinel` turn a native ``x`` into an iterate or ``None``;
:func:`quiet` (with :data:`NULL_WRITER`) drops whatever a native call prints.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

#: OSQP's "no solution" value: ``OSQP_NAN`` is an int cast to float in the C layer (osqp#242).
OSQP_NO_SOLUTION = 2.143289344e9

_isfinite = math.isfinite


def usable(x: np.ndarray | None) -> np.ndarray | None:
    """``x`` if it is a finite iterate, else ``None`` (one dot product on the fast path)."""
    if x is None:
        return None
    if _isfinite(x.dot(x)) or bool(np.isfinite(x).all()):  # x·x may overflow: recheck exactly
        return x
    return None


def without_sentinel(x: np.ndarray | None) -> np.ndarray | None:
    """``x`` unless it is non-finite or carries OSQP's 2.143289344e9 "no solution" value.

    OSQP fills the whole vector with the value, so its first entry is enough.
    """
    x = usable(x)
    if x is None or (x.size and x[0] == OSQP_NO_SOLUTION):
        return None
    return x


class _NullWriter:
    """A ``sys.stdout`` stand-in that drops everything (OSQP's Python build prints through it)."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


#: Swap in for ``sys.stdout`` around a native call to drop its ``PySys_WriteStdout`` output.
NULL_WRITER = _NullWriter()

try:  # C stdio buffers must be flushed while the descriptors still point to /dev/null
    _libc_fflush: Any = ctypes.CDLL(None).fflush
except (OSError, AttributeError):  # pragma: no cover - no libc symbols
    _libc_fflush = None


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence a native call completely: ``sys.stdout``/``sys.stderr`` and descriptors 1, 2.

    Costs a few system calls (~10 µs): for setups, smoke tests and slow backends, not for the
    OSQP/DAQP hot path.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved_streams = sys.stdout, sys.stderr
    devnull = os.open(os.devnull, os.O_WRONLY)
    saved: list[tuple[int, int]] = []
    try:
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:  # pragma: no cover - descriptor not open
                continue
            os.dup2(devnull, fd)
        sys.stdout = sys.stderr = NULL_WRITER
        yield
    finally:
        sys.stdout, sys.stderr = saved_streams
        if _libc_fflush is not None:
            _libc_fflush(None)
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)
