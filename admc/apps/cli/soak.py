"""``admc soak``: long closed loops that must never raise (docs/reliability.md)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .common import MAX_SOAK_STEPS, _int_in, _seed, _sub


def _soak(args: argparse.Namespace) -> int:
    from .. import soak

    tty = sys.stderr.isatty()

    def progress(k: int, n: int) -> None:
        if tty:
            print(f"\r\033[K  step {k:,}/{n:,}", end="", file=sys.stderr, flush=True)

    print(soak.MARKDOWN_HEAD, flush=True)
    ok = True
    loops = ("adaptive", "closed") if args.loop == "both" else (args.loop,)
    for loop in loops:
        if loop == "adaptive":
            report = soak.soak_adaptive(
                args.steps or 1_000_000, args.seed, progress, engine=args.engine
            )
        else:
            report = soak.soak_closed_loop(
                args.steps or 100_000, args.seed, progress, engine=args.engine
            )
        if tty:
            print("\r\033[K", end="", file=sys.stderr)
        print(report.to_markdown(), flush=True)
        details = ", ".join(f"{k} {v:g}" for k, v in report.notes.items())
        print(
            f"  ({details})" + (f"; first: {report.first_exception}" if report.exceptions else "")
        )
        ok = ok and report.ok
    return 0 if ok else 1


def add_parser(sub: Any) -> None:
    """Add the ``soak`` subcommand to the ``admc`` parser."""
    sk = _sub(
        sub,
        "soak",
        "long closed loops that must never raise (docs/reliability.md); exit 1 if one breaks",
        "admc soak --loop adaptive --steps 1000000\nadmc soak --loop closed --steps 100000\n"
        "admc soak --loop closed --engine c",
        _soak,
    )
    sk.add_argument("--loop", choices=["adaptive", "closed", "both"], default="both")
    sk.add_argument(
        "--steps",
        type=_int_in(10, MAX_SOAK_STEPS),
        help=f"samples, 10 to {MAX_SOAK_STEPS:.0e} (default 1e6 adaptive, 1e5 closed loop)",
    )
    sk.add_argument("--seed", type=_seed, default=0, help="seed of noise and events (default 0)")
    sk.add_argument(
        "--engine",
        choices=["python", "c"],
        default="python",
        help="the DMC step: python (default) or c, generated C (DMC(engine='c'), docs/codegen.md)",
    )
