"""Paths a study reads or writes: regular files or new names, checked before anything opens
them (a FIFO would block, ``/dev/zero`` never ends). Imports nothing of admc but its errors."""

from __future__ import annotations

import stat
from pathlib import Path

from ...exceptions import ProblemError


def check_file_path(path: str | Path, what: str = "out", reading: bool = False) -> Path:
    """``path`` if it is a regular file or does not exist yet; a folder, device, FIFO or
    socket is a :class:`ProblemError` naming ``what`` (before anything opens it: a FIFO
    would block, ``/dev/zero`` never ends)."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        return path
    except (OSError, ValueError) as err:  # ValueError: a NUL in the path
        text = getattr(err, "strerror", None) or err
        raise ProblemError(f"{what}: cannot use {path}: {text}") from None
    if not stat.S_ISREG(mode):
        kind = (
            "a folder"
            if stat.S_ISDIR(mode)
            else "a FIFO"
            if stat.S_ISFIFO(mode)
            else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "not a regular file"
        )
        if reading:
            raise ProblemError(f"{what}: cannot read {path}: it is {kind}, not a regular file")
        raise ProblemError(f"{what}: {path} is {kind}; expected a regular file or a new name")
    return path
