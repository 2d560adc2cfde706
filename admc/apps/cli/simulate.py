"""``admc simulate``: one closed-loop run on the nonlinear quadrotor and its metrics."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..interrupt import deferred_sigint
from .common import (
    CliError,
    _check_output_file,
    _check_solver,
    _int,
    _positive_float,
    _save_csv,
    _sub,
)


def _simulate(args: argparse.Namespace) -> int:
    from ...sim.scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise CliError(
            f"--scenario: unknown {args.scenario!r} (known: {', '.join(sorted(SCENARIOS))})"
        )
    if args.controller == "pid" and args.solver is not None:
        raise CliError("--solver: only for --controller dmc or admc (the PID solves no QP)")
    _check_solver(args.solver)
    _check_output_file("--csv", args.csv)
    _check_output_file("--plot", args.plot)
    if args.plot is not None:
        import matplotlib

        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg")
        from matplotlib.figure import Figure

        kinds = Figure().canvas.get_supported_filetypes()
        ext = Path(args.plot).suffix.lstrip(".").lower()
        if ext not in kinds:
            raise CliError(
                f"--plot: unknown figure format {ext or '(none)'!r} of {args.plot} "
                f"(known: {', '.join(sorted(kinds))})"
            )

    from ...models.quadrotor import Quadrotor
    from ...sim.loops import admc_loop, dmc_loop, pid_loop
    from ...sim.simulate import simulate

    dt = args.dt
    ctl: Any
    if args.controller == "pid":
        ctl = pid_loop(dt)
    else:
        factory = dmc_loop if args.controller == "dmc" else admc_loop
        ctl = factory(dt=dt, **({"solver": args.solver} if args.solver else {}))
    scenario = SCENARIOS[args.scenario]
    if args.t_end is not None:
        scenario = scenario.with_(t_end=args.t_end)
    print(
        f"simulating {args.controller} on {args.scenario} ({scenario.t_end:g} s, dt = {dt:g} s)",
        file=sys.stderr,
        flush=True,
    )
    tr = simulate(Quadrotor(), ctl, scenario, dt=dt, seed=args.seed)
    # recovery metrics when the disturbance starts within the run (--t-end may cut it off)
    t_dist = scenario.t_dist if scenario.disturbance and scenario.t_dist < tr.t[-1] else None
    metrics = tr.metrics(t_dist=t_dist)
    width = max(len(k) for k in metrics)
    print(f"## {args.controller} on {args.scenario} (seed {args.seed})\n")
    print(f"{'metric':{width}s}  value")
    for key, value in metrics.items():
        print(f"{key:{width}s}  {value:.6g}")
    if args.csv is not None:
        _save_csv(tr.to_pandas(), args.csv, index=True)
        print(f"\ntrace written to {args.csv}")
    if args.plot is not None:
        fig = tr.plot()["fig"]
        with deferred_sigint():
            fig.savefig(args.plot)
        import matplotlib.pyplot as plt

        plt.close(fig)
        print(f"figure written to {args.plot}")
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``simulate`` subcommand to the ``admc`` parser."""
    sim = _sub(
        sub,
        "simulate",
        "one closed-loop run on the nonlinear quadrotor; prints its metrics",
        "admc simulate --controller dmc --scenario ramp --plot ramp.png --csv ramp.csv",
        _simulate,
    )
    sim.add_argument("--controller", required=True, choices=["pid", "dmc", "admc"])
    sim.add_argument("--scenario", required=True, help="a name of admc.SCENARIOS (e.g. ramp)")
    sim.add_argument("--solver", help="QP backend of dmc/admc (default auto: DAQP, else OSQP)")
    sim.add_argument("--seed", type=_int, default=1, help="seed of noise and gusts (default 1)")
    sim.add_argument("--dt", type=_positive_float, default=0.025, help="sampling time in s")
    sim.add_argument("--t-end", type=_positive_float, help="duration in s (default: scenario's)")
    sim.add_argument("--plot", metavar="FILE", help="figure file (.png, .svg, .pdf…)")
    sim.add_argument("--csv", metavar="FILE", help="the trace as CSV")
