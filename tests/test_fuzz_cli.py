"""Fuzz: the CLI in-process, ``admc.apps.cli.main(argv)`` with generated argv and option values and
generated JSON problems on stdin.

Property: the exit code is 0 or 2 (never 1, "internal error"), nothing escapes ``main`` and
stderr never shows a traceback; an error is one line naming the command. Only commands that
finish in well under a second are run with valid values (``solve``, ``solvers``, short
``simulate`` runs); the long ones (``bench``, ``paper``, ``report``, ``study``) get bad values
only, which must fail before any work.
"""

from __future__ import annotations

import io
import json
import math
from contextlib import redirect_stderr, redirect_stdout
from typing import Any
from unittest import mock

from hypothesis import event, given, settings
from hypothesis import strategies as st

from admc.apps import cli
from tests.conftest import arx_step_response
from tests.fuzz_strategies import examples

S20 = [float(v) for v in arx_step_response([-1.811, 0.8147], [0.0044], 20)]


def run(argv: list[str], stdin: str | bytes = "") -> tuple[int, str, str]:
    """``main(argv)`` with stdin given and stdout/stderr captured."""
    out, err = io.StringIO(), io.StringIO()
    if isinstance(stdin, bytes):
        fake = io.TextIOWrapper(io.BytesIO(stdin), encoding="utf-8")
    else:
        fake = io.StringIO(stdin)
    with mock.patch("sys.stdin", fake), redirect_stdout(out), redirect_stderr(err):
        rc = cli.main(argv)
    return rc, out.getvalue(), err.getvalue()


def check(rc: int, err: str, record: bool = True) -> None:
    if record:  # a hypothesis event, reported by --hypothesis-show-statistics
        event(f"exit code {rc}")
    assert rc in (0, 2), f"exit code {rc}: {err}"
    assert "Traceback" not in err and "internal error" not in err, err
    if rc == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        assert lines and lines[-1].startswith("admc"), err


JSON_SCALAR = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.sampled_from([10**400, -(10**400), 1e308, -1e308, 1e300, 0.0]),
    st.floats(allow_nan=True, allow_infinity=True),  # json.dumps writes NaN/Infinity tokens
    st.text(max_size=5),
)
JSON_VALUE = st.recursive(
    JSON_SCALAR,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


@st.composite
def problem_json(draw: st.DrawFn) -> str:
    p = draw(st.integers(1, 8))
    data: dict[str, Any] = {
        "step_response": S20,
        "p": p,
        "c": draw(st.integers(1, p)),
        "r": 0.01,
        "y": 0.0,
        "free_response": [0.0] * p,
        "setpoint": 1.0,
        "u_prev": 0.0,
        "alpha": 0.5,
        "constraints": {"u_min": -1.0, "u_max": 1.5, "du_min": -0.25, "du_max": 0.25},
    }
    for _ in range(draw(st.integers(0, 2))):
        key = draw(st.sampled_from([*data, "extra", "constraints.u_min", "constraints.bad"]))
        value = draw(JSON_VALUE)
        if key.startswith("constraints."):
            old = data.get("constraints")
            data["constraints"] = {**(old if isinstance(old, dict) else {}), key[12:]: value}
        elif draw(st.integers(0, 5)) == 0:
            data.pop(key, None)
        else:
            data[key] = value
    text = json.dumps(data)
    if draw(st.integers(0, 10)) == 0:
        text = draw(st.sampled_from([text[:-3], "[1, 2]", "", "nul", text.replace(":", "=")]))
    return text


@settings(max_examples=examples(120))
@given(
    text=problem_json(),
    solver=st.sampled_from(["daqp", "osqp", "closed-form", "closed-form-clipped", "nope", ""]),
    fast=st.booleans(),
)
def test_cli_solve_fuzz(text: str, solver: str, fast: bool) -> None:
    argv = ["solve", "-", "--solver", solver, *([] if fast else ["--no-fast-path"])]
    rc, out, err = run(argv, text)
    check(rc, err)
    if rc == 0:
        sol = json.loads(out)  # the output is strict JSON: no NaN or Infinity tokens
        assert sol["solver"] == solver
        if sol["status"] == "optimal":
            assert all(isinstance(v, float) and math.isfinite(v) for v in sol["du"])


def test_cli_solve_non_utf8_stdin() -> None:
    rc, _, err = run(["solve", "-"], b"\xff\xfe{\x00")
    check(rc, err, record=False)
    assert rc == 2


VALUE = st.one_of(
    st.sampled_from(
        [
            "0",
            "-1",
            "1e-300",
            "1e300",
            "nan",
            "inf",
            "-inf",
            "x",
            "",
            "1e400",
            "0x10",
            "1_0",
            " 2",
            "1.5",
            "10" * 30,
        ]
    ),
    st.text(max_size=4),
)


@settings(max_examples=examples(40))
@given(
    controller=st.sampled_from(["pid", "dmc", "admc", "mpc"]),
    scenario=st.sampled_from(["step", "hover", "nope", ""]),
    options=st.lists(
        st.tuples(st.sampled_from(["--dt", "--seed", "--t-end", "--solver"]), VALUE),
        max_size=3,
    ),
)
def test_cli_simulate_fuzz(controller: str, scenario: str, options: list) -> None:
    argv = ["simulate", "--controller", controller, "--scenario", scenario]
    for name, value in options:
        argv += [name, value]
    # keep any valid run short: the last --t-end wins, so put ours first only if none given
    if not any(name == "--t-end" for name, _ in options):
        argv += ["--t-end", "0.1"]
    if any(name == "--t-end" for name, _ in options) and not _short_run(options):
        argv += ["--t-end", "0.1"]
    rc, _, err = run(argv)
    check(rc, err)


def _short_run(options: list) -> bool:
    t_end = [v for n, v in options if n == "--t-end"][-1]
    dt = ([v for n, v in options if n == "--dt"] or ["0.025"])[-1]
    try:
        return float(t_end) / float(dt) <= 40
    except (ValueError, ZeroDivisionError, OverflowError):
        return True  # rejected anyway


BAD_LONG_COMMANDS = [
    ["bench", "solve", "--steps", "0"],
    ["bench", "solve", "--steps", "x"],
    ["bench", "solve", "--horizons", "5,6"],
    ["bench", "solve", "--horizons", "a,b"],
    ["bench", "solve", "--solver", "nope", "--steps", "1"],
    ["bench", "nope"],
    ["paper", "--seeds", "0"],
    ["paper", "--seeds", "nan"],
    ["paper", "--seed", "x"],
    ["report"],
    ["report", "--out", "x", "--seeds", "-3"],
    ["study", "run"],
    ["study", "run", "/nonexistent/study.toml"],
    ["study", "walk", "x.toml"],
    ["study", "run", "x.toml", "--workers", "0"],
    ["nope"],
    [],
    ["--debugg"],
    ["solve"],
    ["solve", "/nonexistent.json"],
    ["solve", "/"],
    ["simulate", "--controller", "pid"],
]


@settings(max_examples=examples(40))
@given(
    argv=st.one_of(
        st.sampled_from(BAD_LONG_COMMANDS),
        st.lists(
            st.sampled_from(
                [
                    "solvers",
                    "--version",
                    "--help",
                    "-h",
                    "bench",
                    "--steps",
                    "0",
                    "x",
                    "--seeds",
                    "-1",
                    "simulate",
                    "paper",
                    "study",
                    "run",
                ]
            ),
            max_size=4,
        ),
    )
)
def test_cli_argv_fuzz(argv: list[str]) -> None:
    # the token list cannot form a valid bench/study/report run; a bare "paper" would start
    # the whole comparison, so give it a bad --seeds (its own validation is what runs)
    if argv == ["paper"]:
        argv = ["paper", "--seeds", "0"]
    rc, _, err = run(argv)
    check(rc, err)
