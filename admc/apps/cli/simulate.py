"""``admc simulate``: one closed-loop run on the nonlinear quadrotor and its metrics."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from .common import (
    DT_RANGE,
    MAX_SAMPLES,
    T_END_RANGE,
    CliError,
    _check_figure_format,
    _check_output_file,
    _check_solver,
    _float_in,
    _save_csv,
    _seed,
    _sub,
    _writing,
)


def _check_samples(t_end: float, dt: float) -> None:
    """``--t-end / --dt`` must be 1 to :data:`MAX_SAMPLES` samples."""
    samples = t_end / dt
    if not 1 <= round(samples) <= MAX_SAMPLES:
        hint = "a longer --t-end" if samples < 1 else "a shorter --t-end or a larger --dt"
        raise CliError(
            f"--t-end: {t_end:g} s at --dt {dt:g} s is {samples:.3g} samples; "
            f"need 1 to {MAX_SAMPLES:,} ({hint})"
        )


def _check(args: argparse.Namespace) -> None:
    """Every option, before the controllers are imported and built."""
    from ...sim.scenarios import SCENARIOS

    if args.scenario not in SCENARIOS:
        raise CliError(
            f"--scenario: unknown {args.scenario!r} (known: {', '.join(sorted(SCENARIOS))})"
        )
    if args.controller == "pid" and args.solver is not None:
        raise CliError("--solver: only for --controller dmc or admc (the PID solves no QP)")
    t_end = SCENARIOS[args.scenario].t_end if args.t_end is None else args.t_end
    _check_samples(t_end, args.dt)
    _check_output_file("--csv", args.csv)
    _check_output_file("--plot", args.plot)
    _check_figure_format("--plot", args.plot)


def _simulate(args: argparse.Namespace) -> int:
    from ...sim.scenarios import SCENARIOS

    _check_solver(args.solver)
    scenario = SCENARIOS[args.scenario]
    if args.t_end is not None:
        scenario = scenario.with_(t_end=args.t_end)

    from ...exceptions import ProblemError
    from ...models.quadrotor import Quadrotor
    from ...sim.loops import admc_loop, dmc_loop, pid_loop
    from ...sim.simulate import simulate

    dt = args.dt
    ctl: Any
    try:
        if args.controller == "pid":
            ctl = pid_loop(dt)
        else:
            factory = dmc_loop if args.controller == "dmc" else admc_loop
            ctl = factory(dt=dt, **({"solver": args.solver} if args.solver else {}))
    except ProblemError as err:  # the controller at this --dt: say which option set it
        raise CliError(f"--dt {dt:g}: the {args.controller} controller: {err}") from err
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
        _save_csv(tr.to_pandas(), args.csv, index=True, option="--csv")
        print(f"\ntrace written to {args.csv}")
    if args.plot is not None:
        fig = tr.plot()["fig"]
        import matplotlib.pyplot as plt

        try:
            with _writing("--plot", args.plot):
                fig.savefig(args.plot)
        finally:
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
        _check,
    )
    sim.add_argument("--controller", required=True, choices=["pid", "dmc", "admc"])
    sim.add_argument("--scenario", required=True, help="a name of admc.SCENARIOS (e.g. ramp)")
    sim.add_argument("--solver", help="QP backend of dmc/admc (default auto: DAQP, else OSQP)")
    sim.add_argument(
        "--seed", type=_seed, default=1, help="seed of noise and gusts, 0 to 2**32-1 (default 1)"
    )
    sim.add_argument(
        "--dt",
        type=_float_in(*DT_RANGE, unit="s"),
        default=0.025,
        help=f"sampling time in s, {DT_RANGE[0]:g} to {DT_RANGE[1]:g} (the paper's §4 range; "
        "default 0.025)",
    )
    sim.add_argument(
        "--t-end",
        type=_float_in(*T_END_RANGE, unit="s"),
        help=f"duration in s (default: the scenario's; at most {MAX_SAMPLES:,} samples)",
    )
    sim.add_argument("--plot", metavar="FILE", help="figure file (.png, .svg, .pdf…)")
    sim.add_argument("--csv", metavar="FILE", help="the trace as CSV")
