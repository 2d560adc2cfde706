"""What every ``admc`` command shares: exit codes, one-line errors, argument types, progress,
the preloads and Ctrl-C handling."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import math
import os
import re
import stat
import sys
import tempfile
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


#: What argparse takes for a value, not an option, after an option: anything starting with
#: a minus and a digit (``-5,5``, ``-1e-3``) or ``-inf``/``-nan``. argparse's own pattern
#: (``-5``, ``-.5`` only) made ``--horizons -5,5`` "expected at least one argument" and
#: ``--dt -1e-3`` "expected one argument" instead of the range check naming the value.
_NEGATIVE_VALUE = re.compile(r"^-(\.?\d|inf|nan)", re.IGNORECASE)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``admc bench: error: argument --steps: ...``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_VALUE  # no admc option looks like -5

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {_one_line(message)}\n")


def _one_line(text: object) -> str:
    return "; ".join(part.strip() for part in str(text).splitlines() if part.strip())


# --- argument types: each raises ArgumentTypeError with the allowed range --------------------


def _parse_int(text: str) -> int:
    """An integer as a user types it: digits with an optional sign (``int`` also takes
    ``1_0`` and `` 2``; at most 30 digits: every admc count is far smaller)."""
    if not re.fullmatch(r"[+-]?\d{1,30}", text.strip()):
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}")
    return int(text)


def _int_in(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: an integer in ``[low, high]``; the error states the range."""

    def parse(text: str) -> int:
        try:
            value = _parse_int(text)
        except argparse.ArgumentTypeError:
            raise argparse.ArgumentTypeError(
                f"expected an integer in [{low:,}, {high:,}], got {text!r}"
            ) from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low:,}, {high:,}], got {value:,}")
        return value

    parse.__name__ = "integer"
    return parse


def _float_in(low: float, high: float, unit: str = "") -> Callable[[str], float]:
    """An argparse type: a finite number in ``[low, high]``; the error states the range."""
    suffix = f" {unit}" if unit else ""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a number in [{low:g}, {high:g}]{suffix}, got {text!r}"
            ) from None
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(
                f"must be in [{low:g}, {high:g}]{suffix}, got {text.strip()}"
            )
        return value

    parse.__name__ = "number"
    return parse


#: Upper limits of the counts the commands take (docs/cli.md, "Limits"): each far above any
#: use here, and each a run that ends (hours, not years).
MAX_STEPS = 1_000_000
MAX_SOAK_STEPS = 100_000_000
MAX_SEEDS = 1000
MAX_SEED = 2**32 - 1
MAX_WORKERS = 256
MAX_REPEATS = 1000
MAX_CALLS = 10_000_000
MAX_HORIZON = 1000

#: ``admc simulate --dt``, seconds: the paper's sampling time is 0.025 s and its §4 tried 0.1
#: and 1e-4 s, "too large a sampling interval ... leading to instability" beyond. Above 0.1 s
#: the PID loop's discretisation breaks down (at 0.5 s the ADMC's loop model grows past 1e100,
#: at 1 s it overflows); below 1e-4 s a minute of flight is over 600,000 samples.
DT_RANGE = (1e-4, 0.1)

#: ``admc simulate``: at most this many samples (``--t-end / --dt``): a trace keeps about
#: 0.6 KB a sample, so 1e6 samples is 0.6 GB and ~10 min of ADMC on a busy 2-core machine.
MAX_SAMPLES = 1_000_000

#: ``--t-end``, seconds (``admc simulate``, ``admc bench simulate``).
T_END_RANGE = (1e-3, 1e5)

#: ``--seed``: numpy's generators take any integer >= 0; 32 bits are plenty and portable.
_seed = _int_in(0, MAX_SEED)


def _positive_int(text: str) -> int:
    """An integer >= 1 (``admc study`` uses it too)."""
    try:
        value = _parse_int(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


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
        p, c = (_parse_int(x) for x in parts)
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(
            f"expected p,c (two integers, e.g. 20,10), got {text!r}"
        ) from None
    if not 1 <= c <= p <= MAX_HORIZON:
        raise argparse.ArgumentTypeError(
            f"need 1 <= c <= p <= {MAX_HORIZON}, got p={p}, c={c} in {text!r}"
        )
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


def _save_csv(frame: Any, path: str | Path, index: bool = False, option: str = "--out") -> None:
    """Write a whole CSV file: a Ctrl-C waits until it is complete; an ``OSError`` names the
    file and ``option``."""
    with _writing(option, path):
        frame.to_csv(path, index=index)


def _check_solver(name: str | None, option: str = "--solver") -> None:
    """An unknown solver name is one line naming ``option`` and listing the names."""
    if name is not None:
        from ...dmc.solve import check_solver_name

        try:
            check_solver_name(name)
        except AdmcError as err:
            text = str(err).removeprefix("solver: ")
            raise CliError(f"{option}: {text}") from err


def _kind(mode: int) -> str:
    """What a non-regular file is, in words."""
    for test, name in (
        (stat.S_ISREG, "a file"),
        (stat.S_ISDIR, "a folder"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "neither a file nor a folder"


def _stat(option: str, path: Path) -> os.stat_result | None:
    """``path``'s status (symbolic links followed), ``None`` when nothing is there."""
    try:
        return path.stat()
    except FileNotFoundError:
        return None
    except NotADirectoryError:  # a file where a folder of the path should be
        return None
    except OSError as err:
        raise CliError(f"{option}: cannot use {path}: {err.strerror or err}") from None
    except ValueError:  # a NUL byte: no file system takes it
        raise CliError(f"{option}: {str(path)!r} contains a NUL character") from None


def _folder_of(option: str, path: Path) -> Path:
    """The folder ``path`` goes into; an error naming the first part of the path that is
    missing or is not a folder."""
    parent = path.parent
    for ancestor in (parent, *parent.parents):
        st = _stat(option, ancestor)
        if st is None:
            continue
        if not stat.S_ISDIR(st.st_mode):
            raise CliError(f"{option}: {ancestor} is {_kind(st.st_mode)}, not a folder")
        if ancestor != parent:
            raise CliError(f"{option}: folder {parent} does not exist")
        return parent
    raise CliError(f"{option}: folder {parent} does not exist")


def _probe_new_file(option: str, path: Path) -> None:
    """Create ``path`` (it does not exist) and remove it again: the OS's own answer to
    "may I write here?" (``os.access`` answers yes to root, even on /sys)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except OSError as err:
        raise CliError(f"{option}: cannot create {path}: {err.strerror or err}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(path)


def _check_output_file(option: str, path: str | None) -> None:
    """Fail before the work, not after it, when a result file cannot be written.

    The name must not be empty; an existing ``path`` must be a regular file we may open for
    writing (a folder, device, FIFO or socket is refused: ``/dev/full`` and ``/dev/zero``
    would fail or fill memory, a FIFO would block); a new one must go into an existing folder
    where the OS lets us create it (tried: the probe file is removed at once).
    """
    if path is None:
        return
    if not path.strip():
        raise CliError(f"{option}: empty file name")
    target = Path(path)
    st = _stat(option, target)
    if st is None:
        _folder_of(option, target)
        _probe_new_file(option, target)
        return
    if stat.S_ISDIR(st.st_mode):
        raise CliError(f"{option}: {path} is a folder, expected a file name")
    if not stat.S_ISREG(st.st_mode):
        raise CliError(f"{option}: {path} is {_kind(st.st_mode)}, not a regular file")
    try:  # append mode: the probe truncates nothing
        fd = os.open(target, os.O_WRONLY | os.O_APPEND)
    except OSError as err:
        raise CliError(f"{option}: cannot write {path}: {err.strerror or err}") from None
    os.close(fd)


def _check_output_folder(option: str, path: str) -> None:
    """Fail before the work when a result folder cannot be made or written: the name must not
    be empty; an existing ``path`` must be a folder where the OS lets us create a file; a new
    one must go into an existing folder where that is true (tried, the probe removed)."""
    if not path.strip():
        raise CliError(f"{option}: empty folder name")
    target = Path(path)
    st = _stat(option, target)
    if st is not None and not stat.S_ISDIR(st.st_mode):
        raise CliError(f"{option}: {path} is {_kind(st.st_mode)}, not a folder")
    where = target if st is not None else _folder_of(option, target)
    try:
        fd, probe = tempfile.mkstemp(prefix=".admc-probe-", dir=where)
    except OSError as err:
        raise CliError(f"{option}: cannot write in {where}: {err.strerror or err}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def _check_input_file(option: str, path: str) -> None:
    """An input file must exist, be a regular file (``/dev/zero`` never ends, a FIFO may
    block) and be readable."""
    if not path.strip():
        raise CliError(f"{option}: empty file name")
    target = Path(path)
    st = _stat(option, target)
    if st is None:
        raise CliError(f"{option}: {path} does not exist")
    if not stat.S_ISREG(st.st_mode):
        raise CliError(f"{option}: {path} is {_kind(st.st_mode)}, not a regular file")
    try:
        fd = os.open(target, os.O_RDONLY)
    except OSError as err:
        raise CliError(f"{option}: cannot read {path}: {err.strerror or err}") from None
    os.close(fd)


def _check_figure_format(option: str, path: str | None) -> None:
    """The figure file's extension must be a format matplotlib writes (an empty name is
    :func:`_check_output_file`'s to report)."""
    if path is None or not path.strip():
        return
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    ext = Path(path).suffix.lstrip(".").lower()
    if ext not in kinds:
        raise CliError(
            f"{option}: unknown figure format {ext or '(none)'!r} of {path} "
            f"(known: {', '.join(sorted(kinds))})"
        )


@contextlib.contextmanager
def _output_errors(option: str, path: str | Path, verb: str = "cannot write") -> Iterator[None]:
    """An ``OSError`` (a full disk, a file-size limit) while ``path`` is written becomes one
    line naming the option and the file (and the file the OS names, when it is another one:
    a figure inside an ``--out`` folder). ``verb`` says what failed (the long commands, which
    also read files, pass ``"failed in"``)."""
    try:
        yield
    except OSError as err:
        where = err.filename if err.filename not in (None, str(path)) else None
        also = f" ({where})" if where is not None else ""
        raise CliError(f"{option}: {verb} {path}{also}: {err.strerror or err}") from err


@contextlib.contextmanager
def _problem_errors(option: str) -> Iterator[None]:
    """admc's :class:`~admc.exceptions.ProblemError` (a result file of another kind, found
    before any run) becomes one line naming the option; its message names the file."""
    from ...exceptions import ProblemError

    try:
        yield
    except ProblemError as err:
        message = str(err).split(": ", 1)[-1]
        raise CliError(f"{option}: {message}") from err


@contextlib.contextmanager
def _writing(option: str, path: str | Path) -> Iterator[None]:
    """Write a result file: Ctrl-C waits until it is complete, and any ``OSError`` becomes one
    line naming the option and the file (:func:`_output_errors`)."""
    with _output_errors(option, path), deferred_sigint():
        yield


def _sub(
    sub: Any,
    name: str,
    help_text: str,
    example: str,
    func: Callable[[argparse.Namespace], int],
    check: Callable[[argparse.Namespace], None] | None = None,
) -> argparse.ArgumentParser:
    """Register a subcommand: ``func(args)`` does the work; ``check(args)``, when given, runs
    first, before the command's heavy imports (:func:`_preload`), and raises
    :class:`CliError` for a bad input."""
    parser: argparse.ArgumentParser = sub.add_parser(
        name,
        help=help_text,
        description=help_text,
        epilog="example:\n" + "\n".join(f"  {line}" for line in example.strip().splitlines()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.set_defaults(func=func, check=check)
    return parser


@contextlib.contextmanager
def _quiet_warnings(debug: bool) -> Iterator[None]:
    """Library warnings (numpy's and scipy's ``RuntimeWarning`` on overflow, deprecations…)
    are not for the terminal: the command's own checks and results say what went wrong.
    ``--debug`` shows them. Worker processes a command starts inherit the filter through
    ``PYTHONWARNINGS`` (restored afterwards: ``main`` may run in-process)."""
    if debug:
        yield
        return
    import warnings

    saved = os.environ.get("PYTHONWARNINGS")
    os.environ["PYTHONWARNINGS"] = "ignore"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        if saved is None:
            os.environ.pop("PYTHONWARNINGS", None)
        else:
            os.environ["PYTHONWARNINGS"] = saved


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
