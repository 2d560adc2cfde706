"""``admc report --tuning DB``: the section from a small tuning's database, its tables against
the TuneResult read independently through Optuna, and bad databases refused before work."""

from __future__ import annotations

import re
from pathlib import Path

import optuna
import pytest

from admc.apps.cli import main
from admc.apps.report import tuning_search
from admc.apps.report.common import Build
from admc.apps.tune import load_tune_spec, tune

SPEC = """
name = "mini"
controller = "dmc"
scenarios = ["step"]
t_end = 2.0
[fixed]
solver = "daqp"
[search]
p = {{low = 10, high = 30, step = 10}}
r = {{choices = [0.01, 1.0]}}
[[objective]]
metric = "iae"
[[objective]]
metric = "control_effort"
[[constraint]]
metric = "sensor_pm_deg"
min = 40.5
[tune]
n_trials = 5
sampler = "nsga2"
population = 4
storage = "{db}"
"""


def test_section_from_a_tuning_database(tmp_path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    path = tmp_path / "mini.toml"
    db = tmp_path / "mini.db"
    path.write_text(SPEC.format(db=db))
    result = tune(load_tune_spec(path), workers=1)
    table = result.sensitivity(n=2, workers=1)
    # the sensitivity's rows at the optimum re-run the best setting: the same values
    at_best = table[table["at_best"]]
    assert len(at_best) == 2 and (at_best["median_iae"] == result.best.value).all()
    assert set(table["param"]) == {"p", "r"} and len(table[table["param"] == "r"]) == 2
    b = Build(tmp_path / "out", None, {})
    (b.root / "fig").mkdir(parents=True)
    parts = tuning_search.write(b, tuning_search.load([db]))
    html = "\n".join(tuning_search.section(parts))
    study = optuna.load_study(study_name="mini", storage=f"sqlite:///{db}")
    complete = [t for t in study.trials if t.state.name == "COMPLETE"]
    assert f"{len(complete)} trials" in html
    feasible = sum(all(v <= 0 for v in t.constraints.values()) for t in complete)
    assert f"{feasible} feasible" in html
    assert "shipped default" in html and "best feasible" in html
    assert (b.root / parts[0]["figure"]).stat().st_size > 0
    assert len(re.findall(r"<table>", html)) == 3  # best/default, front, sensitivity
    assert b.metrics["tuning"][0]["trials"] == len(complete)


def test_report_refuses_a_bad_tuning_database(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    junk = tmp_path / "junk.db"
    junk.write_text("not a database")
    assert main(["report", "--out", str(tmp_path / "r"), "--tuning", str(junk)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "junk.db" in err, err
    assert main(["report", "--out", str(tmp_path / "r"), "--tuning", str(tmp_path)]) == 2
    assert "--tuning" in capsys.readouterr().err
    with pytest.raises(TypeError, match="tunings"):
        tuning_search.load("x.db")  # type: ignore[arg-type]
