"""Measuring a search: the box's whole grid evaluated once, searches replayed against it.

For a box of categorical and stepped int parameters, :func:`evaluate_grid` runs every point
once through the study runner (the runs land in the spec's CSV). A search is then
:func:`admc.apps.tune.tune` itself with that CSV: every run a trial asks for is already
there, so a trial costs its margins and the sampler, and what the search would have cost is
the number of distinct points it visited times a grid point's cost. :func:`trials_to_target`
reads off how many trials the search needed to come within a tolerance of the grid's best
feasible objective. docs/tuning.md has the commands and the numbers::

    python -m admc.apps.tune.replay studies/tune/dmc_tune.toml --seeds 8 --n-trials 60
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...exceptions import ProblemError
from .parse import load_tune_spec
from .spec import TuneSpec


def grid_points(spec: TuneSpec) -> list[dict[str, Any]]:
    """Every point of a discrete box (categorical and int parameters), in product order."""
    for p in spec.search:
        if p.kind == "float":
            raise ProblemError(f"search.{p.name}: a float range has no grid; replay needs choices")
    axes = [p.grid(10**6) for p in spec.search]
    names = [p.name for p in spec.search]
    return [dict(zip(names, v, strict=True)) for v in itertools.product(*axes)]


def evaluate_grid(spec: TuneSpec, workers: int | None = None) -> Any:
    """Every grid point scored (its runs through the study runner, cached in the CSV).

    Returns a DataFrame: the parameters, the objectives (by label), ``feasible``, and the
    wall time of the whole evaluation in ``frame.attrs["seconds"]``.
    """
    import pandas as pd

    from .session import session

    points = grid_points(spec)
    start = time.perf_counter()
    with session(spec, workers) as (_, run):
        outcomes = run(points)
    seconds = time.perf_counter() - start
    rows = []
    for point, out in zip(points, outcomes, strict=True):
        labels = [o.label for o in spec.objectives]
        rows.append({**point, **dict(zip(labels, out.values, strict=True)), **out.constraints})
        rows[-1]["feasible"] = out.feasible
    frame = pd.DataFrame(rows)
    frame.attrs["seconds"] = seconds
    return frame


def trials_to_target(
    values: Sequence[float], feasible: Sequence[bool], target: float, direction: str
) -> int | None:
    """The first trial count (1-based) whose best feasible value so far reaches ``target``
    (``<=`` when minimising); ``None`` if none does."""
    sign = 1.0 if direction == "minimize" else -1.0
    for i, (v, ok) in enumerate(zip(values, feasible, strict=True), start=1):
        if ok and sign * v <= sign * target:
            return i
    return None


def replay(
    spec: TuneSpec, seeds: Sequence[int], n_trials: int, tolerance: float, workers: int | None
) -> tuple[Any, Any]:
    """The grid, then one search per seed against it; the per-seed table."""
    import pandas as pd

    from .search import tune

    grid = evaluate_grid(spec, workers)
    label = spec.objectives[0].label
    direction = spec.objectives[0].direction
    feasible = grid[grid["feasible"]]
    if feasible.empty:
        raise ProblemError("grid: no feasible point; loosen a constraint")
    best = feasible[label].min() if direction == "minimize" else feasible[label].max()
    target = best * (1 + tolerance) if direction == "minimize" else best * (1 - tolerance)
    rows = []
    for seed in seeds:
        db = spec.storage.with_name(f"{spec.storage.stem}_replay_{seed}.db")
        for stale in (db, Path(f"{db}.lock")):
            stale.unlink(missing_ok=True)
        one = dataclasses.replace(spec, sampler_seed=seed, n_trials=n_trials, storage=db)
        start = time.perf_counter()
        result = tune(one, workers=1)
        seconds = time.perf_counter() - start
        values = [t["values"][0] for t in result.trials]
        flags = [t["feasible"] for t in result.trials]
        needed = trials_to_target(values, flags, target, direction)
        upto = result.trials[: needed or len(result.trials)]
        distinct = len({tuple(sorted(t["params"].items())) for t in upto})
        rows.append(
            {
                "seed": seed,
                "trials_needed": needed if needed is not None else math.nan,
                "distinct_points": distinct,
                "best_found": result.best.value if result.best else math.nan,
                "replay_seconds": seconds,
            }
        )
    table = pd.DataFrame(rows)
    table.attrs.update(grid_best=best, target=target, grid_seconds=grid.attrs["seconds"])
    return grid, table


def box_share(
    spec: TuneSpec,
    n: int,
    tolerance: float = 0.10,
    workers: int | None = None,
    best: float | None = None,
) -> dict[str, Any]:
    """How easy the box is to tune: ``n`` uniform random samples of it (Optuna's
    ``RandomSampler``, the spec's seed; the shipped default left out), and the share of them
    that are feasible and within ``tolerance`` of the best feasible first objective (of the
    samples, or ``best`` when a search found a better one)."""
    from .search import tune

    db = spec.storage.with_name(f"{spec.storage.stem}_random.db")
    one = dataclasses.replace(spec, sampler="random", n_trials=n, storage=db, baseline=None)
    start = time.perf_counter()
    result = tune(one, workers=workers)
    seconds = time.perf_counter() - start
    direction = spec.objectives[0].direction
    sign = 1.0 if direction == "minimize" else -1.0
    values = [t["values"][0] for t in result.trials]
    ok = [t["feasible"] for t in result.trials]
    feasible = [v for v, f in zip(values, ok, strict=True) if f]
    ref = min((sign * v for v in feasible), default=math.inf) * sign
    if best is not None:
        ref = best if sign * best < sign * ref else ref
    near = [v for v in feasible if sign * v <= sign * ref + tolerance * abs(ref)]
    return {
        "samples": len(values),
        "feasible_share": len(feasible) / len(values),
        "near_best_share": len(near) / len(values),
        "best": ref,
        "seconds": seconds,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m admc.apps.tune.replay FILE``: the grid and the replayed searches."""
    parser = argparse.ArgumentParser(prog="python -m admc.apps.tune.replay")
    parser.add_argument("file")
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--n-trials", type=int, default=60)
    parser.add_argument("--tolerance", type=float, default=0.05)
    parser.add_argument("--workers", type=int)
    parser.add_argument("--share", type=int, metavar="N", help="box_share with N random samples")
    parser.add_argument("--best", type=float, help="with --share: a best value found by a search")
    args = parser.parse_args(argv)
    if args.share:
        spec = load_tune_spec(args.file)
        found = box_share(spec, args.share, args.tolerance, args.workers, args.best)
        print(" ".join(f"{k}={v:.4g}" for k, v in found.items()))
        return 0
    try:
        spec = load_tune_spec(args.file)
        grid, table = replay(spec, range(args.seeds), args.n_trials, args.tolerance, args.workers)
    except ProblemError as err:
        print(f"replay: {err}", file=sys.stderr)
        return 2
    out = spec.storage.with_name(f"{spec.storage.stem}_grid.csv")
    grid.to_csv(out, index=False)
    table.to_csv(spec.storage.with_name(f"{spec.storage.stem}_replay.csv"), index=False)
    n_points = len(grid)
    print(
        f"grid: {n_points} points, {int(grid['feasible'].sum())} feasible, "
        f"{grid.attrs['seconds']:.1f} s; best feasible {table.attrs['grid_best']:.6g}, "
        f"target {table.attrs['target']:.6g} -> {out}"
    )
    print(table.to_string(index=False))
    med = table["trials_needed"].median()
    dist = table["distinct_points"].median()
    print(
        f"median trials needed {med:g}, median distinct points {dist:g} "
        f"({dist / n_points:.2f} of the grid's cost); replay overhead median "
        f"{table['replay_seconds'].median():.1f} s for {args.n_trials} trials"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
