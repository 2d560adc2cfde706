"""``admc tune FILE.toml``: a constrained search over the study runner (docs/tuning.md).

The file is read and validated (its ranges, names, metrics and paths) before any trial: a
bad one is one line and exit code 2. The trials go to the file's SQLite database as they
finish; run the same command again to resume (or to extend with ``--n-trials``).
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from .common import (
    MAX_WORKERS,
    CliError,
    _check_figure_format,
    _check_input_file,
    _check_output_file,
    _int_in,
    _sub,
)

#: A Dask scheduler's address: ``tcp://host:port`` (or another of Dask's protocols).
_ADDRESS = re.compile(r"(tcp|tls|inproc|ucx|ws|wss)://[^\s/]+")


def _check(args: argparse.Namespace) -> None:
    """The file, the figure's path and format, the scheduler's address: before any trial."""
    _check_input_file("FILE", args.file)
    _check_output_file("--plot", args.plot)
    _check_figure_format("--plot", args.plot)
    if args.scheduler is not None and not _ADDRESS.fullmatch(args.scheduler):
        raise CliError(
            f"--scheduler: expected an address like tcp://host:8786, got {args.scheduler!r}"
        )


class _Progress:
    """A tqdm bar on a terminal, else a line every ``every`` trials (and the last)."""

    def __init__(self, every: int = 5) -> None:
        self.tty = sys.stderr.isatty()
        self.every = every
        self.bar: Any = None

    def __call__(self, done: int, feasible: int, total: int) -> None:
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=total, file=sys.stderr, unit="trial", desc="trials")
            self.bar.n = done
            self.bar.set_postfix(feasible=feasible, refresh=False)
            self.bar.refresh()
            if done >= total:
                self.bar.close()
        elif done == total or (done and done % self.every == 0):
            print(f"  trials {done}/{total} (feasible {feasible})", file=sys.stderr, flush=True)


def _tune(args: argparse.Namespace) -> int:
    from ..tune import load_tune_spec, tune

    spec = load_tune_spec(args.file, n_trials=args.n_trials, storage=args.storage)
    print(
        f"tuning {spec.study.name}: {len(spec.search)} parameters, {spec.n_trials} trials "
        f"({spec.sampler}, seed {spec.sampler_seed}) x {len(spec.study.scenarios)} scenarios x "
        f"{spec.study.replicates} replicates -> {spec.storage} (runs: {spec.runs})",
        flush=True,
    )
    result = tune(spec, workers=args.workers, scheduler=args.scheduler, progress=_Progress())
    feasible = sum(t["feasible"] for t in result.trials)
    print(f"{result.n_trials} trials, {feasible} feasible")
    base = result.baseline
    if base is not None:
        state = "feasible" if base["feasible"] else "infeasible"
        print(f"shipped default: {_values(result, base['values'])} ({state}) at {base['params']}")
    best = result.best
    if best is None:
        print("no feasible trial: loosen a constraint or widen the box")
    else:
        print(
            f"best feasible (trial {best.trial}): {_values(result, best.values)} at {best.params}"
        )
    if args.sensitivity:
        table = result.sensitivity(
            n=args.sensitivity, workers=args.workers, scheduler=args.scheduler
        )
        print(table.to_string(index=False))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        handle = result.plot()
        handle["fig"].savefig(args.plot, dpi=120, bbox_inches="tight")
        print(f"figure written to {args.plot}")
    return 0


def _values(result: Any, values: Any) -> str:
    return ", ".join(f"{k} = {v:.4g}" for k, v in zip(result.objectives, values, strict=True))


def add_parser(sub: Any) -> None:
    """Add the ``tune`` subcommand to the ``admc`` parser."""
    tp = _sub(
        sub,
        "tune",
        "search a controller's settings for the best one meeting hard goals (docs/tuning.md)",
        "admc tune studies/tune/dmc_tune.toml\nadmc tune studies/tune/admc_tune.toml --n-trials 80",
        _tune,
        _check,
    )
    tp.add_argument("file", metavar="FILE", help="a tuning TOML file (docs/tuning.md)")
    tp.add_argument("--n-trials", type=_int_in(1, 100_000), help="trials in all (overrides [tune])")
    tp.add_argument("--storage", metavar="DB", help="the SQLite database (overrides [tune])")
    tp.add_argument(
        "--workers",
        type=_int_in(1, MAX_WORKERS),
        help=f"local processes, 1 to {MAX_WORKERS} (default: one a core)",
    )
    tp.add_argument("--scheduler", metavar="ADDRESS", help="a Dask scheduler (tcp://host:8786)")
    tp.add_argument(
        "--sensitivity",
        type=_int_in(2, 50),
        metavar="N",
        help="then vary each parameter over N values around the best (one at a time)",
    )
    tp.add_argument("--plot", metavar="PNG", help="write the trials' figure to this file")
