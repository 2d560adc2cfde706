"""Study results: load, summaries over replicates, Pareto fronts, figures and the report
(issue 9, item 6), checked on hand-made frames and brute force."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc.apps.cli import main
from admc.apps.study import Study, best, heatmap, load, pareto, pareto_front, run_study, summary
from admc.apps.study.store import columns


def _frame() -> pd.DataFrame:
    """A result frame by hand: p x c x 2 scenarios x 5 replicates, iae = p + 10 c + i."""
    study = Study("h", "dmc", ("step", "noise"), grid={"p": (10, 20), "c": (1, 2)}, replicates=5)
    rows = []
    for run in study.runs():
        s = dict(run.settings)
        iae = s["p"] + 10 * s["c"] + run.replicate + (100 if run.scenario == "noise" else 0)
        rows.append(
            {
                **run.identity(),
                "status": "ok" if run.replicate < 4 else "error",
                "error": "",
                "iae": float(iae),
                "thrust_tv": float(100 - s["p"]),
                "compute_median_us": float(s["c"]),
            }
        )
    return pd.DataFrame(rows).reindex(columns=columns(study))


def test_summary_gives_median_and_10_90_over_the_ok_replicates() -> None:
    table = summary(_frame())
    assert len(table) == 8 and set(table["runs"]) == {5} and set(table["ok"]) == {4}
    row = table[(table.scenario == "noise") & (table.p == 20) & (table.c == 2)].iloc[0]
    ok = 100 + 20 + 20 + np.arange(4.0)  # replicates 0..3; the error row is left out
    assert row["iae_median"] == pytest.approx(np.median(ok), abs=1e-12)
    assert row["iae_p10"] == pytest.approx(ok[0] + 0.3 * 1, abs=1e-12)  # linear, by hand
    assert row["iae_p90"] == pytest.approx(ok[0] + 2.7 * 1, abs=1e-12)


def test_best_setting_per_scenario() -> None:
    table = best(_frame(), "iae")
    assert list(table["scenario"]) == ["noise", "step"]
    assert (table["p"] == 10).all() and (table["c"] == 1).all()


@settings(max_examples=60, derandomize=True, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=25))
def test_pareto_front_matches_brute_force(points: list[tuple[int, int]]) -> None:
    x = np.array([p[0] for p in points], dtype=float)
    y = np.array([p[1] for p in points], dtype=float)
    front = set(pareto_front(x, y).tolist())
    for i, j in itertools.product(range(len(x)), repeat=2):
        if i in front:  # nothing dominates a front point
            assert not (x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]))
    for i in set(range(len(x))) - front:  # every other point is dominated by some point
        assert any(
            x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]) for j in range(len(x))
        )


def test_figures_carry_the_medians() -> None:
    frame = _frame()
    fig = heatmap(frame, "p", "c", "iae")
    panels = [ax for ax in fig.axes if ax.images]  # the colour bars have none
    assert [ax.get_title() for ax in panels] == ["noise: median iae", "step: median iae"]
    cells = panels[1].images[0].get_array()  # step: rows c = 1, 2; columns p = 10, 20
    expected = [[10 + 10 + 1.5, 20 + 10 + 1.5], [10 + 20 + 1.5, 20 + 20 + 1.5]]
    np.testing.assert_allclose(np.asarray(cells), expected, rtol=0, atol=1e-12)
    fig = pareto(frame, "iae", "thrust_tv")
    assert len(fig.axes) == 2 and fig.axes[0].get_xlabel() == "median iae"
    with pytest.raises(admc.ProblemError, match=r"^metric: 'nope'"):
        heatmap(frame, metric="nope")


def test_load_of_a_toml_gives_the_current_rows_and_report_writes_files(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    toml = tmp_path / "q.toml"
    toml.write_text(
        'name = "q"\ncontroller = "dmc"\nscenarios = ["step"]\nt_end = 2.0\n'
        '[fixed]\nsolver = "daqp"\nthrust_limits = false\n[grid]\nr = [0.01, 1.0]\np = [10, 20]\n'
    )
    monkeypatch.chdir(tmp_path)
    study = admc.apps.study.load_study(toml)
    run_study(study, Path("results/q.csv"), workers=1)
    old = Study("q", "dmc", ("step",), grid={"r": (0.01, 1.0), "p": (10, 20)}, t_end=3.0,
                fixed={"solver": "daqp", "thrust_limits": False})  # fmt: skip
    run_study(old, Path("results/q.csv"), workers=1)
    notes: list[str] = []
    latest = load("results/q.csv", notify=notes.append)  # the last row's generation
    assert len(latest) == 4 and set(latest["t_end"]) == {3.0}
    assert len(notes) == 1 and "set aside 4 rows of other generations" in notes[0]
    assert len(load("results/q.csv", all_generations=True, notify=notes.append)) == 8
    assert len(load(toml)) == 4
    assert set(load(toml)["t_end"]) == {2.0}
    assert main(["study", "report", str(toml), "--out", "rep"]) == 0
    for name in ("heatmap.png", "pareto_effort.png", "pareto_compute.png", "summary.md"):
        assert (tmp_path / "rep" / name).stat().st_size > 0
    assert "| step |" in (tmp_path / "rep" / "summary.md").read_text()
    assert main(["study", "plot", "results/q.csv", "--out", "fig"]) == 0
    assert not (tmp_path / "fig" / "summary.md").exists()
    capsys.readouterr()
    assert main(["study", "plot", "results/q.csv"]) == 2
    assert capsys.readouterr().err.strip() == (
        "admc study: --out: admc study plot needs a folder (--out DIR)"
    )
    assert main(["study", "plot", "results/none.csv", "--out", "x"]) == 2
    assert os.listdir(tmp_path / "results") == ["q.csv"]
