"""``admc paper``: the paper's §4 comparison, margins, seed statistics, Figs 4-5 and the
adaptive benchmark (docs/adaptive.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .common import (
    MAX_SEEDS,
    CliError,
    _check_output_folder,
    _int_in,
    _output_errors,
    _problem_errors,
    _Progress,
    _save_csv,
    _seed,
    _sub,
    _writing,
)

#: The columns of the §4 table.
SECTION4_COLUMNS = [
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

#: The columns of the sampling-time table (those the table has).
SAMPLING_TIME_COLUMNS = [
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

#: The columns of the seed-statistics summary.
SEED_STATISTICS_COLUMNS = [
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


def _check(args: argparse.Namespace) -> None:
    _check_output_folder("--out", args.out)


def _paper(args: argparse.Namespace) -> int:
    from .. import paper

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CliError(f"--out: cannot create {out}: {err.strerror or err}") from err

    def stage(i: int, name: str) -> None:
        print(f"[{i}/{stages}] {name}", file=sys.stderr, flush=True)

    stages = 8 if args.bench_seeds else 7

    stage(1, "section 4 cases")
    with _output_errors("--out", out, "failed in"):  # its figures are written into the folder
        s4 = paper.section4(seed=args.seed, figures=str(out))
    _save_csv(s4, out / "section4.csv")
    print("## §4: PID vs DMC vs ADMC (dt = 0.025 s)\n")
    print(s4[SECTION4_COLUMNS].to_markdown(index=False, floatfmt=".3g"), flush=True)
    stage(2, "sampling times")
    st = paper.sampling_times(seed=args.seed)
    _save_csv(st, out / "sampling_times.csv")
    print("\n## §4: sampling time (step case)\n")
    keep = [c for c in SAMPLING_TIME_COLUMNS if c in st.columns]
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
    print(summary[SEED_STATISTICS_COLUMNS].to_markdown(index=False, floatfmt=".3g"))
    stage(7, "RLS convergence")
    print("\n## Figs 4-5: RLS convergence (1 m step + PWM at hover)\n")
    import pandas as pd

    rls = pd.DataFrame([paper.rls_convergence(rho) for rho in (1e6, 1e4)])
    _save_csv(rls, out / "rls_convergence.csv")
    print(rls.to_markdown(index=False, floatfmt=".4g"))
    if args.bench_seeds:
        _benchmark(args.bench_seeds, out, stage)
    print(f"\nCSV files and figures (section4_<case>.png) in {out}/")
    return 0


def _benchmark(seeds: int, out: Path, stage: Any) -> None:
    """Stage 8: the adaptive benchmark's rows to ``out/adaptive_benchmark.csv`` (resumed), its
    full tables to ``adaptive_benchmark.md``, the plant-change headline on stdout."""
    from ..bench import cases
    from ..paper.benchmark import adaptive_benchmark, headline

    stage(8, f"adaptive benchmark ({seeds} seeds)")
    print(f"\n## The adaptive benchmark ({seeds} seeds; docs/adaptive.md)\n", flush=True)
    path = out / "adaptive_benchmark.csv"
    with _output_errors("--out", path, "failed on"), _problem_errors("--out"):
        rows = adaptive_benchmark(path, seeds, progress=_Progress("runs", every=100))
    with _writing("--out", out / "adaptive_benchmark.md"):
        (out / "adaptive_benchmark.md").write_text(cases.to_markdown(cases.summary(rows)) + "\n")
    print(headline(rows).to_markdown(index=False, floatfmt=".3g"))


def add_parser(sub: Any) -> None:
    """Add the ``paper`` subcommand to the ``admc`` parser."""
    pap = _sub(
        sub,
        "paper",
        "the paper's §4 comparison, margins, seed statistics and Figs 4-5 (docs/adaptive.md)",
        "admc paper --out results/paper --seeds 4",
        _paper,
        _check,
    )
    pap.add_argument("--out", default="results/paper", help="folder for the CSV files")
    pap.add_argument(
        "--seeds",
        type=_int_in(1, MAX_SEEDS),
        default=16,
        help=f"seeds per comparison, 1 to {MAX_SEEDS} (default 16)",
    )
    pap.add_argument("--seed", type=_seed, default=1, help="measurement-noise seed (default 1)")
    pap.add_argument(
        "--bench-seeds",
        type=_int_in(0, MAX_SEEDS),
        default=4,
        help=f"seeds of the adaptive benchmark, 0 (skip it) to {MAX_SEEDS} (default 4; "
        "the committed one has 32: admc bench cases --seeds 32)",
    )
