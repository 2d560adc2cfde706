"""What every ``admc`` command shares: exit codes, one-line errors, argument types, progress,
the preloads and Ctrl-C handling."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NoReturn

from ...exceptions import AdmcError
from ..interrupt import deferred_sigint

#: Exit codes.
EXIT_USAGE = 2
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130

#: Exit code when the reader of our output went away (128 + SIGPIPE, as a shell reports it).
EXIT_BROKEN_PIPE = 141


class CliError(AdmcError):
    """A command-line input is at fault; the message names it (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``admc bench: error: argument --steps: ...``."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_one_line(message)}\n")


def _one_line(text: object) -> str:
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())


# --- argument types: each raises ArgumentTypeError with the allowed range --------------------


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return value


def _horizon_pair(text: str) -> tuple[int, int]:
    parts = text.split(",")
    try:
        p, c = (int(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected p,c (two integers, e.g. 20,10), got {text!r}"
        ) from None
    if not 1 <= c <= p:
        raise argparse.ArgumentTypeError(f"need 1 <= c <= p, got p={p}, c={c} in {text!r}")
    return p, c


# --- progress -------------------------------------------------------------------------------


class _Progress:
    """``label done/total`` on stderr: rewritten in place on a terminal, plain lines otherwise
    (every ``every``-th and the last)."""

    def __init__(self, label: str, every: int = 1) -> None:
        self.label = label
        self.every = max(1, every)
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int, what: str = "") -> None:
        if not (self.tty or done == total or done % self.every == 0):
            return
        text = f"  {self.label} {done}/{total}" + (f" {what}" if what else "")
        if self.tty:
            end = "\n" if done >= total else ""
            print(f"\r\033[K{text}", end=end, file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)


def _save_csv(frame: Any, path: str | Path, index: bool = False) -> None:
    """Write a whole CSV file: a Ctrl-C waits until it is complete."""
    with deferred_sigint():
        frame.to_csv(path, index=index)


def _check_solver(name: str | None) -> None:
    if name is not None:
        from ...dmc.solve import check_solver_name

        check_solver_name(name)


def _check_output_file(option: str, path: str | None) -> None:
    """Fail before the work, not after it, when a result file cannot be written."""
    if path is None:
        return
    target = Path(path)
    if target.is_dir():
        raise CliError(f"{option}: {path} is a folder, expected a file name")
    if not target.parent.is_dir():
        raise CliError(f"{option}: folder {target.parent} does not exist")


def _sub(
    sub: Any, name: str, help_text: str, example: str, func: Callable[[argparse.Namespace], int]
) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = sub.add_parser(
        name,
        help=help_text,
        description=help_text,
        epilog="example:\n" + "\n".join(f"  {line}" for line in example.strip().splitlines()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(func=func)
    return parser


#: The compiled libraries a command imports, loaded with Ctrl-C deferred: a KeyboardInterrupt
#: that lands inside an extension module's initialisation can leave CPython to abort at exit
#: ("PyThreadState_Get: ... GIL is released", exit -6) instead of a clean 130.
_PRELOAD_COMMON = ("numpy", "scipy.linalg", "casadi", "osqp", "daqp")
_PRELOAD_LOOP = (
    "scipy.signal",
    "control",
    "admc.sim.loops",
    "admc.sim.simulate",
    "admc.models.quadrotor",
)
_PRELOAD = {
    "solve": _PRELOAD_COMMON,
    "demo": _PRELOAD_COMMON,
    "simulate": _PRELOAD_COMMON + _PRELOAD_LOOP,
    "bench": _PRELOAD_COMMON + _PRELOAD_LOOP,
    "soak": _PRELOAD_COMMON + _PRELOAD_LOOP,
    "paper": _PRELOAD_COMMON + _PRELOAD_LOOP,
    "report": _PRELOAD_COMMON + _PRELOAD_LOOP,
    "study": _PRELOAD_COMMON + _PRELOAD_LOOP,
}


def _preload(command: str) -> None:
    for name in _PRELOAD.get(command, ()):
        importlib.import_module(name)


#: Test hook (docs/cli.md): the number of an open file descriptor to tell when the command line
#: is parsed; tests/test_import.py waits on it instead of guessing a delay before its Ctrl-C.
_READY_FD_ENV = "ADMC_TEST_READY_FD"


def _announce_parsed(command: str) -> None:
    """With ``ADMC_TEST_READY_FD=N`` set: write ``COMMAND\\n`` to file descriptor N and close it.

    :func:`admc.apps.cli.main` calls it once the arguments are parsed, with Ctrl-C already
    deferred and before :func:`_preload`, so that a test can send SIGINT at a known stage.
    The variable is removed (an in-process second ``main`` or a child process writes nothing);
    unset, this costs one dictionary lookup; a bad value, stdin/stdout/stderr (0-2) or a
    closed descriptor is ignored.
    """
    value = os.environ.pop(_READY_FD_ENV, None)
    if value is None:
        return
    try:
        fd = int(value)
        if fd < 3:
            return
        try:
            os.write(fd, f"{command}\n".encode())
        finally:
            os.close(fd)
    except (ValueError, OSError):
        pass


@contextlib.contextmanager
def _no_second_interrupt() -> Iterator[None]:
    """A second Ctrl-C while the first is being reported would print a traceback: SIGINT is
    ignored for the report, then the previous handler is back (``main`` may run in-process)."""
    import signal

    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except (ValueError, OSError):  # not the main thread (main() called from a thread)
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _forget_interrupt() -> None:
    """Clear CPython's "unhandled KeyboardInterrupt" flag after :func:`main` handled one.

    CPython sets the flag when a ``KeyboardInterrupt`` leaves code run through ``PyRun_*`` —
    which some extension modules do while they are imported — and, at exit, kills the
    process with SIGINT when it is set, even though the interrupt was caught: exit status -2
    instead of 130. Each ``PyRun_*`` call resets it first, so an empty one clears it.
    """
    try:
        import ctypes

        ctypes.pythonapi.PyRun_SimpleString(b"")
    except (ImportError, AttributeError, OSError):  # not CPython: no such flag
        pass


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that Python's flush at exit does not complain again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def _describe(err: BaseException) -> str:
    if isinstance(err, OSError) and err.strerror and err.filename is not None:
        return f"{err.filename}: {err.strerror}"
    return _one_line(err) or type(err).__name__
