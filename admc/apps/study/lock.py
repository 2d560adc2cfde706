"""One writer per result file: an OS lock on ``<file>.lock``, held while a study runs.

The lock is :func:`fcntl.flock` (``LOCK_EX``) on a sidecar file next to the result file,
removed by the holder when it ends. The kernel drops the lock when the holder's last
descriptor closes, so a ``kill -9`` leaves no stale lock: the sidecar stays behind, but
nothing holds it, and the next runner takes it. (Linux's NFS client maps ``flock`` to
the server's byte-range locks, so runners on two hosts sharing a mount also exclude each other.)
After taking the lock the holder writes who it is (pid, host, since: one JSON line) into the
sidecar, which is what a second runner's message names. The sidecar is opened without
``O_TRUNC`` and rewritten only by the holder: a process that fails to get the lock never
touches it. (The ``filelock`` package truncates its lock file on every attempt, so it could not
carry the holder's name; on POSIX it is this same ``flock`` call.)
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ...exceptions import AdmcError

try:
    import fcntl
except ImportError:  # Windows: no flock; see _lock
    fcntl = None  # type: ignore[assignment]


class StudyBusy(AdmcError, RuntimeError):
    """Another process holds the result file's lock (the message names it: pid, host, since)."""


def lock_path(out: str | Path) -> Path:
    """The sidecar lock file of a result file: ``results/x.csv`` -> ``results/x.csv.lock``."""
    out = Path(out)
    return out.with_name(out.name + ".lock")


def _lock(fd: int, block: bool) -> bool:
    """Take the exclusive lock on ``fd``; False if another process has it (``block`` False)."""
    if fcntl is None:  # pragma: no cover - Windows
        import msvcrt

        mode = msvcrt.LK_LOCK if block else msvcrt.LK_NBLCK
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            msvcrt.locking(fd, mode, 1)
        except OSError:
            return False
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | (0 if block else fcntl.LOCK_NB))
    except BlockingIOError:
        return False
    return True


def describe_holder(info: dict[str, Any] | None) -> str:
    """``pid 1234 on host h since 2026-12-20 17:30:02 UTC`` (or what is known of it)."""
    if not info:
        return "another process (it has not written its name yet)"
    since = info.get("since")
    when = (
        time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(since))
        if isinstance(since, int | float)
        else "an unknown time"
    )
    return f"pid {info.get('pid', '?')} on host {info.get('host', '?')} since {when}"


def read_holder(path: str | Path) -> dict[str, Any] | None:
    """The holder's record in a lock file (None if empty or not yet complete)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    try:
        info = json.loads(text)
    except ValueError:
        return None
    return info if isinstance(info, dict) else None


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the file open as ``fd``."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False
    mine = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (mine.st_dev, mine.st_ino)


def _dead_here(info: dict[str, Any]) -> bool:
    """A record left by a process of this host that is gone (killed while holding the lock):
    the new holder has not written its own yet."""
    pid = info.get("pid")
    if info.get("host") != socket.gethostname() or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:  # alive, another user's
        return False
    return False


class StudyLock:
    """The exclusive lock on a result file, for a ``with`` block.

    Parameters
    ----------
    out
        The result file; the lock is ``<out>.lock``.
    wait
        False: raise :class:`StudyBusy` at once if another process holds it. True: block
        until it is free (``on_wait(holder_text)`` is called once first).
    on_wait
        Told who holds the lock when ``wait`` must block.
    """

    def __init__(
        self,
        out: str | Path,
        wait: bool = False,
        on_wait: Callable[[str], None] | None = None,
    ) -> None:
        self.out = Path(out)
        self.path = lock_path(out)
        self.wait = bool(wait)
        self.on_wait = on_wait
        self._fd = -1

    def acquire(self) -> None:
        """Take the lock (see the class); write this process's record into the lock file."""
        unknown = 0
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                got = _lock(fd, block=False)
                if not got:
                    info = read_holder(self.path)
                    if (info is None or _dead_here(info)) and unknown < 50:
                        # the holder writes its record right after taking the lock, and
                        # removes the file just before letting go: look again
                        unknown += 1
                        os.close(fd)
                        time.sleep(0.02)
                        continue
                    holder = describe_holder(info if info and not _dead_here(info) else None)
                    if not self.wait:
                        raise StudyBusy(
                            f"out: {self.out} is being written by {holder} (lock {self.path}); "
                            "wait for that run to end, or give --wait (wait=True) to queue "
                            "behind it"
                        )
                    if self.on_wait is not None:
                        self.on_wait(holder)
                        self.on_wait = None
                    _lock(fd, block=True)
                if not _same_file(fd, self.path):  # removed by the holder that just ended
                    os.close(fd)
                    continue
            except BaseException:
                os.close(fd)
                raise
            break
        self._fd = fd
        record = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.time()}
        data = (json.dumps(record) + "\n").encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, data, 0)

    def release(self) -> None:
        """Remove the lock file and drop the lock (closing the descriptor drops it). Removing
        it while holding the lock is safe: a process that opened it meanwhile finds, once it
        has the lock, that the path no longer names its file (:func:`_same_file`), and opens
        it again."""
        if self._fd >= 0:
            try:
                if fcntl is not None:
                    with contextlib.suppress(OSError):
                        os.unlink(self.path)
                else:  # pragma: no cover - Windows: an open file cannot be removed
                    os.ftruncate(self._fd, 0)
            finally:
                os.close(self._fd)
                self._fd = -1

    def __enter__(self) -> StudyLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
