"""admc tune: each result against something independent.

The objective values against the study runner's own grid over the same points (pandas'
median of its rows), the best against enumeration of a toy box, the constraint values
against :func:`admc.linear.cascade_margins` called directly, the Pareto front against a
brute-force non-dominated filter (and Optuna's ``best_trials``), the trials of a run killed
by SIGKILL and resumed against an uninterrupted run, and bad files against the command
line's one-line, exit-2 contract (nothing written).
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admc.apps.cli import main
from admc.apps.tune import (
    TuneSpec,
    load_tune_spec,
    load_tuning,
    non_dominated,
    spec_from_dict,
    tune,
)

ROOT = Path(__file__).resolve().parents[1]

#: A tiny box: 2 x 2 points, one short scenario; every run takes a fraction of a second.
TOY = """
name = "toy"
controller = "dmc"
scenarios = ["step"]
t_end = 2.0
[fixed]
solver = "daqp"
[search]
p = {{low = 10, high = 20, step = 10}}
r = {{choices = [0.01, 1.0]}}
[[objective]]
metric = "iae"
{extra}
[tune]
n_trials = {n_trials}
sampler = "{sampler}"
sampler_seed = {seed}
n_startup = 2
batch = {batch}
storage = "{storage}"
"""

PM_MIN = 40.5  # the toy's sensor phase margins straddle it (38.5 .. 41.6 degrees)


def _write(tmp: Path, name: str = "toy.toml", **kw: object) -> Path:
    values = {"extra": "", "n_trials": 6, "sampler": "random", "batch": 1, "seed": 0}
    values.update(kw)
    values.setdefault("storage", str(tmp / "toy.db"))
    path = tmp / name
    path.write_text(TOY.format(**values))
    return path


def test_objective_and_best_match_the_study_grid(tmp_path: Path) -> None:
    """The values tune gives its trials equal the median IAE of the same points run as a
    study grid (admc.study.run_study, pandas), and its best is the grid's best."""
    from admc.apps.study import run_study, study_from_dict

    spec = load_tune_spec(_write(tmp_path, n_trials=8))  # seed 0: its draws cover the box
    result = tune(spec, workers=1)
    grid = study_from_dict(
        {
            "name": "toy_grid",
            "controller": "dmc",
            "scenarios": ["step"],
            "t_end": 2.0,
            "fixed": {"solver": "daqp"},
            "grid": {"p": [10, 20], "r": [0.01, 1.0]},
        }
    )
    rows = run_study(grid, tmp_path / "grid.csv", workers=1)
    truth = rows.groupby(["p", "r"])["iae"].median().to_dict()
    seen = {(t["params"]["p"], t["params"]["r"]): t["values"][0] for t in result.trials}
    assert set(seen) == set(truth), "the seeded random search visits all four points"
    for point, value in seen.items():
        assert value == truth[point]  # the same runs, the same seeds: bit for bit
    assert result.best is not None
    assert result.best.value == min(truth.values())
    assert result.n_trials == 8
    base = result.baseline  # the shipped default p = 20, r = 0.01 is trial 0
    assert base is not None and base["trial"] == 0
    assert base["params"] == {"p": 20, "r": 0.01}


def test_margin_constraint_against_cascade_margins(tmp_path: Path) -> None:
    """Each trial's constraint value is bound - the sensor phase margin that
    cascade_margins gives for a dmc_loop built here, and feasible iff that margin >= bound."""
    from admc.models.linear import cascade_margins
    from admc.sim.loops import dmc_loop

    extra = f'[[constraint]]\nmetric = "sensor_pm_deg"\nmin = {PM_MIN}'
    spec = load_tune_spec(_write(tmp_path, extra=extra, n_trials=5))
    result = tune(spec, workers=1)
    frame = result.to_pandas()
    flags = set()
    for _, row in frame.iterrows():
        m = cascade_margins(dmc_loop(p=int(row["p"]), r=float(row["r"]), solver="daqp"))
        pm = m.sensor.phase_margin
        np.testing.assert_allclose(
            row[f"sensor_pm_deg>={PM_MIN:g}"], PM_MIN - pm, rtol=0, atol=1e-9
        )
        assert bool(row["feasible"]) == (pm >= PM_MIN)
        flags.add(bool(row["feasible"]))
    assert flags == {True, False}, "the bound splits the toy box"
    best = result.best
    assert best is not None
    feasible = frame[frame["feasible"]]
    assert best.value == feasible["median_iae"].min()


def _brute_front(points: list[tuple[float, ...]]) -> set[int]:
    out = set()
    for i, a in enumerate(points):
        dominated = any(
            all(b[k] <= a[k] for k in range(len(a))) and any(b[k] < a[k] for k in range(len(a)))
            for j, b in enumerate(points)
            if j != i
        )
        if not dominated:
            out.add(i)
    return out


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 4), st.integers(0, 4), st.integers(0, 4)), min_size=1, max_size=12
    )
)
def test_non_dominated_is_the_brute_force_front(points: list[tuple[int, int, int]]) -> None:
    mask = non_dominated(np.array(points, dtype=float))
    assert set(np.flatnonzero(mask)) == _brute_front([tuple(map(float, p)) for p in points])


def test_front_split_feasible_infeasible_and_plot(tmp_path: Path) -> None:
    """Two objectives (IAE down, control effort down) under a margin bound: the front of
    the feasible trials is the brute-force non-dominated set of them, and Optuna's own
    constrained ``best_trials`` agrees; the figure's handle has every layer."""
    import matplotlib

    matplotlib.use("Agg")
    import optuna

    extra = (
        '[[objective]]\nmetric = "control_effort"\n'
        f'[[constraint]]\nmetric = "sensor_pm_deg"\nmin = {PM_MIN}'
    )
    spec = load_tune_spec(_write(tmp_path, extra=extra, n_trials=6, sampler="nsga2"))
    assert spec.population == 20
    result = tune(spec, workers=1)
    frame = result.to_pandas()
    front = result.front()
    for flag in (True, False):
        part = frame[frame["feasible"] == flag]
        pts = list(zip(part["median_iae"], part["median_control_effort"], strict=True))
        expect = {int(part.iloc[i]["trial"]) for i in _brute_front(pts)}
        assert set(front[front["feasible"] == flag]["trial"]) == expect
    study = optuna.load_study(study_name="toy", storage=f"sqlite:///{spec.storage}")
    optuna_front = {t.user_attrs["slot"] for t in study.best_trials}
    assert optuna_front == set(front[front["feasible"]]["trial"])
    handle = result.plot()
    assert {"feasible", "infeasible", "front", "baseline"} <= set(handle["lines"])
    assert handle["fig"] is handle["axes"].figure
    matplotlib.pyplot.close(handle["fig"])


def _slots(result: object) -> dict[int, tuple[dict, tuple]]:
    return {t["trial"]: (t["params"], t["values"]) for t in result.trials}  # type: ignore[attr-defined]


def _complete(db: Path) -> int:
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
            row = con.execute("SELECT COUNT(*) FROM trials WHERE state = 'COMPLETE'").fetchone()
    except sqlite3.Error:  # not created yet
        return 0
    return int(row[0])


def test_resume_after_sigkill_equals_an_uninterrupted_run(tmp_path: Path) -> None:
    """``admc tune`` killed by SIGKILL once 3 trials are in its database, then run again:
    the same trials (slot by slot, parameters and values), count and best value as one
    uninterrupted run with the same seed. TPE, batches of 2, a bigger box."""

    def spec_file(folder: Path) -> Path:
        folder.mkdir()
        path = folder / "t.toml"
        path.write_text(
            TOY.format(
                extra="", n_trials=10, sampler="tpe", batch=2, seed=3, storage=folder / "t.db"
            )
            .replace("p = {low = 10, high = 20, step = 10}", "p = {low = 5, high = 40}")
            .replace("r = {choices = [0.01, 1.0]}", "r = {low = 0.005, high = 5.0, log = true}")
        )
        return path

    whole = tune(load_tune_spec(spec_file(tmp_path / "whole")), workers=1)
    killed = spec_file(tmp_path / "killed")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "admc", "tune", str(killed), "--workers", "1"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    db = killed.parent / "t.db"
    try:
        stop = time.monotonic() + 300  # a guard against a hang, not part of the verdict
        while _complete(db) < 3 and proc.poll() is None and time.monotonic() < stop:
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    at_kill = _complete(db)
    assert 3 <= at_kill < 10, f"killed with {at_kill} trials written"
    resumed = tune(load_tune_spec(killed), workers=1)
    assert resumed.n_trials == whole.n_trials == 10
    assert _slots(resumed) == _slots(whole)
    assert resumed.best is not None and whole.best is not None
    assert resumed.best.value == whole.best.value


def test_workers_do_not_change_the_trials(tmp_path: Path) -> None:
    """Two local worker processes and one give the same trials (the proposals depend on the
    history before the batch only)."""
    one = tune(load_tune_spec(_write(tmp_path, "a.toml", n_trials=4, batch=2)), workers=1)
    two = tune(
        load_tune_spec(_write(tmp_path, "b.toml", n_trials=4, batch=2, storage=tmp_path / "b.db")),
        workers=2,
    )
    assert _slots(one) == _slots(two)


BAD = {
    "empty range": ("p = {low = 10, high = 20, step = 10}", "p = {low = 10, high = 10}", "empty"),
    "inverted range": (
        "p = {low = 10, high = 20, step = 10}",
        "p = {low = 20, high = 10}",
        "inverted",
    ),
    "log through zero": (
        "r = {choices = [0.01, 1.0]}",
        "r = {low = 0.0, high = 1.0, log = true}",
        "log",
    ),
    "unknown parameter": ("r = {choices", "q = {low = 1, high = 2}\nr = {choices", "search.q"),
    "unknown metric": ('metric = "iae"', 'metric = "iaee"', "unknown metric 'iaee'"),
    "metric not produced": ('metric = "iae"', 'metric = "mode_switches"', "do not produce"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_one_line_exit_2_nothing_written(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old, new, expect = BAD[case]
    path = _write(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    assert main(["tune", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and expect in err, err
    assert not (tmp_path / "toy.db").exists() and not (tmp_path / "toy.csv").exists()


def test_constraint_on_a_metric_the_runs_do_not_produce(tmp_path: Path) -> None:
    extra = '[[constraint]]\nmetric = "disturbance_share"\nmax = 0.5'
    with pytest.raises(ValueError, match=r"constraint\.metric: the dmc runs do not produce"):
        load_tune_spec(_write(tmp_path, extra=extra))


def test_storage_that_is_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "db"
    folder.mkdir()
    path = _write(tmp_path, storage=str(folder))
    assert main(["tune", str(path)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "storage" in err and "folder" in err, err


def test_spec_errors_name_the_field() -> None:
    base = {
        "controller": "dmc",
        "scenarios": ["step"],
        "search": {"p": {"low": 5, "high": 30}},
        "objective": [{"metric": "iae"}],
    }
    cases = {
        "objective.aggregate": {"objective": [{"metric": "iae", "aggregate": "best"}]},
        "tune.sampler": {"tune": {"sampler": "cma"}},
        "tune.n_trials": {"tune": {"n_trials": 0}},
        "baseline.p": {"baseline": {"p": 99}},
        "constraint.iae": {"constraint": [{"metric": "iae"}]},
        "grid": {"grid": {"p": [1, 2]}},
    }
    for field, change in cases.items():
        with pytest.raises(ValueError, match=field.replace(".", r"\.")):
            spec_from_dict({**base, **change})
    ok = spec_from_dict(base)
    assert isinstance(ok, TuneSpec) and ok.baseline == {"p": 20}
    assert [p.kind for p in ok.search] == ["int"]


def test_shipped_tuning_files_are_valid() -> None:
    for path in sorted((ROOT / "studies" / "tune").glob("*.toml")):
        spec = load_tune_spec(path)
        assert spec.search and spec.objectives
        assert not math.isnan(float(spec.n_trials))


def test_load_tuning_of_a_file_that_is_not_a_database(tmp_path: Path) -> None:
    junk = tmp_path / "junk.db"
    junk.write_text("not sqlite")
    with pytest.raises(ValueError, match="not an Optuna database"):
        load_tuning(junk)


def test_enumerated_box_size() -> None:
    spec = spec_from_dict(
        {
            "controller": "dmc",
            "scenarios": ["step"],
            "search": {"p": {"low": 10, "high": 20, "step": 5}, "model": {"choices": ["loop"]}},
            "objective": [{"metric": "iae"}],
        }
    )
    grids = [p.grid(10) for p in spec.search]
    assert list(itertools.product(*grids)) == [(10, "loop"), (15, "loop"), (20, "loop")]


def test_a_running_trial_left_in_the_database_is_failed_not_counted(tmp_path: Path) -> None:
    """A RUNNING trial (what a killed ask-and-tell writer leaves) is marked FAIL on the next
    run; the trials and the count are those of a clean database."""
    import optuna

    clean = tune(load_tune_spec(_write(tmp_path, "a.toml", n_trials=3)), workers=1)
    spec = load_tune_spec(_write(tmp_path, "b.toml", n_trials=3, storage=tmp_path / "b.db"))
    from admc.apps.tune.session import open_study

    leftover = open_study(spec).ask()  # RUNNING, as a killed process would leave it
    result = tune(spec, workers=1)
    study = optuna.load_study(study_name="toy", storage=f"sqlite:///{spec.storage}")
    assert study.trials[leftover.number].state == optuna.trial.TrialState.FAIL
    assert _slots(result) == _slots(clean) and result.n_trials == 3


def test_dask_scheduler_gives_the_same_trials(tmp_path: Path) -> None:
    """The runs through a Dask scheduler (an in-process LocalCluster) and in this process:
    the same trials."""
    distributed = pytest.importorskip("distributed", reason="admc[cluster] not installed")
    here = tune(load_tune_spec(_write(tmp_path, "a.toml", n_trials=3)), workers=1)
    spec = load_tune_spec(_write(tmp_path, "b.toml", n_trials=3, storage=tmp_path / "b.db"))
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        there = tune(spec, scheduler=cluster.scheduler_address)
    assert _slots(there) == _slots(here)
