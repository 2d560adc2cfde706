"""Ctrl-C that leaves result files consistent and workers quiet.

SIGINT goes to the whole foreground process group: a pool's workers would each print a
``KeyboardInterrupt`` traceback. :func:`ignore_sigint` is the workers' initializer (the parent
alone stops the run), and :func:`deferred_sigint` holds a Ctrl-C back until a row is written
whole, so that a CSV never ends in a partial line (PITFALLS: process pools and result files).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


def ignore_sigint() -> None:
    """Process-pool initializer: the worker ignores Ctrl-C; the parent shuts the pool down."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def deferred_sigint() -> Iterator[None]:
    """Run the block to its end, then raise ``KeyboardInterrupt`` if Ctrl-C came meanwhile.

    Outside the main thread (where signal handlers cannot be set) the block simply runs.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        caught.append(signum)

    previous = signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        raise KeyboardInterrupt
