"""The command line: the main job runs and prints what the README promises."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import admc
from admc.apps.cli import main
from admc.apps.cli import solvers as cli_solvers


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
    argv = ["bench", "solve", "--solver", "daqp", "--solver", "osqp", "--horizons", "5,5", "10,5"]
    assert main([*argv, "--steps", "200"]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = lines.index(next(ln for ln in lines if ln.startswith("| solver |")))
    rows = [ln.split("|")[1:4] for ln in lines[head + 2 :] if ln.startswith("|")]
    assert [[c.strip() for c in r] for r in rows] == [
        ["daqp", "5", "5"],
        ["osqp", "5", "5"],
        ["daqp", "10", "5"],
        ["osqp", "10", "5"],
    ]


def test_paper_figures_are_written(tmp_path) -> None:
    from admc.apps.paper import write_figures
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import pid_loop
    from admc.sim.scenarios import SCENARIOS
    from admc.sim.simulate import simulate

    sc = SCENARIOS["ramp"].with_(t_end=1.0)
    traces = {
        ("ramp", "PID"): simulate(Quadrotor(), pid_loop(), sc),
        ("ramp", "PID again"): simulate(Quadrotor(), pid_loop(), sc),
    }
    paths = write_figures(traces, str(tmp_path))
    assert [p.endswith("section4_ramp.png") for p in paths] == [True]
    assert (tmp_path / "section4_ramp.png").stat().st_size > 5000


# --- helpers ---------------------------------------------------------------------------------

ROOT = Path(__file__).resolve().parent.parent

HAND_PROBLEM = {
    # p = 2, c = 1, s = (1, 2), r = 0, e = (1, 1): H e = G'e / G'G = 3/5 = 0.6 by hand
    "step_response": [1.0, 2.0],
    "p": 2,
    "c": 1,
    "r": 0.0,
    "y": 0.0,
    "free_response": [0.0, 0.0],
    "setpoint": 1.0,
    "u_prev": 0.0,
    "constraints": {"du_min": -0.25, "du_max": 0.25},
}


def _one_error_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def _paper_problem_json() -> dict:
    model = admc.ARXModel.paper()
    s = np.asarray(model.step_response(60), dtype=float).ravel()
    return {
        "step_response": s.tolist(),
        "p": 5,
        "c": 5,
        "r": 0.01,
        "y": 0.0,
        "free_response": [0.0] * 5,
        "setpoint": 1.0,
        "u_prev": 0.0,
        "alpha": 0.0,
        "constraints": {"u_min": -1.0, "u_max": 1.5, "du_min": -0.25, "du_max": 0.25},
    }


def _write(path: Path, text: str) -> str:
    path.write_text(text)
    return str(path)


# --- --version, --help ------------------------------------------------------------------------


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"admc {admc.__version__}\n"


@pytest.mark.parametrize(
    "command", ["demo", "solve", "simulate", "bench", "paper", "report", "study", "solvers"]
)
def test_every_help_has_an_example(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out and f"admc {command}" in out.split("example:")[1]


# --- every bad input: exit code 2 and exactly one line naming it -----------------------------


def _cases(tmp: Path) -> list[tuple[list[str], str]]:
    existing = _write(tmp / "a_file", "x")
    no_toml = str(tmp / "missing.toml")
    bad_toml = _write(tmp / "bad.toml", "name = [")
    grid_key = _write(
        tmp / "grid.toml",
        'name = "g"\ncontroller = "dmc"\nscenarios = ["step"]\n[grid]\nno_such_key = [1, 2]\n',
    )
    fixed_key = _write(
        tmp / "fixed.toml",
        'name = "f"\ncontroller = "pid"\nscenarios = ["step"]\n[fixed]\nbogus = 1\n[grid]\n',
    )
    bad_json = _write(tmp / "bad.json", '{"p": ')
    unknown_field = _write(tmp / "u.json", json.dumps({**HAND_PROBLEM, "horizon": 3}))
    bad_value = _write(tmp / "v.json", json.dumps({**HAND_PROBLEM, "c": 3}))
    good = _write(tmp / "good.json", json.dumps(HAND_PROBLEM))
    return [
        (["bench", "solve", "--horizons", "5"], "--horizons"),
        (["bench", "solve", "--horizons", "5,10"], "--horizons"),
        (["bench", "solve", "--steps", "0"], "--steps"),
        (["bench", "solve", "--solver", "no-such", "--steps", "10"], "no-such"),
        (["bench", "tune"], "what"),
        (["paper", "--out", existing], "--out"),
        (["paper", "--seeds", "0"], "--seeds"),
        (["study", "run", no_toml], "missing.toml"),
        (["study", "run", bad_toml], "bad.toml"),
        (["study", "run", grid_key], "grid.no_such_key"),
        (["study", "run", fixed_key], "fixed.bogus"),
        (["study", "run", grid_key, "--workers", "0"], "--workers"),
        (["solve", str(tmp / "none.json")], "none.json"),
        (["solve", bad_json], "not valid JSON"),
        (["solve", unknown_field], "horizon"),
        (["solve", bad_value], "p, c"),
        (["solve", good, "--solver", "no-such"], "closed-form-clipped"),
        (["simulate", "--controller", "dmc", "--scenario", "hurricane"], "hurricane"),
        (["simulate", "--controller", "lqr", "--scenario", "ramp"], "--controller"),
        (["simulate", "--controller", "pid", "--scenario", "ramp", "--solver", "osqp"], "--solver"),
        (["simulate", "--controller", "dmc", "--scenario", "ramp", "--solver", "x"], "'x'"),
        (["simulate", "--controller", "pid", "--scenario", "ramp", "--t-end", "0"], "--t-end"),
        (
            ["simulate", "--controller", "pid", "--scenario", "ramp", "--plot", "/no/dir/a.png"],
            "--plot",
        ),
        (
            ["simulate", "--controller", "pid", "--scenario", "ramp", "--plot", str(tmp / "a.xyz")],
            "xyz",
        ),
        (["report"], "--out"),
        (["report", "--out", str(tmp), "--seeds", "-1"], "--seeds"),
        (["no-such-command"], "no-such-command"),
        ([], "COMMAND"),
    ]


def test_every_bad_input_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for argv, named in _cases(tmp_path):
        code = main(argv)
        captured = capsys.readouterr()
        assert code == 2, (argv, captured.err)
        line = _one_error_line(captured.err)
        assert line.startswith("admc"), line
        assert named in line, (argv, line)


def test_ctrl_c_exits_130_with_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def interrupted(args: object) -> int:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_solvers, "_solvers", interrupted)
    assert main(["solvers"]) == 130
    assert _one_error_line(capsys.readouterr().err) == "admc solvers: interrupted"


def test_internal_error_is_one_line_unless_debug(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(args: object) -> int:
        raise RuntimeError("the flux capacitor\nbroke")

    monkeypatch.setattr(cli_solvers, "_solvers", broken)
    assert main(["solvers"]) == 1
    line = _one_error_line(capsys.readouterr().err)
    assert "RuntimeError: the flux capacitor; broke" in line and "--debug" in line
    with pytest.raises(RuntimeError, match="flux"):
        main(["--debug", "solvers"])


# --- admc solve ------------------------------------------------------------------------------


def _solve_json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("solver", ["osqp", "daqp", "closed-form", "closed-form-clipped"])
def test_solve_equals_the_api(
    solver: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = _paper_problem_json()
    path = _write(tmp_path / "p.json", json.dumps(data))
    got = _solve_json(["solve", path, "--solver", solver], capsys)
    cons = admc.Constraints(**data["constraints"])
    kw = {k: v for k, v in data.items() if k != "constraints"}
    ref = admc.solve(admc.DMCProblem(**kw, constraints=cons), solver=solver)
    assert got["solver"] == solver and got["status"] == ref.status.value
    for key in ("du", "u", "y_pred", "y_ref"):
        np.testing.assert_allclose(got[key], getattr(ref, key), rtol=0, atol=1e-12, err_msg=key)
    assert got["cost"] == pytest.approx(ref.cost, rel=1e-12, abs=1e-15)
    assert got["violation"] == pytest.approx(ref.violation, rel=1e-12, abs=1e-15)
    assert got["constraints_active"] == ref.constraints_active.tolist()
    assert got["build_time"] >= 0 and got["solve_time"] >= 0


def test_solve_osqp_against_daqp(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Two backends through the CLI: OSQP (ADMM) within its tolerance of DAQP (exact)."""
    path = _write(tmp_path / "p.json", json.dumps(_paper_problem_json()))
    a = _solve_json(["solve", path, "--solver", "osqp", "--no-fast-path"], capsys)
    b = _solve_json(["solve", path, "--solver", "daqp", "--no-fast-path"], capsys)
    assert a["status"] == b["status"] == "optimal"
    np.testing.assert_allclose(a["du"], b["du"], rtol=0, atol=1e-5)
    assert a["violation"] <= 1e-5 and b["violation"] <= 1e-9
    assert any(b["constraints_active"])  # the bounds are active: not the closed form


def test_solve_closed_form_statuses_by_hand(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path / "hand.json", json.dumps(HAND_PROBLEM))
    cf = _solve_json(["solve", path, "--solver", "closed-form"], capsys)
    assert cf["status"] == "unconstrained_violates"
    assert cf["du"] == pytest.approx([0.6], abs=1e-12)
    assert cf["violation"] == pytest.approx(0.35, abs=1e-12)  # 0.6 - 0.25 over du_max
    clipped = _solve_json(["solve", path, "--solver", "closed-form-clipped"], capsys)
    assert clipped["status"] == "infeasible_clipped"
    assert clipped["du"] == [0.25] and clipped["violation"] == 0.0
    assert clipped["cost"] == pytest.approx(0.8125, abs=1e-12)  # (1-0.25)² + (1-0.5)²
    loose = _write(
        tmp_path / "loose.json", json.dumps({**HAND_PROBLEM, "constraints": {"du_max": None}})
    )
    assert _solve_json(["solve", loose, "--solver", "closed-form"], capsys)["status"] == "optimal"


def test_solve_reads_stdin(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO(json.dumps(HAND_PROBLEM)))
    out = _solve_json(["solve", "-", "--solver", "daqp"], capsys)
    assert out["du"] == pytest.approx([0.25], abs=1e-9)


def test_solve_infeasible_prints_null_not_nan(tmp_path: Path, capsys) -> None:
    data = {**_paper_problem_json(), "u_prev": 10.0}  # far above u_max with a slew limit
    path = _write(tmp_path / "inf.json", json.dumps(data))
    assert main(["solve", path, "--solver", "daqp"]) == 0
    text = capsys.readouterr().out
    assert "NaN" not in text
    got = json.loads(text)
    assert got["status"] == "primal_infeasible" and got["du"] == [None] * 5 and got["cost"] is None


# --- admc simulate ---------------------------------------------------------------------------


def test_simulate_prints_metrics_and_writes_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import pid_loop

    csv, png = tmp_path / "t.csv", tmp_path / "t.png"
    argv = ["simulate", "--controller", "pid", "--scenario", "ramp", "--t-end", "2"]
    assert main([*argv, "--seed", "3", "--csv", str(csv), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    ref = admc.simulate(Quadrotor(), pid_loop(), admc.SCENARIOS["ramp"].with_(t_end=2.0), seed=3)
    iae = next(ln for ln in out.splitlines() if ln.startswith("iae "))
    assert float(iae.split()[1]) == pytest.approx(ref.metrics()["iae"], rel=1e-5)
    df = pd.read_csv(csv)
    np.testing.assert_allclose(df["altitude"], ref.altitude, rtol=0, atol=1e-12)
    assert png.stat().st_size > 5000


@pytest.mark.parametrize("controller", ["dmc", "admc"])
def test_simulate_dmc_and_admc(controller: str, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["simulate", "--controller", controller, "--scenario", "disturbance"]
    assert main([*argv, "--solver", "daqp", "--t-end", "3"]) == 0  # disturbance at 2 s
    out = capsys.readouterr().out
    assert "recovery_time" in out and "compute_median_us" in out


# --- admc report (the real report is someone else's module: a stand-in here) ---------------


def _fake_report(monkeypatch: pytest.MonkeyPatch, write_report: object) -> None:
    fake = types.ModuleType("admc.apps.report")
    fake.write_report = write_report  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "admc.apps.report", fake)


def test_report_calls_write_report(tmp_path: Path, monkeypatch, capsys) -> None:
    calls = []

    def write_report(out, *, seeds=16, progress=None):
        calls.append((out, seeds))
        progress("figures", 1, 2)
        progress("figures", 2, 2)
        return Path(out) / "index.html"

    _fake_report(monkeypatch, write_report)
    assert main(["report", "--out", str(tmp_path), "--seeds", "3"]) == 0
    captured = capsys.readouterr()
    assert calls == [(str(tmp_path), 3)]
    assert str(tmp_path / "index.html") in captured.out
    assert "figures 2/2" in captured.err and "Traceback" not in captured.err


def test_report_bad_folder_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    def write_report(out, *, seeds=16, progress=None):
        raise admc.ProblemError(f"out: {out} is a file, not a folder")

    _fake_report(monkeypatch, write_report)
    assert main(["report", "--out", str(tmp_path)]) == 2
    assert "is a file" in _one_error_line(capsys.readouterr().err)


def test_report_missing_from_the_build(monkeypatch, capsys) -> None:
    monkeypatch.delattr(admc, "report", raising=False)
    monkeypatch.setitem(sys.modules, "admc.apps.report", None)  # import fails: ModuleNotFoundError
    assert main(["report", "--out", "x"]) == 2
    assert _one_error_line(capsys.readouterr().err) == "admc report: not available in this build"


# --- admc study run --------------------------------------------------------------------------


def test_study_run_writes_rows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    toml = _write(
        tmp_path / "s.toml",
        'name = "s"\ncontroller = "dmc"\nscenarios = ["step"]\n'
        '[fixed]\nsolver = "daqp"\n[grid]\nr = [0.01, 1.0]\n',
    )
    out = tmp_path / "s.csv"
    assert main(["study", "run", toml, "--out", str(out), "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "2 rows" in captured.out and "rows 2/2" in captured.err
    assert len(pd.read_csv(out)) == 2


# --- real processes: the entry point and python -m admc never show a traceback ---------------


def _run(args: list[str], **kw) -> subprocess.CompletedProcess[str]:
    return subprocess.run(args, capture_output=True, text=True, timeout=120, **kw)


def test_real_process_errors_have_no_traceback(tmp_path: Path) -> None:
    res = _run([sys.executable, "-m", "admc", "bench", "solve", "--horizons", "5"])
    assert res.returncode == 2 and "--horizons" in _one_error_line(res.stderr)
    exe = shutil.which("admc") or str(Path(sys.executable).with_name("admc"))
    res = _run([exe, "solve", str(tmp_path / "missing.json")])
    assert res.returncode == 2 and "missing.json" in _one_error_line(res.stderr)
    res = _run([exe, "--version"])
    assert res.returncode == 0 and res.stdout == f"admc {admc.__version__}\n"


def test_real_ctrl_c_leaves_the_study_csv_whole(tmp_path: Path) -> None:
    """SIGINT to the whole process group mid-study: exit 130, one line, every row complete."""
    toml = _write(
        tmp_path / "long.toml",
        'name = "long"\ncontroller = "dmc"\nscenarios = ["step", "ramp"]\n'
        '[fixed]\nsolver = "daqp"\n[grid]\nr = [0.01, 0.1, 1.0, 3.0, 10.0, 30.0, 100.0]\n',
    )
    out = tmp_path / "long.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "admc", "study", "run", toml, "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        # a runner started in the background ignores SIGINT, and its children inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and proc.poll() is None:
        if out.exists() and out.read_text().count("\n") >= 2:  # header and one row
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert [ln for ln in err.splitlines() if not ln.startswith("  rows ")] == [
        "admc study: interrupted"
    ]
    text = out.read_text()
    assert text.endswith("\n")
    rows = pd.read_csv(out)
    assert 1 <= len(rows) < 14 and rows["iae"].notna().all()


def test_deferred_sigint_finishes_the_block_first() -> None:
    from admc.apps.interrupt import deferred_sigint

    # a test runner started in the background inherits SIGINT ignored: install Python's handler
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        done = []
        with pytest.raises(KeyboardInterrupt):
            with deferred_sigint():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.01)
                done.append("written")
        assert done == ["written"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)


def test_a_closed_pipe_ends_quietly(monkeypatch, capsys) -> None:
    """`admc ... | head`: when the reader goes away, the command stops with 141 (128 + SIGPIPE)
    and writes nothing to stderr."""
    import io

    from admc.apps import cli

    class ClosedPipe(io.StringIO):
        def write(self, s: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def fileno(self) -> int:
            raise ValueError("no file descriptor")

    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert cli.main(["solvers"]) == 141
    assert capsys.readouterr().err == ""


def test_report_passes_the_study_files(tmp_path: Path, monkeypatch, capsys) -> None:
    calls = []

    def write_report(out, *, seeds=16, progress=None, studies=()):
        calls.append(list(studies))
        return Path(out) / "index.html"

    _fake_report(monkeypatch, write_report)
    a, b = _write(tmp_path / "a.csv", "x\n"), _write(tmp_path / "b.csv", "x\n")
    argv = ["report", "--out", str(tmp_path / "report"), "--study", a, "--study", b]
    assert main(argv) == 0
    assert calls == [[a, b]]


# --- every option checked before any work (issues 17, 18) ------------------------------------

SIM = ["simulate", "--controller", "pid", "--scenario", "step"]


def _no_work(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Record the heavy imports (``_preload``) and make any simulation a test failure: a
    refused input must be refused before either."""
    import admc.apps.cli as cli
    import admc.sim.simulate as sim_module

    preloaded: list[str] = []
    monkeypatch.setattr(cli, "_preload", lambda command: preloaded.append(command))

    def no_simulation(*args: object, **kwargs: object) -> None:
        raise AssertionError("the simulation ran before the bad option was refused")

    monkeypatch.setattr(sim_module, "simulate", no_simulation)
    return preloaded


def _os_error(path: Path) -> str:
    """What the OS says when asked to create ``path`` (the probe's answer, found here
    independently); "" if it may."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except OSError as err:
        return err.strerror or ""
    os.close(fd)
    os.unlink(path)
    return ""


def _bad_options(tmp: Path) -> list[tuple[list[str], list[str]]]:
    """(argv, the words its one error line must contain)."""
    a_file = _write(tmp / "afile", "x")
    fifo = tmp / "fifo"
    os.mkfifo(fifo)
    cases: list[tuple[list[str], list[str]]] = [
        *(([*SIM, "--dt", dt], ["--dt", "[0.0001, 0.1]"]) for dt in ("1", "25", "1e9", "0.5")),
        *(([*SIM, "--dt", dt], ["--dt"]) for dt in ("0", "-1e-3", "nan", "-inf", "1e-5", "x")),
        ([*SIM, "--seed", "-1"], ["--seed", "[0, 4,294,967,295]"]),
        ([*SIM, "--t-end", "30000"], ["--t-end", "1.2e+06 samples"]),
        ([*SIM, "--t-end", "0.01"], ["--t-end", "0.4 samples"]),
        ([*SIM, "--plot", f"{a_file}/x.png"], ["--plot", "afile is a file, not a folder"]),
        ([*SIM, "--csv", f"{a_file}/sub/x.csv"], ["--csv", "afile is a file, not a folder"]),
        ([*SIM, "--plot", ""], ["--plot", "empty file name"]),
        ([*SIM, "--plot", str(tmp)], ["--plot", "is a folder"]),
        ([*SIM, "--plot", str(tmp / "none" / "x.png")], ["--plot", "does not exist"]),
        ([*SIM, "--csv", str(fifo)], ["--csv", "FIFO"]),
        (["bench", "solve", "--horizons", "-5,5"], ["--horizons", "p=-5"]),
        (["bench", "solve", "--horizons", "2000,5"], ["--horizons", "p <= 1000"]),
        (["bench", "solve", "--steps", "1e9"], ["--steps"]),
        (["bench", "solve", "--calls", "5"], ["--calls", "bench solve"]),
        (["bench", "peers", "--plot", str(tmp / "x.png")], ["--plot", "--scaling"]),
        (["bench", "cases", "--csv", str(fifo)], ["--csv", "FIFO"]),
        (["report", "--out", ""], ["--out", "empty"]),
        (["report", "--out", a_file], ["--out", "is a file, not a folder"]),
        (["report", "--out", str(tmp / "r"), "--study", str(fifo)], ["--study", "FIFO"]),
        (["report", "--out", str(tmp / "r"), "--study", str(tmp)], ["--study", "folder"]),
        (["report", "--out", str(tmp / "r"), "--seeds", "100000"], ["--seeds"]),
        (["paper", "--out", f"{a_file}/p"], ["--out", "afile is a file"]),
        (["soak", "--steps", "5"], ["--steps", "[10, 100,000,000]"]),
        (["soak", "--seed", "-1"], ["--seed"]),
    ]
    if Path("/dev/full").exists():  # Linux: a device never is a result file
        cases += [
            ([*SIM, "--csv", "/dev/full"], ["--csv", "/dev/full", "character device"]),
            ([*SIM, "--csv", "/dev/null"], ["--csv", "/dev/null", "character device"]),
            (["bench", "cases", "--csv", "/dev/zero"], ["--csv", "character device"]),
            (["report", "--out", "/dev/zero"], ["--out", "character device"]),
            (["report", "--out", str(tmp / "r"), "--study", "/dev/zero"], ["--study", "device"]),
        ]
    for path in (Path("/proc/x.png"), Path("/sys/x.csv")):  # what the OS refuses (Linux)
        said = _os_error(path) if path.parent.is_dir() else ""
        if said:
            option = "--plot" if path.suffix == ".png" else "--csv"
            cases.append(([*SIM, option, str(path)], [option, str(path), said]))
    return cases


def test_every_bad_option_is_refused_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each bad value: exit 2, one line naming the option (and the OS's own words for a path
    it refuses), before the heavy imports and before any simulation."""
    preloaded = _no_work(monkeypatch)
    for argv, words in _bad_options(tmp_path):
        code = main(argv)
        captured = capsys.readouterr()
        assert code == 2, (argv, captured.err)
        line = _one_error_line(captured.err)
        assert line.startswith(f"admc {argv[0]}"), line
        for word in words:
            assert word in line, (argv, word, line)
        assert preloaded == [], (argv, preloaded)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "fifo"]  # no probe left


def test_a_writable_output_is_probed_and_left_as_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The probe creates and removes a new file, and leaves an existing one's bytes alone;
    the work then runs (here it stops at the stand-in simulation)."""
    _no_work(monkeypatch)
    old = tmp_path / "old.csv"
    old.write_text("keep me\n")
    new = tmp_path / "new.png"
    assert main([*SIM, "--csv", str(old), "--plot", str(new), "--t-end", "1"]) == 1
    assert "the simulation ran" in capsys.readouterr().err  # the stand-in: the checks passed
    assert old.read_text() == "keep me\n" and not new.exists()


@pytest.mark.parametrize(
    ("controller", "dt", "t_end"), [("admc", "0.1", "0.5"), ("pid", "1e-4", "0.01")]
)
def test_the_ends_of_the_dt_range_run(
    controller: str, dt: str, t_end: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """The paper's extreme sampling times (§4: 0.1 and 1e-4 s) are accepted and run."""
    argv = ["simulate", "--controller", controller, "--scenario", "step", "--dt", dt]
    assert main([*argv, "--t-end", t_end]) == 0
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [
        f"simulating {controller} on step ({float(t_end):g} s, dt = {float(dt):g} s)"
    ]
    assert "iae" in captured.out


@pytest.mark.skipif(os.name != "posix", reason="RLIMIT_FSIZE and SIGXFSZ are POSIX")
def test_a_write_that_fails_midway_names_the_file(tmp_path: Path) -> None:
    """A file-size limit (the OS refuses bytes past 2,000, as a full disk would): the probe
    passes, the trace's write fails, and the one line names --csv, the file and the OS's
    reason (EFBIG's own text); nothing else reaches stderr."""
    import errno
    import resource

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of death by SIGXFSZ
        resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000))

    csv = tmp_path / "trace.csv"
    res = subprocess.run(
        [sys.executable, "-m", "admc", *SIM, "--t-end", "2", "--csv", str(csv)],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limit,
        env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"},
    )
    assert res.returncode == 2, res.stderr
    lines = res.stderr.splitlines()
    assert lines[0].startswith("simulating pid on step"), lines
    assert lines[1:] == [f"admc simulate: --csv: cannot write {csv}: {os.strerror(errno.EFBIG)}"]


# --- admc solve: the input's limits ------------------------------------------------------------


def _solve_refused(
    argv: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> str:
    preloaded = _no_work(monkeypatch)
    assert main(argv) == 2
    assert preloaded == []  # refused before the solvers were imported
    return _one_error_line(capsys.readouterr().err)


def test_solve_refuses_a_file_over_the_size_limit_unread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sparse file one byte over 4 MiB (no byte of it is ever read: its size says it)."""
    from admc.apps.cli.solve import MAX_JSON_BYTES

    assert MAX_JSON_BYTES == 4 * 2**20  # the limit docs/cli.md states
    big = tmp_path / "big.json"
    with big.open("wb") as fh:
        fh.truncate(MAX_JSON_BYTES + 1)
    line = _solve_refused(["solve", str(big)], monkeypatch, capsys)
    assert "larger than 4,194,304 bytes" in line and "big.json" in line


def test_solve_reads_stdin_only_up_to_the_limit(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from admc.apps.cli.solve import MAX_JSON_BYTES

    class Endless(io.RawIOBase):  # /dev/zero's behaviour: never ends; counts what is read
        read_total = 0

        def readable(self) -> bool:
            return True

        def readinto(self, buffer) -> int:  # type: ignore[no-untyped-def]
            Endless.read_total += len(buffer)
            buffer[:] = b" " * len(buffer)
            return len(buffer)

    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BufferedReader(Endless())))
    line = _solve_refused(["solve", "-"], monkeypatch, capsys)
    assert "larger than 4,194,304 bytes" in line
    assert Endless.read_total <= MAX_JSON_BYTES + 2 * io.DEFAULT_BUFFER_SIZE


@pytest.mark.parametrize("depth", [17, 100, 100_000])
def test_solve_refuses_deep_nesting(
    depth: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """Deeper than 16 levels (100,000 is past Python's recursion limit: a RecursionError
    before), counting the top object as level 1."""
    nested = "[" * (depth - 1) + "]" * (depth - 1)
    path = _write(tmp_path / "deep.json", '{"p": ' + nested + "}")
    line = _solve_refused(["solve", path], monkeypatch, capsys)
    assert "nests deeper than 16 levels" in line


def test_solve_nesting_at_the_limit_reaches_the_field_checks(tmp_path: Path, capsys) -> None:
    nested = "[" * 15 + "]" * 15  # with the top object: 16 levels
    path = _write(
        tmp_path / "d16.json", json.dumps({**HAND_PROBLEM, "p": 0})[:-1] + ', "x": ' + nested + "}"
    )
    assert main(["solve", path]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "nests" not in line and "unknown field(s) x" in line


@pytest.mark.parametrize("digits", [310, 4301, 5000])
def test_solve_refuses_huge_integers(
    digits: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """More digits than any float64 has (309): refused by admc, not by Python's int-string
    limit (4,300 digits by default, a ValueError and exit 1 before)."""
    text = json.dumps(HAND_PROBLEM).replace('"p": 2', '"p": 1' + "0" * (digits - 1))
    path = _write(tmp_path / "int.json", text)
    line = _solve_refused(["solve", path], monkeypatch, capsys)
    assert f"an integer of {digits:,} digits; at most 309" in line


def test_solve_a_309_digit_integer_reaches_the_field_checks(tmp_path: Path, capsys) -> None:
    text = json.dumps(HAND_PROBLEM).replace('"p": 2', '"p": 1' + "0" * 308)
    assert main(["solve", _write(tmp_path / "int.json", text)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "digits" not in line and line.startswith("admc solve: p")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero (POSIX)")
def test_solve_of_an_endless_device_stops_at_the_limit(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _solve_refused(["solve", "/dev/zero"], monkeypatch, capsys)
    assert "/dev/zero is larger than 4,194,304 bytes" in line


# --- library warnings stay off the terminal unless --debug -----------------------------------

#: A child that makes ``admc solvers`` hit a numpy overflow and a library's UserWarning.
_NOISY = """
import sys, warnings
import numpy as np
from admc.apps.cli import main, solvers
quiet = solvers._solvers
def noisy(args):
    np.array([1e308]) * 10.0  # RuntimeWarning: overflow encountered in multiply
    warnings.warn("a library's own warning", UserWarning)
    return quiet(args)
solvers._solvers = noisy
raise SystemExit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("debug", [False, True])
def test_library_warnings_reach_stderr_only_with_debug(debug: bool) -> None:
    argv = [*(["--debug"] if debug else []), "solvers"]
    res = _run([sys.executable, "-c", _NOISY, *argv])
    assert res.returncode == 0, res.stderr
    assert "osqp" in res.stdout.split()
    if debug:
        assert "RuntimeWarning: overflow" in res.stderr and "UserWarning" in res.stderr
    else:
        assert res.stderr == ""


def test_a_full_disk_in_the_report_names_the_option_and_the_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """An OSError inside write_report (here ENOSPC, as the OS raises it for a full disk) is
    one line naming --out, the file the OS named and its reason (was "[Errno 28] ...")."""
    import errno

    out = tmp_path / "report"
    figure = out / "fig.png"

    def write_report(out_dir, *, seeds=16, progress=None):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(figure))

    _fake_report(monkeypatch, write_report)
    assert main(["report", "--out", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert line == (f"admc report: --out: failed in {out} ({figure}): {os.strerror(errno.ENOSPC)}")
