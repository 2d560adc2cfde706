"""``admc report``: the comparison report as a self-contained HTML folder."""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Any

from .common import (
    EXIT_USAGE,
    MAX_SEEDS,
    _check_input_file,
    _check_output_folder,
    _int_in,
    _output_errors,
    _sub,
)


def _check(args: argparse.Namespace) -> None:
    """The folder and the study files, before anything is imported or computed."""
    _check_output_folder("--out", args.out)
    for path in args.study or ():
        _check_input_file("--study", path)
    for path in args.tuning or ():
        _check_input_file("--tuning", path)


def _report(args: argparse.Namespace) -> int:
    try:
        report = importlib.import_module("admc.apps.report")
    except ImportError as err:
        if err.name not in ("admc.apps.report", None):
            raise  # the module exists but something it needs is missing: a real error
        print("admc report: not available in this build", file=sys.stderr)
        return EXIT_USAGE
    tty = sys.stderr.isatty()
    shown: dict[str, int] = {}

    def progress(stage: str, done: int, total: int) -> None:
        if tty:
            end = "\n" if done >= total else ""
            print(f"\r\033[K  {stage} {done}/{total}", end=end, file=sys.stderr, flush=True)
        elif done >= total or shown.get(stage) is None:  # first and last line of each stage
            shown[stage] = done
            print(f"  {stage} {done}/{total}", file=sys.stderr, flush=True)

    extra: dict[str, Any] = {"studies": args.study} if args.study else {}
    if args.tuning:
        extra["tunings"] = args.tuning
    with _output_errors("--out", args.out, "failed in"):
        index = report.write_report(args.out, seeds=args.seeds, progress=progress, **extra)
    print(f"report written to {index}")
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``report`` subcommand to the ``admc`` parser."""
    rep = _sub(
        sub,
        "report",
        "the comparison report as a self-contained HTML folder (DIR/index.html)",
        "admc report --out results/report --seeds 16",
        _report,
        _check,
    )
    rep.add_argument("--out", required=True, metavar="DIR", help="folder for index.html")
    rep.add_argument(
        "--seeds",
        type=_int_in(1, MAX_SEEDS),
        default=16,
        help=f"seeds, 1 to {MAX_SEEDS} (default 16)",
    )
    rep.add_argument(
        "--study",
        action="append",
        metavar="CSV",
        help="a tuning study's result file to include (repeatable; admc study run)",
    )
    rep.add_argument(
        "--tuning",
        action="append",
        metavar="DB",
        help="a tuning database to include (repeatable; admc tune, docs/tuning.md)",
    )
