"""The ``admc`` command line (docs/cli.md).

Subcommands: ``demo``, ``solve``, ``simulate``, ``bench solve``, ``paper``, ``report``,
``study run|check|plot|report|bench``, ``solvers``. The command line never shows a traceback:
a bad file, an unknown name or an out-of-range option is one line on stderr naming what is
wrong and exit code 2;
Ctrl-C is one line and exit code 130; an unexpected internal error is one line (type and
message, exit code 1) unless ``--debug`` asks for the traceback.

The package holds a module per command (``demo``, ``solve``, ``simulate``, ``bench``, ``soak``,
``paper``, ``report``, ``solvers``; ``study`` is :mod:`admc.apps.study.cli`), each with its
handler and an ``add_parser`` that registers its subcommand, and :mod:`admc.apps.cli.common`
with what they share (exit codes, one-line errors, argument types, preloads, Ctrl-C). Every
heavy module is imported inside a handler, so importing this package stays light.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ...exceptions import AdmcError
from ..interrupt import deferred_sigint
from . import bench, demo, export, paper, report, simulate, soak, solve, solvers, tune
from .common import (
    EXIT_BROKEN_PIPE,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    CliError,
    _announce_parsed,
    _describe,
    _forget_interrupt,
    _no_second_interrupt,
    _one_line,
    _Parser,
    _positive_int,
    _preload,
    _quiet_warnings,
    _silence_stdout,
    _sub,
)
from .solve import CONSTRAINT_FIELDS, PROBLEM_FIELDS, problem_from_json, solution_to_json

__all__ = [
    "CONSTRAINT_FIELDS",
    "EXIT_BROKEN_PIPE",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_USAGE",
    "PROBLEM_FIELDS",
    "CliError",
    "build_parser",
    "main",
    "problem_from_json",
    "solution_to_json",
]


def build_parser() -> argparse.ArgumentParser:
    """The ``admc`` argument parser (one-line errors, an example in every ``--help``)."""
    from ... import __version__

    parser = _Parser(
        prog="admc",
        description="Adaptive Dynamic Matrix Control of a quadrotor's altitude (docs/cli.md)",
        epilog="example:\n  admc demo\n  admc simulate --controller admc --scenario disturbance",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"admc {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the traceback of any error instead of one line"
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for command in (demo, solve, simulate, bench, soak, paper, report, export):
        command.add_parser(sub)

    from ..study.cli import add_parser as add_study

    add_study(sub, _sub, _positive_int)

    solvers.add_parser(sub)
    tune.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``admc`` console script; returns the exit code.

    Test hook: with ``ADMC_TEST_READY_FD=N`` the command's name is written to file descriptor
    N once the arguments are parsed, before the command's imports (``common._announce_parsed``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, --version and usage errors
        return stop.code if isinstance(stop.code, int) else EXIT_USAGE
    except KeyboardInterrupt:
        with _no_second_interrupt():
            _forget_interrupt()
            print("admc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    prog = f"admc {args.command}"
    debug = bool(args.debug)
    try:
        with deferred_sigint():  # an extension interrupted in its import can crash CPython
            _announce_parsed(args.command)  # test hook: ADMC_TEST_READY_FD (docs/cli.md)
            check = getattr(args, "check", None)
            if check is not None:  # the command's own input checks, before the heavy imports
                check(args)
            _preload(args.command)
        with _quiet_warnings(debug):
            return int(args.func(args))
    except KeyboardInterrupt:
        with _no_second_interrupt():
            _forget_interrupt()
            print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `admc ... | head`: the reader left; say nothing more
        _silence_stdout()
        return EXIT_BROKEN_PIPE
    except (AdmcError, OSError) as err:
        if debug:
            raise
        print(f"{prog}: {_describe(err)}", file=sys.stderr)
        return EXIT_USAGE
    except Exception as err:
        if debug:
            raise
        print(
            f"{prog}: internal error: {type(err).__name__}: {_one_line(err)} "
            "(rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
