"""Studies: TOML declarations, rows written as they finish, resume without recomputing."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import admc
from admc.study import Study, load_study, run_study

ROOT = Path(__file__).resolve().parent.parent


def test_committed_studies_parse() -> None:
    for path in (ROOT / "studies").glob("*.toml"):
        study = load_study(path)
        assert sum(1 for _ in study.points()) > 0


def test_study_runs_writes_and_resumes(tmp_path: Path) -> None:
    toml = tmp_path / "tiny.toml"
    toml.write_text(
        'name = "tiny"\ncontroller = "dmc"\nscenarios = ["step"]\n'
        '[fixed]\nsolver = "daqp"\nthrust_limits = false\n[grid]\nr = [0.01, 1.0]\n'
    )
    study = load_study(toml)
    out = tmp_path / "tiny.csv"
    df = run_study(study, out, workers=1)
    assert len(df) == 2 and set(df["r"]) == {0.01, 1.0}
    # the metrics are those of a direct simulation with the same settings
    from admc.loops import dmc_loop
    from admc.quadrotor import Quadrotor

    tr = admc.simulate(
        Quadrotor(),
        dmc_loop(solver="daqp", thrust_limits=False, r=1.0),
        admc.SCENARIOS["step"],
        seed=1,
    )
    row = df[df["r"] == 1.0].iloc[0]
    assert row["iae"] == pytest.approx(tr.metrics()["iae"], rel=1e-12)
    # resume: nothing left to do, the file is untouched
    before = out.read_text()
    again = run_study(study, out, workers=1)
    assert out.read_text() == before and len(again) == 2
    # an extended grid computes only the new point
    bigger = Study(study.name, "dmc", ("step",), grid={"r": (0.01, 1.0, 10.0)}, fixed=study.fixed)
    assert len(run_study(bigger, out, workers=1)) == 3
    assert len(pd.read_csv(out)) == 3


def test_bad_studies_name_the_field(tmp_path: Path) -> None:
    with pytest.raises(admc.ProblemError, match=r"^controller"):
        Study("x", "lqr", ("step",))
    with pytest.raises(admc.ProblemError, match=r"^scenarios"):
        Study("x", "dmc", ("hurricane",))
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nscenarios = ["step"]\n')
    with pytest.raises(admc.ProblemError, match=r"^controller: missing"):
        load_study(bad)


def test_study_on_a_dask_cluster_matches_the_local_run(tmp_path: Path) -> None:
    """The same rows from a Dask LocalCluster (in-process, one worker) as from a serial run."""
    distributed = pytest.importorskip("distributed", reason="dask.distributed is the cluster extra")
    study = Study(
        "d",
        "dmc",
        ("step", "disturbance"),
        grid={"r": (0.01, 1.0)},
        fixed={"solver": "daqp", "thrust_limits": False},
    )
    local = run_study(study, tmp_path / "local.csv", workers=1)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        remote = run_study(study, tmp_path / "dask.csv", scheduler=cluster.scheduler_address)
    assert len(remote) == len(local) == 4  # four distinct runs, none merged
    key = ["scenario", "r"]
    a = local.sort_values(key).reset_index(drop=True)
    b = remote.sort_values(key).reset_index(drop=True)
    pd.testing.assert_series_equal(a["iae"], b["iae"], check_exact=False, rtol=1e-12)


def test_margins_column_matches_cascade_margins(tmp_path) -> None:
    """margins = true adds the controller's margins to each row: the same numbers as
    admc.linear.cascade_margins on a controller built independently with those settings."""
    from admc.linear import cascade_margins
    from admc.loops import dmc_loop
    from admc.study import load_study, run_study

    path = tmp_path / "m.toml"
    path.write_text(
        'name = "m"\ncontroller = "dmc"\nscenarios = ["step"]\nmargins = true\n'
        '[fixed]\nsolver = "daqp"\n[grid]\nr = [0.01]\n'
    )
    rows = run_study(load_study(path), tmp_path / "m.csv", workers=1)
    ref = cascade_margins(dmc_loop(solver="daqp", r=0.01), n_freq=200)
    assert rows.loc[0, "outer_pm_deg"] == pytest.approx(ref.outer.phase_margin, abs=1e-6)
    assert rows.loc[0, "outer_gm_db"] == pytest.approx(ref.outer.gain_margin_db, abs=1e-6)
    assert rows.loc[0, "outer_pm_deg"] >= 45.0 and rows.loc[0, "spectral_radius"] < 1.0
