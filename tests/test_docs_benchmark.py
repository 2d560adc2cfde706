"""The benchmark's figures in the docs are the shipped CSV's: docs/adaptive_benchmark.md's
tables are exactly what ``admc bench cases`` prints from studies/results/adaptive_benchmark.csv,
and docs/adaptive.md's "What the margins cost" table's ranges are recomputed from the CSV's
rows here, with pandas, not with the summary code the other test reads.

A rerun that changes the CSV and not the docs (or the other way round) fails here: the stale
tables this test was written after (the default rows from before two changes of the ADMC)
would have."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from admc.apps.bench import cases
from admc.sim.scenarios import PLANT_CHANGE_CASES

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "studies" / "results" / "adaptive_benchmark.csv"


@pytest.fixture(scope="module")
def bench() -> pd.DataFrame:
    return pd.read_csv(CSV)


def _table_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def test_the_benchmark_page_is_what_bench_cases_prints(bench: pd.DataFrame) -> None:
    printed = _table_rows(cases.to_markdown(cases.summary(bench.to_dict("records"))))
    page = _table_rows((ROOT / "docs" / "adaptive_benchmark.md").read_text())
    assert printed, "the summary printed no table"
    assert sorted(printed) == sorted(page)


def _ranges(bench: pd.DataFrame, controller: str) -> list[str]:
    """The median-over-seeds IAE ratio to DMC0, min-max over the plant changes, per noise."""
    rows = bench[bench.case.isin(PLANT_CHANGE_CASES) & (bench.status == "ok")]
    iae = rows.pivot_table(index=["case", "noise", "seed"], columns="controller", values="iae")
    ratio = (iae[controller] / iae["DMC0"]).groupby(level=["case", "noise"]).median()
    by_noise = ratio.unstack("noise")
    return [f"{by_noise[n].min():.2f}-{by_noise[n].max():.2f}" for n in (0.0, 0.01, 0.02)]


@pytest.mark.parametrize(
    ("label", "controller"),
    [
        ("DMC + filter (default)", "DMC+filter"),
        ("ADMC (default)", "ADMC"),
        ("DMC-robust", "DMC-robust"),
        ("ADMC-robust", "ADMC-robust"),
    ],
)
def test_the_margins_cost_table_quotes_the_csv(
    bench: pd.DataFrame, label: str, controller: str
) -> None:
    text = (ROOT / "docs" / "adaptive.md").read_text()
    section = text.split("**What the margins cost**", 1)[1]
    match = re.search(
        r"^\| " + re.escape(label) + r" \| ([^|]+) \| ([^|]+) \| ([^|]+) \|", section, re.M
    )
    assert match is not None, f"no row {label!r} in the margins-cost table"
    quoted = [cell.strip() for cell in match.groups()]
    assert quoted == _ranges(bench, controller)
