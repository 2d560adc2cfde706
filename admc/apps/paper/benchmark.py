"""``admc paper``'s adaptive benchmark: the issue-15 cases at 0, 1 and 2 cm, every controller,
through :mod:`admc.apps.bench.cases` (the runner ``admc bench cases`` uses: rows appended as they
finish, resumed), and its headline (docs/adaptive.md, "The benchmark")."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

#: The controllers of the headline table: the reference, the filter alone, the default ADMC and
#: the oracle's floor (the file written beside it has every controller).
HEADLINE_CONTROLLERS = ("DMC0", "DMC+filter", "ADMC", "oracle")


def adaptive_benchmark(
    out_csv: str | Path,
    seeds: int,
    *,
    workers: int | None = None,
    cases: Iterable[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) the benchmark's rows into ``out_csv`` for seeds ``0 … seeds-1`` (every
    case, or ``cases``); the
    controllers with a C path fly in C where a compiler exists (the same rows to rounding,
    tests/test_codegen_admc.py), else in Python."""
    from ...codegen.build import compiler
    from ..bench import cases as bench

    engine = "c" if compiler() is not None else "python"
    return bench.run(
        out_csv, seeds=seeds, workers=workers, cases=cases, progress=progress, engine=engine
    )


def headline(rows: list[dict[str, Any]]) -> Any:
    r"""The plant-change rows of :data:`HEADLINE_CONTROLLERS`: the median IAE ratio to DMC₀ and
    to the filtered DMC with the worst seed, the peak, the time back within ±5 cm, the share of
    samples on a thrust limit and the oscillating runs (a DataFrame, one row per case, noise
    and controller)."""
    from ..bench import cases

    table = cases.summary(rows)
    keep = (table.group == "plant change") & table.controller.isin(HEADLINE_CONTROLLERS)
    columns = [
        "case",
        "noise",
        "controller",
        "runs",
        "vs_dmc0",
        "vs_dmc0_worst",
        "vs_filtered",
        "vs_filtered_worst",
        "peak",
        "back_5cm",
        "limit_share",
        "oscillating",
    ]
    return table.loc[keep, columns].reset_index(drop=True)
