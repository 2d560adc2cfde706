"""``admc export``: a configured cascade as a C99 library folder (docs/codegen.md)."""

from __future__ import annotations

import argparse
from typing import Any

from .common import DT_RANGE, CliError, _check_solver, _float_in, _int_in, _sub


def _check(args: argparse.Namespace) -> None:
    """The options, before anything is imported or written."""
    if args.controller == "pid" and (args.solver or args.p or args.c or args.sigma_y):
        raise CliError("--solver, --p, --c, --sigma-y: only for --controller dmc or admc")
    if args.p is not None and args.c is not None and args.c > args.p:
        raise CliError(f"--c: {args.c} is above --p {args.p} (need 1 <= c <= p)")


def _export(args: argparse.Namespace) -> int:
    from ...exceptions import ProblemError
    from ...sim.export import export
    from ...sim.loops import admc_loop, dmc_loop, pid_loop

    _check_solver(args.solver)
    kwargs: dict[str, Any] = {"dt": args.dt}
    try:
        if args.controller == "pid":
            ctl = pid_loop(args.dt)
        else:
            for name in ("solver", "p", "c", "sigma_y"):
                if getattr(args, name) is not None:
                    kwargs[name] = getattr(args, name)
            # the ADMC's filter needs a declared noise: the paper's 2 cm unless given
            loop = admc_loop if args.controller == "admc" else dmc_loop
            ctl = loop(**kwargs)
    except ProblemError as err:
        raise CliError(f"the {args.controller} controller: {err}") from err
    result = export(ctl, args.folder, plant=args.plant, overwrite=args.overwrite)
    print(f"wrote {len(result.files)} files to {result.folder}")
    print(f"build: cd {result.folder} && make   (or: {result.build_command})")
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``export`` subcommand to the ``admc`` parser."""
    parser = _sub(
        sub,
        "export",
        "write a configured cascade (DMC + PID + Kalman filter, or the default ADMC with its "
        "adaptation) as a C99 library folder",
        "admc export build/controller --plant\n"
        "admc export build/dmc_filter --sigma-y 0.02 --p 20 --c 5\n"
        "admc export build/admc --controller admc --sigma-y 0.02 --plant",
        _export,
        _check,
    )
    parser.add_argument("folder", help="the folder to write (created; must be empty)")
    parser.add_argument(
        "--controller",
        choices=["dmc", "admc", "pid"],
        default="dmc",
        help="dmc (dmc_loop), admc (admc_loop: the default ADMC; --sigma-y default 0.02) or "
        "pid (pid_loop)",
    )
    parser.add_argument("--solver", help="QP backend (default auto: DAQP; only DAQP has C)")
    parser.add_argument("--p", type=_int_in(1, 1000), help="prediction horizon (default 20)")
    parser.add_argument("--c", type=_int_in(1, 64), help="control horizon (default 5)")
    parser.add_argument(
        "--sigma-y",
        type=_float_in(1e-6, 1e3, unit="m"),
        help="declared sensor noise: the Kalman filter in the feedback path (default none)",
    )
    parser.add_argument(
        "--dt",
        type=_float_in(*DT_RANGE, unit="s"),
        default=0.025,
        help=f"sampling time in s, {DT_RANGE[0]:g} to {DT_RANGE[1]:g} (default 0.025)",
    )
    parser.add_argument(
        "--plant", action="store_true", help="also write the quadrotor's step (CasADi C)"
    )
    parser.add_argument(
        "--overwrite", action="store_true", help="write into a folder that is not empty"
    )
