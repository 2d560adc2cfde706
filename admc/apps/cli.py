"""The ``admc`` command line (docs/cli.md).

Subcommands: ``demo``, ``solve``, ``simulate``, ``bench solve``, ``paper``, ``report``,
``study run|check|plot|report|bench``, ``solvers``. The command line never shows a traceback:
a bad file, an unknown name or an out-of-range option is one line on stderr naming what is
wrong and exit code 2;
Ctrl-C is one line and exit code 130; an unexpected internal error is one line (type and
message, exit code 1) unless ``--debug`` asks for the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from ..exceptions import AdmcError
from .interrupt import deferred_sigint

#: Exit codes.
EXIT_USAGE = 2
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130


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
        from ..dmc.solve import check_solver_name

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


# --- subcommands ----------------------------------------------------------------------------


def _demo(args: argparse.Namespace) -> int:
    import numpy as np

    from .. import ARXModel, Constraints, DMCProblem, available_solvers, solve

    model = ARXModel.paper()
    s = model.step_response(60)
    cons = Constraints(u_min=-1.0, u_max=1.5, du_min=-0.25, du_max=0.25)
    problem = DMCProblem(
        s,
        p=5,
        c=5,
        r=0.01,
        y=0.0,
        free_response=np.zeros(5),
        setpoint=1.0,
        u_prev=0.0,
        constraints=cons,
    )
    print("admc solve-API demo: the paper's ARX (eqs 6-7), p = c = 5, r = 0.01, a 1 m set-point")
    print(f"constraints: u in [{cons.u_min}, {cons.u_max}], du in [{cons.du_min}, {cons.du_max}]\n")
    wanted = [
        "closed-form",
        "closed-form-clipped",
        "osqp",
        "daqp",
        "qpsolvers:osqp",
        "qpsolvers:daqp",
        "qpsolvers:clarabel",
        "casadi:qpoases",
        "casadi:osqp",
    ]
    names = [n for n in wanted if n in available_solvers()]
    print(
        f"{'solver':22s} {'status':22s} {'du(k)':>10s} {'cost':>10s} {'violation':>10s} {'µs':>8s}"
    )
    for name in names:
        sol = solve(problem, solver=name)
        t_us = (sol.build_time + sol.solve_time) * 1e6
        print(
            f"{name:22s} {sol.status.value:22s} {sol.du[0]:10.5f} {sol.cost:10.5f} "
            f"{sol.violation:10.2e} {t_us:8.1f}"
        )
    print(
        "\nThe closed form (eq. 20) ignores the bounds and says so (unconstrained_violates);"
        "\nclipped, it is feasible but costs more than the QP (infeasible_clipped)."
        "\nThe QP backends agree and respect the bounds."
    )
    return 0


def _read_text(option: str, path: str) -> str:
    try:
        if path == "-":
            return sys.stdin.read()
        return Path(path).read_text()
    except UnicodeDecodeError as err:
        raise CliError(f"{option}: {path} is not a text file ({err.reason})") from err
    except OSError as err:
        raise CliError(f"{option}: cannot read {path}: {err.strerror or err}") from err


#: The JSON schema of ``admc solve``'s input (docs/cli.md): field -> required.
PROBLEM_FIELDS = {
    "step_response": True,
    "p": True,
    "c": True,
    "r": True,
    "y": True,
    "free_response": True,
    "setpoint": True,
    "u_prev": True,
    "alpha": False,
    "constraints": False,
}
CONSTRAINT_FIELDS = ("u_min", "u_max", "du_min", "du_max")


def problem_from_json(data: object, source: str = "problem") -> Any:
    """A :class:`admc.DMCProblem` from the parsed JSON of ``admc solve`` (docs/cli.md).

    Bounds may be a number, ``null`` or absent (no bound). Raises :class:`admc.ProblemError`
    naming the field at fault.
    """
    from ..dmc.problem import Constraints, DMCProblem
    from ..exceptions import ProblemError

    if not isinstance(data, dict):
        raise ProblemError(f"{source}: expected a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(PROBLEM_FIELDS))
    if unknown:
        raise ProblemError(
            f"{source}: unknown field(s) {', '.join(unknown)} (known: {', '.join(PROBLEM_FIELDS)})"
        )
    missing = [k for k, req in PROBLEM_FIELDS.items() if req and k not in data]
    if missing:
        raise ProblemError(f"{source}: missing field(s) {', '.join(missing)}")
    raw = data.get("constraints") or {}
    if not isinstance(raw, dict):
        raise ProblemError(f"constraints: expected an object with {', '.join(CONSTRAINT_FIELDS)}")
    bad = sorted(set(raw) - set(CONSTRAINT_FIELDS))
    if bad:
        raise ProblemError(
            f"constraints: unknown field(s) {', '.join(bad)} "
            f"(known: {', '.join(CONSTRAINT_FIELDS)})"
        )
    defaults = {"u_min": -math.inf, "u_max": math.inf, "du_min": -math.inf, "du_max": math.inf}
    bounds = {k: defaults[k] if raw.get(k) is None else raw[k] for k in CONSTRAINT_FIELDS}
    for key, value in bounds.items():
        if isinstance(value, bool | str | list | dict):
            raise ProblemError(f"constraints.{key}: expected a number or null, got {value!r}")
    kwargs = {k: v for k, v in data.items() if k != "constraints"}
    for key in ("step_response", "free_response"):
        if not isinstance(kwargs[key], list):
            raise ProblemError(f"{key}: expected a list of numbers, got {kwargs[key]!r}")
    return DMCProblem(**kwargs, constraints=Constraints(**bounds))


def _finite_or_none(values: Any) -> Any:
    """JSON has no NaN: non-finite numbers become null."""
    import numpy as np

    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 0:
        x = float(arr)
        return x if math.isfinite(x) else None
    return [float(x) if math.isfinite(x) else None for x in arr.tolist()]


def solution_to_json(sol: Any) -> dict[str, Any]:
    """The JSON object ``admc solve`` prints for a :class:`admc.DMCSolution` (docs/cli.md)."""
    return {
        "solver": sol.solver,
        "status": sol.status.value,
        "du": _finite_or_none(sol.du),
        "u": _finite_or_none(sol.u),
        "y_pred": _finite_or_none(sol.y_pred),
        "y_ref": _finite_or_none(sol.y_ref),
        "cost": _finite_or_none(sol.cost),
        "violation": _finite_or_none(sol.violation),
        "constraints_active": [bool(a) for a in sol.constraints_active],
        "fast_path": bool(sol.fast_path),
        "iterations": int(sol.iterations),
        "build_time": float(sol.build_time),
        "solve_time": float(sol.solve_time),
    }


def _solve(args: argparse.Namespace) -> int:
    from ..dmc.solve import solve

    text = _read_text("PROBLEM", args.problem)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise CliError(
            f"PROBLEM: {args.problem} is not valid JSON: {err.msg} "
            f"(line {err.lineno}, column {err.colno})"
        ) from err
    problem = problem_from_json(data, source="stdin" if args.problem == "-" else args.problem)
    sol = solve(problem, solver=args.solver, fast_path=not args.no_fast_path)
    print(json.dumps(solution_to_json(sol), indent=2))
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from ..sim.scenarios import SCENARIOS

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

    from ..models.quadrotor import Quadrotor
    from ..sim.loops import admc_loop, dmc_loop, pid_loop
    from ..sim.simulate import simulate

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


def _bench_adaptive(args: argparse.Namespace) -> int:
    from .bench import adaptive as bench_adaptive
    from .bench.common import machine

    steps = args.steps or 4000
    print(f"admc bench adaptive — {machine()}")
    print(f"AdaptiveDMC (RLS variant) p = c = 5, DAQP, {steps} closed-loop steps\n", flush=True)
    result = bench_adaptive.run(steps=steps)
    print(result.to_markdown())
    return 0


def _bench_peers(args: argparse.Namespace) -> int:
    from ..exceptions import ProblemError
    from .bench import peers as bench_peers
    from .bench.common import machine

    names = tuple(args.contender) if args.contender else None
    for name in names or ():
        if name not in bench_peers.CONTENDERS:
            raise ProblemError(
                f"--contender: unknown {name!r} (known: {', '.join(bench_peers.CONTENDERS)})"
            )
    if args.plot and not Path(args.plot).resolve().parent.is_dir():  # before the sweep
        raise ProblemError(f"--plot: the folder of {args.plot} does not exist")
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
            fig = bench_peers.plot_scaling(rows, args.plot)
            import matplotlib.pyplot as plt

            plt.close(fig)
            print(f"\nplot written to {args.plot}")
        return 0
    steps = args.steps or 1000
    p, c = args.horizons[0] if args.horizons else (5, 5)
    print(f"p = {p}, c = {c}, {steps} closed-loop steps, contenders interleaved\n", flush=True)
    print(bench_peers.to_markdown(bench_peers.run(p, c, steps, names)))
    return 0


def _soak(args: argparse.Namespace) -> int:
    from . import soak

    tty = sys.stderr.isatty()

    def progress(k: int, n: int) -> None:
        if tty:
            print(f"\r\033[K  step {k:,}/{n:,}", end="", file=sys.stderr, flush=True)

    print(soak.MARKDOWN_HEAD, flush=True)
    ok = True
    loops = ("adaptive", "closed") if args.loop == "both" else (args.loop,)
    for loop in loops:
        if loop == "adaptive":
            report = soak.soak_adaptive(args.steps or 1_000_000, args.seed, progress)
        else:
            report = soak.soak_closed_loop(args.steps or 100_000, args.seed, progress)
        if tty:
            print("\r\033[K", end="", file=sys.stderr)
        print(report.to_markdown(), flush=True)
        details = ", ".join(f"{k} {v:g}" for k, v in report.notes.items())
        print(
            f"  ({details})" + (f"; first: {report.first_exception}" if report.exceptions else "")
        )
        ok = ok and report.ok
    return 0 if ok else 1


def _bench(args: argparse.Namespace) -> int:
    if args.what == "simulate":
        return _bench_simulate(args)
    if args.what == "plant":
        return _bench_plant(args)
    from .bench import solve as bench
    from .bench.common import machine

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
    from .bench import simulate as bench
    from .bench.common import machine

    if args.solver and len(args.solver) > 1:
        raise CliError("--solver: bench simulate takes one backend (for DMC and ADMC)")
    solver = args.solver[0] if args.solver else None
    _check_solver(solver)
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
    from .bench import plant as bench
    from .bench.common import machine

    if args.what == "plant":
        print(f"admc bench plant — {machine()}")
    print(f"Quadrotor.step per call (perf_counter_ns), {args.calls} calls after 500 warm-up\n")
    print(bench.PLANT_MARKDOWN_HEAD, flush=True)
    for row in bench.plant_timing(calls=args.calls):
        print(bench.plant_markdown_row(row), flush=True)
    return 0


def _paper(args: argparse.Namespace) -> int:
    from . import paper

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out: {out} exists and is not a folder")
    cols = [
        "case",
        "controller",
        "iae",
        "tracking_rmse",
        "overshoot",
        "settling_time",
        "recovery_time",
        "peak_deviation",
        "altitude_std_tail",
        "thrust_tv",
        "compute_median_us",
        "compute_p99_us",
        "deadline_misses",
        "switches",
    ]
    out.mkdir(parents=True, exist_ok=True)

    def stage(i: int, name: str) -> None:
        print(f"[{i}/7] {name}", file=sys.stderr, flush=True)

    stage(1, "section 4 cases")
    s4 = paper.section4(seed=args.seed, figures=str(out))
    _save_csv(s4, out / "section4.csv")
    print("## §4: PID vs DMC vs ADMC (dt = 0.025 s)\n")
    print(s4[cols].to_markdown(index=False, floatfmt=".3g"), flush=True)
    stage(2, "sampling times")
    st = paper.sampling_times(seed=args.seed)
    _save_csv(st, out / "sampling_times.csv")
    print("\n## §4: sampling time (step case)\n")
    keep = [
        c
        for c in [
            "dt",
            "controller",
            "iae",
            "overshoot",
            "settling_time",
            "compute_median_us",
            "compute_p99_us",
            "deadline_misses",
            "error",
        ]
        if c in st.columns
    ]
    print(st[keep].to_markdown(index=False, floatfmt=".3g"))
    stage(3, "margins")
    print("\n## Margins on the linear loop (python-control)\n", flush=True)
    mt = paper.margins_table()
    _save_csv(mt, out / "margins.csv")
    print(mt.to_markdown(index=False, floatfmt=".3g"))
    stage(4, "set-point steps")
    print("\n## Set-point steps: overshoot and sustained oscillation\n", flush=True)
    ss = paper.small_steps()
    _save_csv(ss, out / "small_steps.csv")
    print(
        ss.pivot_table(
            index=["controller", "move_box"],
            columns="step_m",
            values=["overshoot_pct", "tail_ptp_rel"],
        ).to_markdown(floatfmt=".3g")
    )
    stage(5, "PID derivative filter")
    print("\n## The PID's derivative filter N (hover 2 cm, 8 seeds; disturbance)\n", flush=True)
    pf = paper.pid_filter_table()
    _save_csv(pf, out / "pid_filter.csv")
    print(pf.to_markdown(index=False, floatfmt=".4g"))
    stage(6, f"seed statistics ({args.seeds} seeds)")
    print(f"\n## Seed statistics ({args.seeds} seeds)\n", flush=True)
    progress = _Progress("runs", every=100)
    runs = paper.seed_statistics(seeds=args.seeds, progress=progress)
    _save_csv(runs, out / "seed_runs.csv")
    summary = paper.summarize_statistics(runs)
    _save_csv(summary, out / "seed_statistics.csv")
    scols = [
        "noise",
        "case",
        "controller",
        "iae_median",
        "iae_p10",
        "iae_p90",
        "ratio_to_dmc_median",
        "ratio_to_dmc_worst",
        "worst_vs_dmc_worst",
        "iae_max_over_min",
        "altitude_std_median",
        "thrust_tv_median",
        "switches_max",
        "false_switches_total",
        "detection_delay_max",
        "return_time_max",
        "runs",
    ]
    print(summary[scols].to_markdown(index=False, floatfmt=".3g"))
    stage(7, "RLS convergence")
    print("\n## Figs 4-5: RLS convergence (1 m step + PWM at hover)\n")
    import pandas as pd

    rls = pd.DataFrame([paper.rls_convergence(rho) for rho in (1e6, 1e4)])
    _save_csv(rls, out / "rls_convergence.csv")
    print(rls.to_markdown(index=False, floatfmt=".4g"))
    print(f"\nCSV files and figures (section4_<case>.png) in {out}/")
    return 0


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

    extra = {"studies": args.study} if args.study else {}
    index = report.write_report(args.out, seeds=args.seeds, progress=progress, **extra)
    print(f"report written to {index}")
    return 0


def _solvers(args: argparse.Namespace) -> int:
    from .. import available_solvers

    print("\n".join(available_solvers()))
    return 0


# --- the parser -----------------------------------------------------------------------------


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


def build_parser() -> argparse.ArgumentParser:
    """The ``admc`` argument parser (one-line errors, an example in every ``--help``)."""
    from .. import __version__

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

    _sub(sub, "demo", "solve one DMC instant with every backend", "admc demo", _demo)

    slv = _sub(
        sub,
        "solve",
        "solve one DMC instant given as JSON; the solution as JSON on stdout",
        "admc solve problem.json --solver daqp\ncat problem.json | admc solve - --solver osqp",
        _solve,
    )
    slv.add_argument(
        "problem", metavar="PROBLEM", help="JSON file (schema: docs/cli.md), - for stdin"
    )
    slv.add_argument("--solver", default="osqp", help="backend or closed form (admc solvers)")
    slv.add_argument(
        "--no-fast-path",
        action="store_true",
        help="always call the QP backend, even when H e satisfies the bounds",
    )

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

    bench = _sub(
        sub,
        "bench",
        "benchmarks: DMC.step per backend and horizon, the adaptive step, peers, the simulate "
        "loop, the plant (docs/performance.md)",
        "admc bench solve --solver daqp --solver osqp --horizons 5,5 20,10 --steps 500\n"
        "admc bench adaptive\nadmc bench peers --contender admc:daqp --contender hand:daqp\n"
        "admc bench peers --scaling --plot docs/scaling.png\n"
        "admc bench simulate --repeats 5\nadmc bench plant --calls 20000",
        _bench,
    )
    bench.add_argument(
        "what",
        choices=["solve", "adaptive", "peers", "simulate", "plant"],
        help="solve: DMC.step per backend; adaptive: AdaptiveDMC.step and its parts; "
        "peers: admc against raw OSQP/DAQP, cvxpy, qpsolvers, do-mpc, python-control; "
        "simulate: admc.simulate steps/s per loop; plant: Quadrotor.step per call",
    )
    bench.add_argument("--solver", action="append", help="backend (repeatable; default: all)")
    bench.add_argument(
        "--horizons", nargs="+", type=_horizon_pair, metavar="P,C", help="e.g. 5,5 200,50"
    )
    bench.add_argument(
        "--steps",
        type=_positive_int,
        default=None,
        help="closed-loop steps per row (default: solve 2000, adaptive 4000, peers 1000)",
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
        "--repeats", type=_positive_int, default=5, help="simulate: runs per row (default 5)"
    )
    bench.add_argument(
        "--t-end", type=_positive_float, default=60.0, help="simulate: seconds per run (60)"
    )
    bench.add_argument(
        "--calls", type=_positive_int, default=20000, help="plant: timed calls (default 20000)"
    )

    sk = _sub(
        sub,
        "soak",
        "long closed loops that must never raise (docs/reliability.md); exit 1 if one breaks",
        "admc soak --loop adaptive --steps 1000000\nadmc soak --loop closed --steps 100000",
        _soak,
    )
    sk.add_argument("--loop", choices=["adaptive", "closed", "both"], default="both")
    sk.add_argument(
        "--steps", type=_positive_int, help="samples (default 1e6 adaptive, 1e5 closed loop)"
    )
    sk.add_argument("--seed", type=_int, default=0, help="seed of noise and events")

    pap = _sub(
        sub,
        "paper",
        "the paper's §4 comparison, margins, seed statistics and Figs 4-5 (docs/adaptive.md)",
        "admc paper --out results/paper --seeds 4",
        _paper,
    )
    pap.add_argument("--out", default="results/paper", help="folder for the CSV files")
    pap.add_argument(
        "--seeds", type=_positive_int, default=16, help="seeds per comparison (default 16)"
    )
    pap.add_argument("--seed", type=_int, default=1, help="measurement-noise seed")

    rep = _sub(
        sub,
        "report",
        "the comparison report as a self-contained HTML folder (DIR/index.html)",
        "admc report --out results/report --seeds 16",
        _report,
    )
    rep.add_argument("--out", required=True, metavar="DIR", help="folder for index.html")
    rep.add_argument("--seeds", type=_positive_int, default=16, help="seeds (default 16)")
    rep.add_argument(
        "--study",
        action="append",
        metavar="CSV",
        help="a tuning study's result file to include (repeatable; admc study run)",
    )

    from .study.cli import add_parser as add_study

    add_study(sub, _sub, _positive_int)

    _sub(sub, "solvers", "list the solver names that work here", "admc solvers", _solvers)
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``admc`` console script; returns the exit code."""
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
            _preload(args.command)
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


#: Exit code when the reader of our output went away (128 + SIGPIPE, as a shell reports it).
EXIT_BROKEN_PIPE = 141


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


if __name__ == "__main__":
    raise SystemExit(main())
