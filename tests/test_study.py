"""Studies: validation before any run, identity and resume, replicates, faults as rows,
progress, executors giving identical rows (issue 9)."""

from __future__ import annotations

import io
import math
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import admc
from admc.apps.cli import main
from admc.apps.study import ProgressBar, Study, check_settings, load_study, run_study
from admc.apps.study.schema import TIMING

ROOT = Path(__file__).resolve().parent.parent


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _tiny(**kw) -> Study:
    args = {
        "name": "tiny",
        "controller": "dmc",
        "scenarios": ("step",),
        "grid": {"r": (0.01, 1.0)},
        "fixed": {"solver": "daqp", "thrust_limits": False},
        "t_end": 3.0,
    }
    args.update(kw)
    return Study(**args)


# --- 1. validation before the first run -----------------------------------------------------


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.toml")), ids=lambda p: p.stem)
def test_every_committed_study_validates(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`admc study check` builds every grid point's controller of every committed study."""
    assert main(["study", "check", str(path)]) == 0
    out = capsys.readouterr().out
    study = load_study(path)
    assert f"= {study.n_runs} runs" in out and study.replicates >= 1
    if path.stem != "dmc_tuning":
        assert study.replicates > 1, "each new study declares replicates"


def test_a_bad_grid_point_stops_the_study_before_any_run(tmp_path: Path) -> None:
    """The issue's p = [5, 20, 2], c = [1, 4]: c = 4 > p = 2 is rejected with the point and the
    reason, before anything is simulated or written."""
    study = Study("bad", "dmc", ("step",), grid={"p": (5, 20, 2), "c": (1, 4)})
    out = tmp_path / "bad.csv"
    with pytest.raises(admc.ProblemError) as info:
        run_study(study, out, workers=1)
    msg = str(info.value)
    assert "1 of 6 grid points" in msg and "c=4, p=2" in msg and "c" in msg.split("p=2:")[1]
    assert not out.exists()


def test_unknown_settings_name_the_valid_ones() -> None:
    with pytest.raises(admc.ProblemError, match=r"^grid\.horizon: not a setting of the dmc") as e:
        check_settings(Study("u", "dmc", ("step",), grid={"horizon": (1, 2)}))
    assert "alpha" in str(e.value) and "p, " in str(e.value)  # the valid names are listed
    with pytest.raises(admc.ProblemError, match=r"^fixed\.supervisor\.zz: not a field"):
        check_settings(Study("u", "admc", ("step",), fixed={"supervisor": {"zz": 1}}))
    with pytest.raises(admc.ProblemError, match=r"^fixed\.climb_rate: not a setting of the pid"):
        check_settings(Study("u", "pid", ("step",), fixed={"omega": 3.0, "climb_rate": 1.0}))


# --- 2. identity and resume -----------------------------------------------------------------


def test_rows_match_a_direct_simulation_and_resume_skips_them(tmp_path: Path) -> None:
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import dmc_loop

    study = _tiny()
    out = tmp_path / "tiny.csv"
    df = run_study(study, out, workers=1)
    assert len(df) == 2 and set(df["r"]) == {0.01, 1.0} and set(df["status"]) == {"ok"}
    tr = admc.simulate(
        Quadrotor(),
        dmc_loop(solver="daqp", thrust_limits=False, r=1.0),
        admc.SCENARIOS["step"],
        t_end=3.0,
    )
    row = df[df["r"] == 1.0].iloc[0]
    assert row["iae"] == pytest.approx(tr.metrics()["iae"], rel=1e-12, abs=0)
    assert row["solver"] == "daqp" and row["t_end"] == 3.0 and row["seed"] == 1
    before = out.read_bytes()
    assert len(run_study(study, out, workers=1)) == 2
    assert out.read_bytes() == before  # nothing left to do: untouched
    bigger = _tiny(grid={"r": (0.01, 1.0, 10.0)})
    assert len(run_study(bigger, out, workers=1)) == 3
    assert len(pd.read_csv(out)) == 3  # only the new point was run


def test_the_key_covers_everything_that_determines_a_run(monkeypatch) -> None:
    """The issue's stale resume: a change of a fixed setting, of the seed, of dt, of the
    scenario, of the controller or of admc's version gives new keys; nothing else does."""
    base = _tiny(scenarios=("step", "noise"), replicates=2)
    keys = [r.key for r in base.runs()]
    assert len(set(keys)) == len(keys) == 8
    assert keys == [r.key for r in _tiny(scenarios=("step", "noise"), replicates=2).runs()]
    variants = [
        _tiny(scenarios=("step", "noise"), replicates=2, fixed={"solver": "osqp"}),
        _tiny(scenarios=("step", "noise"), replicates=2, seed=7),
        _tiny(scenarios=("step", "noise"), replicates=2, dt=0.02),
        _tiny(scenarios=("step", "noise"), replicates=2, t_end=4.0),
        _tiny(scenarios=("step", "noise"), replicates=2, time_limit=9.0),
    ]
    for other in variants:
        assert not set(keys) & {r.key for r in other.runs()}
    # a replicate added keeps the keys of the others (same SeedSequence children)
    assert set(keys) < {r.key for r in _tiny(scenarios=("step", "noise"), replicates=3).runs()}
    monkeypatch.setattr(admc, "__version__", "99.0")
    assert not set(keys) & {r.key for r in base.runs()}


def test_a_changed_fixed_setting_runs_again(tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    run_study(_tiny(fixed={"solver": "daqp", "thrust_limits": False, "c": 5}), out, workers=1)
    df = run_study(_tiny(fixed={"solver": "daqp", "thrust_limits": False, "c": 2}), out, workers=1)
    assert list(df["c"]) == [2, 2]
    assert sorted(pd.read_csv(out)["c"]) == [2, 2, 5, 5]  # both kept, each recorded


# --- 3. replicates --------------------------------------------------------------------------


def test_replicates_have_their_own_seed_sequence_children(tmp_path: Path) -> None:
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import dmc_loop

    study = _tiny(scenarios=("noise",), grid={"r": (0.01,)}, replicates=3, seed=5)
    runs = study.runs()
    children = np.random.SeedSequence(5).spawn(3)
    for run, child in zip(runs, children, strict=True):
        words = child.generate_state(2, dtype=np.uint64)
        assert (run.run_seed, run.dither_seed) == (int(words[0]), int(words[1]))
    df = run_study(study, tmp_path / "rep.csv", workers=1).sort_values("replicate")
    assert df["iae"].nunique() == 3  # three noise sequences
    tr = admc.simulate(
        Quadrotor(),
        dmc_loop(solver="daqp", thrust_limits=False, r=0.01),
        admc.SCENARIOS["noise"],
        t_end=3.0,
        seed=runs[1].run_seed,
    )
    assert df.iloc[1]["iae"] == pytest.approx(tr.metrics()["iae"], rel=1e-12, abs=0)


# --- 4. faults as rows ----------------------------------------------------------------------


def test_faults_become_rows_and_the_study_goes_on(tmp_path: Path, monkeypatch) -> None:
    """An exception, a divergence and a time limit each give their row; the rest run."""
    from admc.sim.scenarios import SCENARIOS, Scenario

    class Breaks(Scenario):
        def disturbance_force(self, t: float) -> float:
            if t > 0.5:
                raise RuntimeError("motor\nfailure")
            return super().disturbance_force(t)

    monkeypatch.setitem(SCENARIOS, "breaks", Breaks("breaks", t_end=3.0))
    study = _tiny(scenarios=("step", "breaks"), grid={"r": (0.01,)})
    df = run_study(study, tmp_path / "f.csv", workers=1)
    by = df.set_index("scenario")
    assert by.loc["step", "status"] == "ok"
    assert by.loc["breaks", "status"] == "error"
    assert by.loc["breaks", "error"] == "RuntimeError: motor failure"  # one line
    assert math.isnan(by.loc["breaks", "iae"])
    monkeypatch.undo()
    # the step takes the altitude from 1 m to 2 m: an envelope of 1.5 m is left
    df = run_study(_tiny(envelope=1.5), tmp_path / "d.csv", workers=1)
    assert set(df["status"]) == {"diverged"} and df["error"].str.contains("1.5 m").all()
    df = run_study(_tiny(time_limit=1e-3, t_end=20.0), tmp_path / "t.csv", workers=1)
    assert set(df["status"]) == {"timeout"} and (df["wall_time_s"] < 1.0).all()


def test_the_cli_reports_the_fault_count(tmp_path: Path, capsys) -> None:
    toml = _write(
        tmp_path / "e.toml",
        'name = "e"\ncontroller = "dmc"\nscenarios = ["step"]\nenvelope = 1.5\nt_end = 3.0\n'
        '[fixed]\nsolver = "daqp"\n[grid]\nr = [0.01, 1.0]\n',
    )
    out = tmp_path / "e.csv"
    assert main(["study", "run", str(toml), "--out", str(out), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "2 rows" in captured.out and "ok 0, error 0, diverged 2, timeout 0" in captured.out
    assert "rows 2/2 (failed 2, left 0, ETA" in captured.err
    # a second call: nothing left (failed rows are results too) unless asked to retry
    assert main(["study", "run", str(toml), "--out", str(out), "--workers", "1"]) == 0
    assert ", 2 in the file, 0 to run" in capsys.readouterr().out
    before = out.read_bytes()
    assert main(["study", "run", str(toml), "--out", str(out), "--retry-failed"]) == 0
    assert out.read_bytes().startswith(before) and len(pd.read_csv(out)) == 4
    assert len(admc.apps.study.load(out)) == 2  # the last row of each key
    chunked = tmp_path / "chunked.csv"  # two runs in one task of a pool of two
    argv = ["study", "run", str(toml), "--out", str(chunked), "--workers", "2", "--chunk", "2"]
    assert main(argv) == 0
    cols = ["key", "status", "iae"]
    a = admc.apps.study.load(out).sort_values("key")[cols].reset_index(drop=True)
    b = admc.apps.study.load(chunked).sort_values("key")[cols].reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)
    capsys.readouterr()
    assert main(["study", "run", str(toml), "--out", str(chunked), "--chunk", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--chunk" in err[0], err


# --- 5. progress ----------------------------------------------------------------------------


def test_progress_plain_lines_and_a_bar_on_a_terminal() -> None:
    plain = io.StringIO()
    bar = ProgressBar(every=2, stream=plain)
    for done in range(5):
        bar(done, done // 2, 4)
    lines = plain.getvalue().splitlines()
    assert lines[0].startswith("  rows 2/4 (failed 1, left 2, ETA ")
    assert lines[-1].startswith("  rows 4/4 (failed 2, left 0, ETA ")

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    bar = ProgressBar(stream=tty)
    for done in range(4):
        bar(done, 1, 3)
    assert "failed=1" in tty.getvalue() and "3/3" in tty.getvalue()


# --- 8. executors ---------------------------------------------------------------------------


def _compare(a: pd.DataFrame, b: pd.DataFrame) -> None:
    cols = [c for c in a.columns if c not in TIMING]
    a = a.sort_values("key").reset_index(drop=True)[cols]
    b = b.sort_values("key").reset_index(drop=True)[cols]
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_rows_are_identical_whatever_the_executor(tmp_path: Path) -> None:
    """1 process, 2 processes, a thread pool and a Dask LocalCluster (2 workers, loopback):
    the same rows, timing columns aside, replicates included (noise differs per seed)."""
    distributed = pytest.importorskip("distributed", reason="dask.distributed: cluster extra")
    study = _tiny(scenarios=("noise",), grid={"r": (0.01, 1.0)}, replicates=2)
    one = run_study(study, tmp_path / "one.csv", workers=1)
    assert len(one) == 4 and one["iae"].nunique() == 4
    _compare(one, run_study(study, tmp_path / "two.csv", workers=2))
    with ThreadPoolExecutor(2) as pool:
        _compare(one, run_study(study, tmp_path / "thr.csv", executor=pool, chunk=3))
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        remote = run_study(study, tmp_path / "dask.csv", scheduler=cluster.scheduler_address)
        chunked = run_study(
            study, tmp_path / "dask3.csv", scheduler=cluster.scheduler_address, chunk=3
        )
    _compare(one, remote)  # four distinct runs: none merged by Dask
    _compare(one, chunked)  # runs in tasks of 3, their rows written together


def test_margins_column_matches_cascade_margins(tmp_path: Path) -> None:
    """margins = true: the same numbers as admc.linear.cascade_margins on a controller built
    independently with those settings."""
    from admc.models.linear import cascade_margins
    from admc.sim.loops import dmc_loop

    # a 60-sample model: the margins of the default 288-sample one cost ~15 s of CPU here
    fixed = {"solver": "daqp", "p": 10, "n_model": 60}
    study = _tiny(grid={"r": (0.01,)}, fixed=fixed, margins=True)
    rows = run_study(study, tmp_path / "m.csv", workers=1)
    ref = cascade_margins(dmc_loop(solver="daqp", r=0.01, p=10, n_model=60), n_freq=200)
    assert rows.loc[0, "outer_pm_deg"] == pytest.approx(ref.outer.phase_margin, abs=1e-6)
    assert rows.loc[0, "outer_gm_db"] == pytest.approx(ref.outer.gain_margin_db, abs=1e-6)
    assert rows.loc[0, "outer_pm_deg"] >= 45.0 and rows.loc[0, "spectral_radius"] < 1.0


def test_study_tables_become_the_factory_objects() -> None:
    """`supervisor.*` and `rls.*` (TOML has no objects) give the same objects as built by hand:
    the variant's config with those fields replaced, an RLS sized for the ARX(2,1) with the
    default initial estimate (poles 1, gain 0)."""
    import dataclasses

    from admc.adaptive import (
        MEASURED_RULE,
        ForceSupervisorConfig,
        SupervisorConfig,
    )
    from admc.apps.study import build_controller

    ctl = build_controller(
        "admc",
        {"variant": "rls", "rls.lam": 0.99, "rls.rho": 1e3, "supervisor.on_threshold": 0.1},
        0.025,
    )
    assert ctl.outer.supervisor.config == dataclasses.replace(SupervisorConfig(), on_threshold=0.1)
    est = ctl.outer.rls
    assert (est.lam, est.rho) == (0.99, 1e3)
    np.testing.assert_array_equal(est.theta, [1.0, 1.0, 0.0])
    np.testing.assert_array_equal(est.P, 1e3 * np.eye(3))
    ctl = build_controller("admc", {"variant": "paper", "supervisor.dwell": 7}, 0.025)
    assert ctl.outer.supervisor.config == dataclasses.replace(MEASURED_RULE, dwell=7)
    ctl = build_controller("admc", {"variant": "force", "supervisor.z_on": 5.0}, 0.025)
    assert ctl.outer.supervisor.config == dataclasses.replace(ForceSupervisorConfig(), z_on=5.0)
    with pytest.raises(admc.ProblemError, match=r"^rls: only the 'rls' and 'paper'"):
        build_controller("admc", {"rls.lam": 0.9}, 0.025)
