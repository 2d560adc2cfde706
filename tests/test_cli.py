"""The command line: the main job runs and prints what the README promises."""

from __future__ import annotations

import pytest

from admc.cli import main


def test_demo_solves_with_every_backend(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo"]) == 0
    out = capsys.readouterr().out
    for name in ("closed-form", "osqp", "daqp", "qpsolvers:osqp", "casadi:qpoases"):
        assert name in out
    assert "optimal" in out


def test_solvers_lists_names(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["solvers"]) == 0
    names = capsys.readouterr().out.split()
    assert "osqp" in names and "closed-form" in names


def test_bench_small_run(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "solve", "--solver", "daqp", "--horizons", "5,5", "--steps", "200"]) == 0
    out = capsys.readouterr().out
    assert "| daqp | 5 | 5 |" in out


def test_paper_figures_are_written(tmp_path) -> None:
    from admc.loops import pid_loop
    from admc.paper import write_figures
    from admc.quadrotor import Quadrotor
    from admc.scenarios import SCENARIOS
    from admc.simulate import simulate

    sc = SCENARIOS["ramp"].with_(t_end=1.0)
    traces = {
        ("ramp", "PID"): simulate(Quadrotor(), pid_loop(), sc),
        ("ramp", "PID again"): simulate(Quadrotor(), pid_loop(), sc),
    }
    paths = write_figures(traces, str(tmp_path))
    assert [p.endswith("section4_ramp.png") for p in paths] == [True]
    assert (tmp_path / "section4_ramp.png").stat().st_size > 5000
