"""``admc study run|check|plot|report|bench`` (wired into :mod:`admc.apps.cli`).

Errors are admc's own (:class:`~admc.ProblemError`), which the command line turns into one line
and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ...exceptions import ProblemError
from .store import check_file_path

ACTIONS = ("run", "check", "plot", "report", "bench")


def _default_out(study: Any) -> Path:
    return Path("results") / f"{study.name}.csv"


def main(args: argparse.Namespace) -> int:
    """Dispatch ``admc study ACTION``."""
    return {
        "run": _run,
        "check": _check,
        "plot": _plot,
        "report": _plot,
        "bench": _bench,
    }[args.action](args)


def _need_file(args: argparse.Namespace) -> str:
    if not args.file:
        raise ProblemError(f"file: admc study {args.action} needs a study TOML (or a CSV)")
    return str(args.file)


#: Grid points ``admc study check`` builds at most (a sample beyond; ``run`` builds them all).
CHECK_POINTS = 200


def _say(text: str) -> None:
    print(f"admc study: {text}", file=sys.stderr, flush=True)


def _plan(study: Any, workers: int) -> str:
    from .estimate import duration, run_seconds, samples

    return (
        f"study {study.name} ({study.definition}): {study.n_points} grid points x "
        f"{len(study.scenarios)} scenarios x {study.replicates} replicates = {study.n_runs} runs, "
        f"{samples(study)} samples: about {duration(run_seconds(study, workers))} on {workers} "
        f"worker{'s' if workers > 1 else ''} (a rough estimate)"
    )


def _check(args: argparse.Namespace) -> int:
    from .estimate import check_seconds, duration
    from .settings import check_names, check_settings, sample_points
    from .spec import load_study

    study = load_study(_need_file(args))
    print(_plan(study, args.workers or os.cpu_count() or 1), flush=True)
    check_names(study)
    points = sample_points(study, CHECK_POINTS)
    if len(points) < study.n_points:
        longest = max(len(v) for v in study.grid.values())
        cover = (
            "every value of every setting and a random sample"
            if longest <= CHECK_POINTS
            else f"the first {len(points)} values of the longest setting, with the others"
        )
        print(
            f"checking {len(points)} of {study.n_points} grid points ({cover}; "
            f"admc study run builds all {study.n_points} before the first run: about "
            f"{duration(check_seconds(study))})",
            flush=True,
        )
    n = check_settings(study, points=points)
    built = "" if n == study.n_points else f" ({n} of them built here, all by admc study run)"
    print(
        f"study {study.name}: valid; {study.n_points} grid points{built} x "
        f"{len(study.scenarios)} scenarios x {study.replicates} replicates = {study.n_runs} runs"
    )
    return 0


def _run(args: argparse.Namespace) -> int:
    from .runner import ProgressBar, run_study, summarize_statuses
    from .spec import load_study

    study = load_study(_need_file(args))
    out = Path(args.out) if args.out else _default_out(study)
    if out.is_dir():
        raise ProblemError(f"--out: {out} is a folder, expected a CSV file name")
    check_file_path(out, "--out")
    workers = args.workers or os.cpu_count() or 1
    print(f"{_plan(study, workers)} -> {out}{_left(study, out)}", flush=True)
    df = run_study(
        study,
        out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=ProgressBar(every=10),
        chunk=args.chunk or 1,
        retry_failed=args.retry_failed,
        wait=args.wait,
        notify=_say,
    )
    counts = summarize_statuses(df["status"])
    text = ", ".join(f"{k} {v}" for k, v in counts.items())
    print(f"{len(df)} rows in {out} ({text})")
    return 0


def _left(study: Any, out: Path) -> str:
    """``, 60 in the file, 12 to run`` when resuming (the runner re-checks the file)."""
    from .store import read

    try:
        statuses = read(out).statuses()
    except (ProblemError, OSError):
        return ""  # run_study reports it
    there = sum(1 for r in study.runs() if r.key in statuses)
    return f", {there} in the file, {study.n_runs - there} to run" if there else ""


def _frame(args: argparse.Namespace) -> Any:
    from .results import load

    path = Path(_need_file(args))
    options: dict[str, Any] = {
        "bad_lines": "skip" if args.skip_bad_lines else "error",
        "notify": _say,
    }
    if path.suffix == ".toml" and args.out_csv:
        from .spec import load_study

        keys = {r.key for r in load_study(path).runs()}
        return load(args.out_csv, keys=keys, **options)
    if path.suffix != ".toml":
        options.update(
            study=args.name,
            generation=args.generation,
            all_studies=args.all_studies,
            all_generations=args.all_generations,
        )
    return load(path, **options)


def _plot(args: argparse.Namespace) -> int:
    from .results import write_report

    if not args.out:
        raise ProblemError(f"--out: admc study {args.action} needs a folder (--out DIR)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        kind = "a file" if out.is_file() else "not a folder (a device, FIFO...)"
        raise ProblemError(f"--out: {out} is {kind}, expected a folder")
    paths = write_report(
        _frame(args),
        out,
        metric=args.metric,
        x=args.x,
        y=args.y,
        summary_md=args.action == "report",
    )
    for path in paths.values():
        print(path)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from .bench import bench_study

    res = bench_study(args.runs, workers=args.workers or 2, scheduler=args.scheduler)
    print(
        f"{res['runs']} runs ({res['ok']} ok), {res['executor']}, {res['workers']} workers: "
        f"{res['seconds']:.1f} s, {res['runs_per_s']:.1f} runs/s"
    )
    return 0


def add_parser(sub: Any, make: Callable[..., argparse.ArgumentParser], positive: Any) -> None:
    """Add the ``study`` subcommand to the ``admc`` parser."""
    std = make(
        sub,
        "study",
        "tuning studies declared in TOML (studies/, docs/studies.md): run (resumable), check, "
        "plot, report, bench",
        "admc study check studies/horizon.toml\n"
        "admc study run studies/horizon.toml --workers 2\n"
        "admc study report results/horizon.csv --out results/horizon\n"
        "admc study bench --runs 1000 --workers 2",
        main,
    )
    std.add_argument("action", choices=ACTIONS)
    std.add_argument("file", nargs="?", help="the study's TOML file (plot/report: or its CSV)")
    std.add_argument(
        "--out", help="run: CSV file (default results/<name>.csv); plot/report: a folder"
    )
    std.add_argument("--results", dest="out_csv", help="plot/report of a TOML: its CSV file")
    std.add_argument("--workers", type=positive, help="processes (default: one per core)")
    std.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786); bench: local")
    std.add_argument(
        "--chunk",
        type=positive,
        help="run: runs per task, their rows written with one fsync (default 1; a cheap sweep "
        "on Dask wants hundreds: docs/studies.md)",
    )
    std.add_argument("--retry-failed", action="store_true", help="run: redo rows not 'ok'")
    std.add_argument(
        "--wait",
        action="store_true",
        help="run: if another runner writes the CSV, wait for it (default: refuse at once)",
    )
    std.add_argument(
        "--name", help="plot/report of a CSV: the study to keep (default: the last row's)"
    )
    std.add_argument(
        "--generation", help="plot/report of a CSV: the definition hash to keep (default: latest)"
    )
    std.add_argument(
        "--all-studies", action="store_true", help="plot/report: pool every study in the CSV"
    )
    std.add_argument(
        "--all-generations",
        action="store_true",
        help="plot/report: keep rows of earlier definitions too",
    )
    std.add_argument(
        "--skip-bad-lines",
        action="store_true",
        help="plot/report: set aside lines that are not rows (default: refuse the file)",
    )
    std.add_argument("--metric", default="iae", help="plot/report: the metric (default iae)")
    std.add_argument("--x", help="plot/report: the heatmap's x setting")
    std.add_argument("--y", help="plot/report: the heatmap's y setting")
    std.add_argument("--runs", type=positive, default=1000, help="bench: runs (default 1000)")
