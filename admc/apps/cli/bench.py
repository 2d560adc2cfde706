"""``admc bench solve|adaptive|peers|simulate|plant``: the benchmarks (docs/performance.md)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from .common import (
    MAX_CALLS,
    MAX_REPEATS,
    MAX_SEEDS,
    MAX_STEPS,
    MAX_WORKERS,
    T_END_RANGE,
    CliError,
    _check_figure_format,
    _check_output_file,
    _check_solver,
    _float_in,
    _horizon_pair,
    _int_in,
    _output_errors,
    _problem_errors,
    _Progress,
    _sub,
    _writing,
)

#: The options each ``bench`` benchmark reads (``--solver`` and ``--horizons`` are checked
#: by the ones that take them): any other is an error rather than silently unused.
_OPTIONS = {
    "solve": {"solver", "horizons", "steps", "no_check"},
    "adaptive": {"steps"},
    "peers": {"contender", "steps", "horizons", "scaling", "plot"},
    "simulate": {"solver", "repeats", "t_end", "calls"},
    "plant": {"calls"},
    "cases": {"seeds", "csv", "workers", "engine"},
    "margins": {"calls"},
    "codegen": {"steps", "repeats"},
}

#: Each option's value when it is not given (``store_true`` flags: False).
_UNSET: dict[str, Any] = {
    "solver": None,
    "horizons": None,
    "steps": None,
    "no_check": False,
    "contender": None,
    "scaling": False,
    "plot": None,
    "repeats": None,
    "t_end": None,
    "calls": None,
    "seeds": None,
    "csv": None,
    "workers": None,
    "engine": None,
}


#: ``admc bench cases``' result file when ``--csv`` is not given.
CASES_CSV = "studies/results/adaptive_benchmark.csv"


def _check(args: argparse.Namespace) -> None:
    """Every option, before the benchmarks are imported: an option the chosen benchmark does
    not read is refused, naming it; then the combinations and the output files."""
    for name, unset in _UNSET.items():
        if name not in _OPTIONS[args.what] and getattr(args, name) != unset:
            flag = "--" + name.replace("_", "-")
            users = [w for w, names in _OPTIONS.items() if name in names]
            raise CliError(
                f"{flag}: not an option of bench {args.what} (only of bench {' / '.join(users)})"
            )
    if args.what == "peers":
        if args.plot and not args.scaling:
            raise CliError("--plot: only with --scaling (the plot is the scaling sweep's)")
        if args.scaling and args.horizons:
            raise CliError("--horizons: not with --scaling (it sweeps c = 1 … 100, p = 4c)")
        if args.horizons and len(args.horizons) > 1:
            raise CliError("--horizons: bench peers takes one P,C pair")
        _check_output_file("--plot", args.plot)
        _check_figure_format("--plot", args.plot)
    if args.what == "simulate" and args.solver and len(args.solver) > 1:
        raise CliError("--solver: bench simulate takes one backend (for DMC and ADMC)")
    if args.what == "cases":
        _check_output_file("--csv", CASES_CSV if args.csv is None else args.csv)


def _bench_cases(args: argparse.Namespace) -> int:
    """The adaptive benchmark (docs/adaptive.md): rows to ``--csv`` as they finish, resumed."""
    from ..bench import cases

    out = CASES_CSV if args.csv is None else args.csv
    seeds = args.seeds or 32
    print(f"admc bench cases — {seeds} seeds, rows in {out}", flush=True)
    with _output_errors("--csv", out, "failed on"), _problem_errors("--csv"):
        rows = cases.run(
            out,
            seeds=seeds,
            workers=args.workers,
            progress=_Progress("runs", 50),
            engine=args.engine or "python",
        )
    print(cases.to_markdown(cases.summary(rows)))
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.what == "codegen":
        from ..bench.codegen import print_bench
        from ..bench.codegen_admc import print_admc_bench

        steps, repeats = args.steps or 1_000_000, args.repeats or 5
        code = print_bench(steps=steps, repeats=repeats)
        print_admc_bench(steps, repeats)  # the default ADMC in C, its own tables
        return code
    if args.what == "cases":
        return _bench_cases(args)
    if args.what == "margins":
        from ..bench.margins import print_margins_bench

        return print_margins_bench(calls=args.calls or 100)
    if args.what == "simulate":
        return _bench_simulate(args)
    if args.what == "plant":
        return _bench_plant(args)
    from ..bench import solve as bench
    from ..bench.common import machine

    if args.what == "adaptive":
        return _bench_adaptive(args)
    if args.what == "peers":
        return _bench_peers(args)
    if args.steps is None:
        args.steps = 2000

    for name in args.solver or []:
        _check_solver(name)
    horizons: tuple[tuple[int, int], ...] = (
        tuple(args.horizons) if args.horizons else bench.HORIZONS
    )
    print(f"admc bench solve — {machine()}")
    print(f"{args.steps} closed-loop steps per row; times of DMC.step after 50 warm-up steps\n")
    print(bench.MARKDOWN_HEAD, flush=True)
    tty = sys.stderr.isatty()

    def on_row(row: bench.BenchRow, done: int, total: int) -> None:
        print(bench.markdown_row(row), flush=True)
        if tty:
            print(f"\r\033[K  rows {done}/{total}", end="", file=sys.stderr, flush=True)

    bench.run(
        solvers=args.solver or None,
        horizons=horizons,
        steps=args.steps,
        check=not args.no_check,
        on_row=on_row,
    )
    if tty:
        print(file=sys.stderr)
    return 0


def _bench_simulate(args: argparse.Namespace) -> int:
    from ..bench import simulate as bench
    from ..bench.common import machine

    solver = args.solver[0] if args.solver else None
    _check_solver(solver)
    args.repeats = args.repeats or 5
    args.t_end = args.t_end or 60.0
    args.calls = args.calls or 20000
    print(f"admc bench simulate — {machine()}")
    print(
        f"admc.simulate at dt = 25 ms, {args.t_end:g} s per run, median of {args.repeats} "
        f"repeats; DMC/ADMC backend {solver or 'default'}; shares of the wall time\n"
    )
    print(bench.LOOP_MARKDOWN_HEAD, flush=True)
    rows = bench.simulate_throughput(
        repeats=args.repeats,
        t_end=args.t_end,
        solver=solver,
        on_row=lambda row, done, total: print(bench.loop_markdown_row(row), flush=True),
    )
    print(f"\nplant backend: {rows[0].plant_backend if rows else '?'}")
    print()
    return _bench_plant(args)


def _bench_plant(args: argparse.Namespace) -> int:
    from ..bench import plant as bench
    from ..bench.common import machine

    args.calls = args.calls or 20000
    if args.what == "plant":
        print(f"admc bench plant — {machine()}")
    print(f"Quadrotor.step per call (perf_counter_ns), {args.calls} calls after 500 warm-up\n")
    print(bench.PLANT_MARKDOWN_HEAD, flush=True)
    for row in bench.plant_timing(calls=args.calls):
        print(bench.plant_markdown_row(row), flush=True)
    return 0


def _bench_adaptive(args: argparse.Namespace) -> int:
    from ..bench import adaptive as bench_adaptive
    from ..bench.common import machine

    steps = args.steps or 4000
    print(f"admc bench adaptive — {machine()}")
    print(f"AdaptiveDMC (RLS variant) p = c = 5, DAQP, {steps} closed-loop steps\n", flush=True)
    result = bench_adaptive.run(steps=steps)
    print(result.to_markdown())
    return 0


def _bench_peers(args: argparse.Namespace) -> int:
    from ...exceptions import ProblemError
    from ..bench import peers as bench_peers
    from ..bench.common import machine

    names = tuple(args.contender) if args.contender else None
    for name in names or ():
        if name not in bench_peers.CONTENDERS:
            raise ProblemError(
                f"--contender: unknown {name!r} (known: {', '.join(bench_peers.CONTENDERS)})"
            )
    print(f"admc bench peers — {machine()}")
    if args.scaling:
        steps = args.steps or 400
        print(f"p = 4c, c in {bench_peers.SCALING_C}, {steps} steps per point\n", flush=True)
        print(bench_peers.MARKDOWN_HEAD, flush=True)
        base: dict[tuple[int, int], float] = {}

        def on_row(row: bench_peers.PeerRow) -> None:
            if row.contender == "admc:daqp":
                base[(row.p, row.c)] = row.median_us
            print(bench_peers.markdown_row(row, base.get((row.p, row.c), math.nan)), flush=True)

        rows = bench_peers.scaling(
            steps=steps, contenders=names or bench_peers.SCALING_CONTENDERS, on_row=on_row
        )
        if args.plot:
            import matplotlib.pyplot as plt

            with _writing("--plot", args.plot):
                fig = bench_peers.plot_scaling(rows, args.plot)
            plt.close(fig)
            print(f"\nplot written to {args.plot}")
        return 0
    steps = args.steps or 1000
    p, c = args.horizons[0] if args.horizons else (5, 5)
    print(f"p = {p}, c = {c}, {steps} closed-loop steps, contenders interleaved\n", flush=True)
    print(bench_peers.to_markdown(bench_peers.run(p, c, steps, names)))
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``bench`` subcommand to the ``admc`` parser."""
    bench = _sub(
        sub,
        "bench",
        "benchmarks: DMC.step per backend and horizon, the adaptive step, peers, the simulate "
        "loop, the plant (docs/performance.md)",
        "admc bench solve --solver daqp --solver osqp --horizons 5,5 20,10 --steps 500\n"
        "admc bench adaptive\nadmc bench peers --contender admc:daqp --contender hand:daqp\n"
        "admc bench peers --scaling --plot docs/scaling.png\n"
        "admc bench simulate --repeats 5\nadmc bench plant --calls 20000\n"
        "admc bench cases --seeds 32 --csv studies/results/adaptive_benchmark.csv\n"
        "admc bench margins --calls 100\nadmc bench codegen --steps 1000000 --repeats 5",
        _bench,
        _check,
    )
    bench.add_argument(
        "what",
        choices=["solve", "adaptive", "peers", "simulate", "plant", "cases", "margins", "codegen"],
        help="solve: DMC.step per backend; adaptive: AdaptiveDMC.step and its parts; "
        "cases: PID/DMC/ADMC over the plant-change, no-change and sensor-fault cases at 0, 1 "
        "and 2 cm of noise (docs/adaptive.md); "
        "peers: admc (Python and C step) against raw OSQP/DAQP, cvxpy, CVXPYgen, qpsolvers, "
        "do-mpc, python-control; "
        "simulate: admc.simulate steps/s per loop; plant: Quadrotor.step per call; "
        "margins: cascade_margins per call, fast against the interconnect reference; "
        "codegen: the generated C step against the Python step (docs/codegen.md)",
    )
    bench.add_argument("--solver", action="append", help="backend (repeatable; default: all)")
    bench.add_argument(
        "--horizons", nargs="+", type=_horizon_pair, metavar="P,C", help="e.g. 5,5 200,50"
    )
    bench.add_argument(
        "--steps",
        type=_int_in(1, MAX_STEPS),
        default=None,
        help=f"closed-loop steps per row, 1 to {MAX_STEPS:,} "
        "(default: solve 2000, adaptive 4000, peers 1000, peers --scaling 400)",
    )
    bench.add_argument("--no-check", action="store_true", help="skip the exact-reference check")
    bench.add_argument(
        "--contender", action="append", help="peers: a contender (repeatable; default: all)"
    )
    bench.add_argument(
        "--scaling", action="store_true", help="peers: sweep c = 1 … 100 with p = 4c"
    )
    bench.add_argument("--plot", metavar="FILE", help="peers --scaling: the log-log plot")
    bench.add_argument(
        "--repeats",
        type=_int_in(1, MAX_REPEATS),
        help=f"simulate: runs per row, 1 to {MAX_REPEATS} (default 5)",
    )
    bench.add_argument(
        "--t-end",
        type=_float_in(*T_END_RANGE, unit="s"),
        help=f"simulate: seconds per run, {T_END_RANGE[0]:g} to {T_END_RANGE[1]:g} (default 60)",
    )
    bench.add_argument(
        "--calls",
        type=_int_in(1, MAX_CALLS),
        help=f"plant, simulate, margins: timed calls, 1 to {MAX_CALLS:,} "
        "(default 20000; margins 100)",
    )
    bench.add_argument(
        "--seeds",
        type=_int_in(1, MAX_SEEDS),
        help=f"cases: seeds per case, 1 to {MAX_SEEDS} (default 32)",
    )
    bench.add_argument("--csv", metavar="FILE", help="cases: the result file (resumed)")
    bench.add_argument(
        "--workers",
        type=_int_in(1, MAX_WORKERS),
        help=f"cases: processes, 1 to {MAX_WORKERS} (default: cores)",
    )
    bench.add_argument(
        "--engine",
        choices=["python", "c"],
        help="cases: c flies every controller with a C path in C (the same rows to rounding; "
        "the oracle and the paper's scheme stay Python; default python)",
    )
