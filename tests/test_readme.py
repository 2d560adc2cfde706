"""The README's promises: CI runs exactly its test command."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _bash_blocks(text: str) -> list[str]:
    return [b.strip() for b in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def test_ci_runs_the_readme_test_command() -> None:
    blocks = _bash_blocks((ROOT / "README.md").read_text())
    test_cmds = [b for b in blocks if "pytest" in b and b.startswith("python3 -m venv")]
    assert len(test_cmds) == 1, test_cmds
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_cmds[0] in ci_lines


def test_readme_has_exactly_two_fresh_machine_commands() -> None:
    blocks = _bash_blocks((ROOT / "README.md").read_text())
    fresh = [b for b in blocks if b.startswith("python3 -m venv")]
    assert len(fresh) == 2
    assert any(b.endswith("admc report --out report") for b in fresh)


def test_readme_closed_loop_example_runs(tmp_path, monkeypatch) -> None:
    """The five-line PID-vs-DMC ramp example, run as written (in a temporary folder)."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    example = next(b for b in blocks if "simulate(" in b)
    code_lines = [ln for ln in example.strip().splitlines() if ln and not ln.startswith("from")]
    assert len(code_lines) <= 5
    monkeypatch.chdir(tmp_path)
    import matplotlib

    matplotlib.use("Agg")
    exec(compile(example, "README-example", "exec"), {})
    assert (tmp_path / "ramp.png").stat().st_size > 1000


def test_readme_solve_example_runs() -> None:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    example = next(b for b in blocks if "admc.solve(" in b)
    exec(compile(example, "README-solve", "exec"), {})


#: Backends that the main-job install (``pip install .``, no extras) provides.
MAIN_JOB_SOLVERS = {
    "closed-form",
    "closed-form-clipped",
    "osqp",
    "daqp",
    "unconstrained",
    "qpsolvers:osqp",
    "qpsolvers:daqp",
    "casadi:qpoases",
    "casadi:osqp",
    "casadi:daqp",
}


def test_readme_solve_api_example_runs_after_the_main_job_install(capsys) -> None:
    """The solve-API block names only backends of the main dependencies, and runs as written."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    example = next(b for b in blocks if "admc.solve(" in b)
    loop = re.search(r"for solver in (\[.*?\]):", example)
    assert loop is not None
    names = set(ast.literal_eval(loop.group(1)))
    assert names and names <= MAIN_JOB_SOLVERS, names - MAIN_JOB_SOLVERS
    exec(compile(example, "README-solve-example", "exec"), {})
    out = capsys.readouterr().out
    assert "closed-form unconstrained_violates" in out
    assert "osqp optimal" in out


def _readme_command(start: str) -> list[str]:
    """The README's command line that starts with ``start`` (in a bash block), as argv
    without ``admc`` and without its comment."""
    import shlex

    for block in _bash_blocks((ROOT / "README.md").read_text()):
        for line in block.splitlines():
            if line.startswith(start):
                return shlex.split(line, comments=True)[1:]
    raise AssertionError(f"no README command starts with {start!r}")


def test_readme_solve_command_runs_as_written(monkeypatch, capsys) -> None:
    """``admc solve examples/problem.json --solver daqp`` from the clone's root: the shipped
    file is the paper's ARX (eqs 6-7) with a 1 m set-point and a 0.25 slew limit, and the
    answer is checked by the KKT conditions of eq. (15) computed here from the file: every
    move on its slew bound, each with a non-negative multiplier, the thrust box inactive."""
    import json

    import numpy as np

    from admc.apps.cli import main

    argv = _readme_command("admc solve ")
    assert argv[:2] == ["solve", "examples/problem.json"], argv
    monkeypatch.chdir(ROOT)
    assert main(argv) == 0
    sol = json.loads(capsys.readouterr().out)
    data = json.loads((ROOT / "examples" / "problem.json").read_text())
    s, p, c, r = np.asarray(data["step_response"]), data["p"], data["c"], data["r"]
    G = np.array([[s[i - j] if i >= j else 0.0 for j in range(c)] for i in range(p)])
    e = np.full(p, data["setpoint"]) - np.asarray(data["free_response"])
    du = np.asarray(sol["du"])
    assert sol["status"] == "optimal"
    np.testing.assert_allclose(du, 0.25, rtol=0, atol=1e-9)  # du_max on every move
    u = data["u_prev"] + np.cumsum(du)
    assert u.max() < data["constraints"]["u_max"] - 0.2  # the thrust box is not active
    grad = 2 * (G.T @ (G @ du - e) + r * du)  # of eq. (15)'s J
    assert (grad < 0).all()  # KKT: -grad = mu >= 0 for the active upper bounds: optimal
    assert sol["cost"] == pytest.approx(float(np.sum((e - G @ du) ** 2) + r * du @ du), rel=1e-9)
