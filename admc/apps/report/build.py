"""The report's orchestrator: :func:`write_report` runs each section in turn (the order
matters: the backend timings first, on a quiet machine; the margins beside the seed statistics),
then draws the figures and writes metrics.json, timings.csv, the traces and index.html."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import (
    backends,
    bands,
    benchmark,
    cases,
    checks,
    header,
    horizon_weight,
    qp_vs_closed_form,
    rls,
    sampling,
    seed_statistics,
    stability_margins,
    summary,
    traces,
    tuning_search,
    tuning_studies,
)
from .backends import BENCH_HORIZONS
from .common import Build, Progress, clean, prepare
from .horizon_weight import HEATMAP_P, HEATMAP_R
from .html import page


def write_report(  # 50 lines are signature and docstring; then one call per section
    out: str | Path,
    *,
    seeds: int = 16,
    progress: Progress | None = None,
    trace_seed: int = 1,
    stat_cases: Sequence[str] | None = None,
    t_end_fine: float = 6.0,
    bench_steps: int = 1000,
    bench_horizons: Sequence[tuple[int, int]] = BENCH_HORIZONS,
    heatmap_p: Sequence[int] = HEATMAP_P,
    heatmap_r: Sequence[float] = HEATMAP_R,
    margins_n_freq: int = 400,
    margins: bool = True,
    workers: int | None = None,
    studies: Sequence[str | Path] = (),
    tunings: Sequence[str | Path] = (),
) -> Path:
    """Build the comparison report in the folder ``out``; returns the path of index.html.

    Parameters
    ----------
    out
        The folder (created if missing; files of an earlier report are overwritten).
    seeds
        Seeds 0 … seeds−1 of the statistics (:func:`admc.apps.paper.seed_statistics`).
    progress
        ``progress(stage, done, total)``, called as each stage advances.
    trace_seed
        The noise seed of the single traces (Figs 7-10, the sampling-time study).
    stat_cases, t_end_fine, bench_steps, bench_horizons, heatmap_p, heatmap_r, margins_n_freq
        Smaller settings for tests; the defaults are the report's. ``t_end_fine``: length (s)
        of the 1e-4 s runs.
    margins
        Compute the margins table (python-control; about 25 s). ``False`` only for tests.
    workers
        Processes of the seed statistics (default: one per CPU).
    studies
        Result files of tuning studies (``admc study run``, docs/studies.md) to include: for
        each, its summary (median and 10-90 % per point over replicates), the best setting per
        scenario, the heatmap and the Pareto fronts (:func:`admc.study.write_report`) under
        ``studies/<file stem>/``, in a section of their own.
    tunings
        Tuning databases (``admc tune``, docs/tuning.md) to include: the best feasible setting
        against the shipped default, the front, the figure and any stored sensitivity.

    Raises
    ------
    InputTypeError
        An argument of the wrong type (``studies="x.csv"``, ``bench_steps="5"``, ``out=123``):
        a :class:`ProblemError` and a ``TypeError``, naming the argument.
    ProblemError
        ``out`` is an existing file or cannot be written, a value out of range
        (``seeds`` or ``bench_steps`` < 1, ``workers=0``, ``t_end_fine=nan``, an unknown
        ``stat_cases`` name), or a study file cannot be read; raised before any work.
    """
    checked_cases = checks.check(
        out,
        seeds,
        progress,
        trace_seed,
        stat_cases,
        t_end_fine,
        bench_steps,
        bench_horizons,
        heatmap_p,
        heatmap_r,
        margins_n_freq,
        margins,
        workers,
        studies,
    )
    study_frames = tuning_studies.load(studies)  # read errors before any work
    tuning_results = tuning_search.load(tunings)
    root = prepare(out)
    load_start = summary.load_average()
    from .. import paper
    from ..bench.common import machine

    cases_run = checked_cases if checked_cases is not None else paper.STAT_CASES
    settings = (seeds, trace_seed, cases_run, t_end_fine, heatmap_p, heatmap_r, margins_n_freq)
    b = Build(root, progress, header.metrics(*settings))
    bench_rows = backends.run(b, bench_horizons, bench_steps)  # first, on a quiet machine
    st_rows, st_traces = sampling.run(b, trace_seed, t_end_fine)
    s4, s4_traces = cases.run(b, trace_seed)
    rls_hist, rls_rows = rls.run(b)
    cf_rows, cf_traces = qp_vs_closed_form.run(b)
    heat = horizon_weight.run(b, heatmap_p, heatmap_r)
    runs, mt = _statistics_beside_margins(
        b, seeds, cases_run, workers, margins_n_freq if margins else None
    )
    stats = seed_statistics.summarize(b, runs)
    seed_bands = bands.run(b, seeds, workers)
    _draw(
        b,
        (s4_traces, seed_bands, seeds),
        rls_hist,
        st_traces,
        cf_traces,
        (heatmap_p, heatmap_r, heat),
        stats,
    )
    study_parts = tuning_studies.write(b, study_frames)
    tuning_parts = tuning_search.write(b, tuning_results)

    bench = benchmark.read(summary.benchmark_path())  # the committed CSV, read, not rerun
    verdicts = _verdicts(s4, rls_rows, st_rows, cf_rows, mt, stats)
    judged_bench = benchmark.judge(bench)
    if judged_bench is not None:
        verdicts["benchmark"] = judged_bench
    b.metrics["verdicts"] = verdicts
    b.metrics["figures"] = dict(sorted(b.figs.items()))
    b.tick("writing", 0, 1)
    csvs = traces.write(root, s4_traces, cf_traces, st_traces, rls_hist)
    csvs += bands.write(root, seed_bands)
    seed_statistics.write(root, runs, stats)
    b.timings += backends.timing_rows(bench_rows)
    load_end = summary.load_average()
    b.timings += [
        {"what": f"load average {when} (1, 5, 15 min)", "load_1": x[0], "load_5": x[1]}
        | {"load_15": x[2]}
        for when, x in (("at the start", load_start), ("at the end", load_end))
    ]
    bench_headline = summary.headline(bench.table) if bench is not None else None
    b.metrics["benchmark_headline"] = bench_headline
    b.metrics["benchmark"] = benchmark.metrics(bench)
    _write_data(b)
    host = machine()
    parts = [
        *header.section(b.metrics, host),
        *summary.section(verdicts, b.metrics, bench_headline, host, (load_start, load_end)),
        *rls.section(rls_rows, verdicts["rls"], b.figs),
        *cases.section(s4, verdicts, b.figs),
        *sampling.section(st_rows, verdicts["sampling"], b.figs),
        *qp_vs_closed_form.section(cf_rows, verdicts["solvers"], b.figs),
        *backends.section(bench_rows, bench_steps),
        *horizon_weight.section(b.figs),
        *seed_statistics.section(stats, seeds, verdicts, b.figs),
        *benchmark.section(bench),
        *stability_margins.section(mt, verdicts),
        *tuning_studies.section(study_parts),
        *tuning_search.section(tuning_parts),
        *traces.section(sorted(csvs)),
    ]
    index = root / "index.html"
    index.write_text(page(b.metrics["versions"]["admc"], parts), encoding="utf-8")
    b.tick("writing", 1, 1)
    return index


def _statistics_beside_margins(
    b: Build, seeds: int, cases_run: tuple[str, ...], workers: int | None, n_freq: int | None
) -> tuple[Any, Any]:
    """The seed statistics' runs, and the margins table (``None`` if ``n_freq`` is) computed
    meanwhile in a process of its own (:class:`.stability_margins.SideMargins`)."""
    pending = stability_margins.SideMargins(n_freq) if n_freq is not None else None
    try:
        runs = seed_statistics.run(b, seeds, cases_run, workers)
        mt = stability_margins.collect(b, pending)
    finally:
        if pending is not None:
            pending.kill()
    return runs, mt


def _draw(
    b: Build,
    s4: tuple[dict[tuple[str, str], Any], dict[str, Any], int],
    rls_hist: dict[float, dict[str, Any]],
    st_traces: dict[tuple[str, str], Any],
    cf_traces: dict[str, Any],
    sweep: tuple[Sequence[int], Sequence[float], Any],
    stats: Any,
) -> None:
    """Every figure into fig/, one "figures" progress step per case and per RLS figure."""
    from .. import paper

    total = len(paper.CASES) + len(rls.RLS_RHOS) + 4
    done = 0

    def drawn() -> None:
        nonlocal done
        done += 1
        b.tick("figures", done, total)

    cases.draw(b, *s4, drawn)
    rls.draw(b, rls_hist, drawn)
    sampling.draw(b, st_traces)
    qp_vs_closed_form.draw(b, cf_traces)
    horizon_weight.draw(b, *sweep)
    seed_statistics.draw(b, stats)
    b.tick("figures", total, total)


def _verdicts(
    s4: Any,
    rls_rows: list[dict[str, float]],
    st_rows: list[dict[str, Any]],
    cf_rows: list[dict[str, Any]],
    mt: Any,
    stats: Any,
) -> dict[str, dict[str, str]]:
    """The paper's claim beside what this run measured, per figure (wording: docs/adaptive.md)."""
    out = {
        "rls": rls.judge(rls_rows),
        **cases.judge(s4),
        "sampling": sampling.judge(st_rows),
        "solvers": qp_vs_closed_form.judge(cf_rows),
    }
    judged = seed_statistics.judge(stats)
    if judged is not None:
        out["statistics"] = judged
    out.update(stability_margins.judge(mt))
    return out


def _write_data(b: Build) -> None:
    """timings.csv and metrics.json (sorted keys, 6 significant digits)."""
    import pandas as pd

    pd.DataFrame(b.timings).to_csv(b.root / "timings.csv", index=False)
    text = json.dumps(clean(b.metrics), indent=1, sort_keys=True, ensure_ascii=False) + "\n"
    (b.root / "metrics.json").write_text(text, encoding="utf-8")
