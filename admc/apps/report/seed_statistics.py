"""The report's seed-statistics section, not in the paper (single runs there): each case as
defined and with at least 1 and 2 cm of sensor noise over seeds 0 … seeds−1
(:func:`admc.apps.paper.seed_statistics`, ``summarize_statistics``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import rules
from .common import Build, records, verdict
from .figures import statistics_figure
from .html import figure, table, verdict_box


def run(b: Build, seeds: int, cases: tuple[str, ...], workers: int | None) -> Any:
    """One row per (case, controller, noise, seed), in a process pool of ``workers``."""
    from .. import paper

    return paper.seed_statistics(
        seeds=seeds,
        cases=cases,
        workers=workers,
        progress=lambda d, t: b.tick("seed statistics", d, t),
    )


def summarize(b: Build, runs: Any) -> Any:
    """The median and 10-90 % range per case, controller and noise."""
    from .. import paper

    summary = paper.summarize_statistics(runs)
    b.metrics["statistics"] = records(summary)
    return summary


def judge(summary: Any) -> dict[str, str] | None:
    """Fig. 9's ADMC-over-DMC advantage over the seeds: per noise family, the median paired
    ratio below 1 (:func:`.rules.all_of` the families); ``None`` if the case was not run."""
    dist = summary[(summary.case == "disturbance") & (summary.controller == "ADMC")]
    if not len(dist):
        return None
    ratios = ", ".join(
        f"{r.ratio_to_dmc_median:.2f} (worst seed {r.ratio_to_dmc_worst:.2f}) at "
        f"{r.noise * 100:g} cm"
        for r in dist.itertuples()
    )
    below = [bool(r < 1.0) for r in dist.ratio_to_dmc_median]
    fams = [f"{n * 100:g} cm" for n, ok in zip(dist.noise, below, strict=True) if not ok]
    return verdict(
        "not in the paper (single runs)",
        "Fig. 9's ADMC advantage over DMC survives over the seeds, as defined and with sensor "
        "noise (the paper shows one run per case).",
        f"disturbance case, ADMC/DMC IAE paired per seed, median: {ratios}.",
        rules.all_of(below),
        f"not with {', '.join(fams)} of noise" if fams and len(fams) < len(below) else "",
        kind="target",
    )


def draw(b: Build, summary: Any) -> None:
    """Median IAE with its range per case and controller into fig/statistics.png."""
    statistics_figure(summary, b.root / "fig" / "statistics.png")
    b.figs["statistics"] = "fig/statistics.png"


def write(root: Path, runs: Any, summary: Any) -> None:
    """seed_runs.csv (every run) and seed_statistics.csv (the summary)."""
    runs.to_csv(root / "seed_runs.csv", index=False)
    summary.to_csv(root / "seed_statistics.csv", index=False)


def section(
    summary: Any, n_seeds: int, verdicts: dict[str, dict[str, str]], figs: dict[str, str]
) -> list[str]:
    """The section's HTML: the verdict (if any), the figure, the summary table."""
    parts = [f"<h2 id='stats'>Seed statistics ({n_seeds} seeds)</h2>"]
    parts.append(
        "<p>Each case as defined and with at least 1 and 2 cm of sensor noise; a run with nothing "
        "random in it is run once (its range is a point). Ratio: IAE over DMC's, paired per "
        "seed.</p>"
    )
    if "statistics" in verdicts:
        parts.append(verdict_box(verdicts["statistics"]))
    parts.append(figure(figs["statistics"], "seed statistics"))
    parts.append(
        table(
            summary.to_dict(orient="records"),
            [
                "noise",
                "case",
                "controller",
                "iae_median",
                "iae_p10",
                "iae_p90",
                "ratio_to_dmc_median",
                "ratio_to_dmc_worst",
                "switches_max",
                "false_switches_total",
                "detection_delay_max",
                "runs",
            ],
            [
                "noise (m)",
                "case",
                "controller",
                "IAE median",
                "p10",
                "p90",
                "/DMC median",
                "/DMC worst",
                "switches (max)",
                "false switches",
                "detection delay (max)",
                "runs",
            ],
        )
    )
    return parts
