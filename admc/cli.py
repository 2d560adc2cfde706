"""The ``admc`` command line: ``demo``, ``bench solve``, ``paper``, ``study run``, ``solvers``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


def _demo(args: argparse.Namespace) -> int:
    import numpy as np

    from . import ARXModel, Constraints, DMCProblem, available_solvers, solve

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
        f"{'solver':22s} {'status':12s} {'du(k)':>10s} {'cost':>10s} {'violation':>10s} {'µs':>8s}"
    )
    for name in names:
        sol = solve(problem, solver=name)
        t_us = (sol.build_time + sol.solve_time) * 1e6
        print(
            f"{name:22s} {sol.status.value:12s} {sol.du[0]:10.5f} {sol.cost:10.5f} "
            f"{sol.violation:10.2e} {t_us:8.1f}"
        )
    print("\nThe closed form (eq. 20) ignores the bounds; the QP backends agree and respect them.")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from . import bench

    if args.what != "solve":
        print(f"admc bench: unknown benchmark {args.what!r} (known: solve)", file=sys.stderr)
        return 2
    horizons: tuple[tuple[int, int], ...] = bench.HORIZONS
    if args.horizons:
        pairs = [hc.split(",") for hc in args.horizons]
        horizons = tuple((int(p), int(c)) for p, c in pairs)
    rows = bench.run(
        solvers=args.solver or None, horizons=horizons, steps=args.steps, check=not args.no_check
    )
    print(f"admc bench solve — {bench.machine()}")
    print(f"{args.steps} closed-loop steps per row; times of DMC.step after 50 warm-up steps\n")
    print(bench.to_markdown(rows))
    return 0


def _paper(args: argparse.Namespace) -> int:
    from pathlib import Path

    from . import paper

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
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    s4 = paper.section4(seed=args.seed, figures=str(out))
    s4.to_csv(out / "section4.csv", index=False)
    print("## §4: PID vs DMC vs ADMC (dt = 0.025 s)\n")
    print(s4[cols].to_markdown(index=False, floatfmt=".3g"))
    st = paper.sampling_times(seed=args.seed)
    st.to_csv(out / "sampling_times.csv", index=False)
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
    print("\n## Margins on the linear loop (python-control)\n", flush=True)
    mt = paper.margins_table()
    mt.to_csv(out / "margins.csv", index=False)
    print(mt.to_markdown(index=False, floatfmt=".3g"))
    print("\n## Set-point steps: overshoot and sustained oscillation\n", flush=True)
    ss = paper.small_steps()
    ss.to_csv(out / "small_steps.csv", index=False)
    print(
        ss.pivot_table(
            index=["controller", "move_box"],
            columns="step_m",
            values=["overshoot_pct", "tail_ptp_rel"],
        ).to_markdown(floatfmt=".3g")
    )
    print("\n## The PID's derivative filter N (hover 2 cm, 8 seeds; disturbance)\n", flush=True)
    pf = paper.pid_filter_table()
    pf.to_csv(out / "pid_filter.csv", index=False)
    print(pf.to_markdown(index=False, floatfmt=".4g"))
    print(f"\n## Seed statistics ({args.seeds} seeds)\n", flush=True)
    tty = sys.stderr.isatty()

    def progress(done: int, total: int) -> None:
        if tty or done == total or done % 100 == 0:
            end = "\r" if tty and done < total else "\n"
            print(f"  runs {done}/{total}", end=end, file=sys.stderr, flush=True)

    runs = paper.seed_statistics(seeds=args.seeds, progress=progress)
    runs.to_csv(out / "seed_runs.csv", index=False)
    summary = paper.summarize_statistics(runs)
    summary.to_csv(out / "seed_statistics.csv", index=False)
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
    print("\n## Figs 4-5: RLS convergence (1 m step + PWM at hover)\n")
    import pandas as pd

    rls = pd.DataFrame([paper.rls_convergence(rho) for rho in (1e6, 1e4)])
    rls.to_csv(out / "rls_convergence.csv", index=False)
    print(rls.to_markdown(index=False, floatfmt=".4g"))
    print(f"\nCSV files and figures (section4_<case>.png) in {out}/")
    return 0


def _study(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .study import load_study, run_study

    study = load_study(args.file)
    out = Path(args.out) if args.out else Path("results") / f"{study.name}.csv"
    n = sum(1 for _ in study.points())
    print(f"study {study.name}: {n} runs -> {out}")
    df = run_study(study, out, workers=args.workers, scheduler=args.scheduler)
    print(f"{len(df)} rows in {out}")
    return 0


def _solvers(args: argparse.Namespace) -> int:
    from . import available_solvers

    print("\n".join(available_solvers()))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``admc`` console script."""
    parser = argparse.ArgumentParser(prog="admc", description="Adaptive Dynamic Matrix Control")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="solve one DMC instant with every backend")
    demo.set_defaults(func=_demo)
    bench = sub.add_parser("bench", help="benchmarks (see docs/performance.md)")
    bench.add_argument("what", choices=["solve"], help="which benchmark")
    bench.add_argument("--solver", action="append", help="backend (repeatable; default: all)")
    bench.add_argument("--horizons", nargs="*", help="p,c pairs, e.g. 5,5 200,50")
    bench.add_argument("--steps", type=int, default=2000, help="closed-loop steps per row")
    bench.add_argument("--no-check", action="store_true", help="skip the exact-reference check")
    bench.set_defaults(func=_bench)
    pap = sub.add_parser("paper", help="the paper's §4 comparison and Figs 4-5 (docs/adaptive.md)")
    pap.add_argument("--out", default="results/paper", help="folder for the CSV files")
    pap.add_argument("--seeds", type=int, default=16, help="seeds per comparison (default 16)")
    pap.add_argument("--seed", type=int, default=1, help="measurement-noise seed")
    pap.set_defaults(func=_paper)
    std = sub.add_parser("study", help="run a study declared in a TOML file (studies/)")
    std.add_argument("action", choices=["run"])
    std.add_argument("file", help="the study's TOML file")
    std.add_argument("--out", help="CSV file (default results/<name>.csv)")
    std.add_argument("--workers", type=int, help="processes (default: one per core)")
    std.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786)")
    std.set_defaults(func=_study)
    lst = sub.add_parser("solvers", help="list the solver names that work here")
    lst.set_defaults(func=_solvers)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
