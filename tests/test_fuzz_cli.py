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
import os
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


# --- every option of every command: bad values are exit 2 and one line naming the option ---

#: The commands' required arguments, valid and quick to check, so that only the fuzzed
#: option is at fault.
BASE = {
    "simulate": ["simulate", "--controller", "pid", "--scenario", "step"],
    "bench solve": ["bench", "solve"],
    "bench adaptive": ["bench", "adaptive"],
    "bench peers": ["bench", "peers"],
    "bench peers --scaling": ["bench", "peers", "--scaling"],
    "bench simulate": ["bench", "simulate"],
    "bench plant": ["bench", "plant"],
    "bench cases": ["bench", "cases"],
    "soak": ["soak"],
    "paper": ["paper"],
    "report": ["report", "--out", "{tmp}/report"],
    "solve": ["solve", "-"],
    "export": ["export", "{tmp}/exported"],
    "tune": [
        "tune",
        os.path.join(os.path.dirname(__file__), "..", "studies", "tune", "dmc_tune.toml"),
    ],
}

NOT_AN_INTEGER = st.one_of(
    st.sampled_from(["x", "", "1.5", "1e3", "0x10", "nan", "inf", "1_0", "--", "-x", "1,2"]),
    st.text(max_size=6).filter(lambda t: not t.strip().lstrip("+-").isdigit()),
)


def ints_outside(low: int, high: int) -> st.SearchStrategy[str]:
    return st.one_of(
        st.integers(max_value=low - 1).map(str),
        st.integers(min_value=high + 1).map(str),
        NOT_AN_INTEGER,
    )


def floats_outside(low: float, high: float) -> st.SearchStrategy[str]:
    return st.one_of(
        st.floats(max_value=low, exclude_max=True).map(repr),
        st.floats(min_value=high, exclude_min=True).map(repr),
        st.sampled_from(["nan", "-nan", "inf", "-inf", "x", "", "1e999", "0x1p-3", "--"]),
    )


def _bad_paths(tmp: str) -> st.SearchStrategy[str]:
    """Output paths the OS or admc must refuse: empty, a folder, a device, a FIFO, a file
    used as a folder, a missing folder, a NUL byte."""
    return st.sampled_from(
        [
            "",
            " ",
            tmp,
            "/dev/null",
            "/dev/zero",
            "/dev/full",
            f"{tmp}/fifo",
            f"{tmp}/afile/x.png",
            f"{tmp}/none/x.png",
            "/proc/x.png",
            "/sys/x.csv",
            "a\x00b.png",
        ]
    )


NAME = st.text(max_size=8).filter(lambda t: t not in ("osqp", "daqp", "auto"))


#: (command, option) -> bad values; ``tests/test_fuzz_cli.py::test_the_table_covers_every_
#: option`` checks against the parser that no option of these commands is missing.
def bad_values(tmp: str) -> dict[tuple[str, str], st.SearchStrategy[str]]:
    from admc.apps.cli import common as c

    paths = _bad_paths(tmp)
    return {
        ("simulate", "--controller"): NAME.filter(lambda t: t not in ("pid", "dmc", "admc")),
        ("simulate", "--scenario"): NAME.filter(lambda t: t not in ("step", "ramp", "hover")),
        ("simulate", "--solver"): NAME,  # with --controller pid: any --solver is refused
        ("simulate", "--seed"): ints_outside(0, c.MAX_SEED),
        ("simulate", "--dt"): floats_outside(*c.DT_RANGE),
        ("simulate", "--t-end"): floats_outside(*c.T_END_RANGE),
        ("simulate", "--plot"): st.one_of(paths, st.sampled_from([f"{tmp}/x.nope", "x"])),
        ("simulate", "--csv"): paths,
        ("bench solve", "--solver"): NAME,
        ("bench solve", "--horizons"): st.one_of(
            st.tuples(st.integers(-5, 5), st.integers(-5, 5))
            .filter(lambda pc: not 1 <= pc[1] <= pc[0])
            .map(lambda pc: f"{pc[0]},{pc[1]}"),
            st.integers(c.MAX_HORIZON + 1).map(lambda p: f"{p},1"),
            st.sampled_from(["5", "5,", ",5", "a,b", "5,5,5", "", "-5,5"]),
        ),
        ("bench solve", "--steps"): ints_outside(1, c.MAX_STEPS),
        ("bench adaptive", "--steps"): ints_outside(1, c.MAX_STEPS),
        ("bench peers", "--contender"): NAME,
        ("bench peers", "--plot"): st.just(f"{tmp}/x.png"),  # without --scaling
        ("bench peers --scaling", "--plot"): st.one_of(paths, st.just(f"{tmp}/x.nope")),
        ("bench peers --scaling", "--horizons"): st.just("5,5"),  # not with --scaling
        ("bench simulate", "--repeats"): ints_outside(1, c.MAX_REPEATS),
        ("bench simulate", "--t-end"): floats_outside(*c.T_END_RANGE),
        ("bench plant", "--calls"): ints_outside(1, c.MAX_CALLS),
        ("bench cases", "--seeds"): ints_outside(1, c.MAX_SEEDS),
        ("bench cases", "--workers"): ints_outside(1, c.MAX_WORKERS),
        ("bench cases", "--csv"): paths,
        ("bench cases", "--engine"): NAME.filter(lambda t: t not in ("python", "c")),
        ("bench plant", "--no-check"): st.just(""),  # a flag of bench solve only
        ("bench plant", "--scaling"): st.just(""),  # a flag of bench peers only
        ("soak", "--loop"): NAME.filter(lambda t: t not in ("adaptive", "closed", "both")),
        ("soak", "--steps"): ints_outside(10, c.MAX_SOAK_STEPS),
        ("soak", "--seed"): ints_outside(0, c.MAX_SEED),
        ("soak", "--engine"): NAME.filter(lambda t: t not in ("python", "c")),
        ("paper", "--out"): st.sampled_from(["", "/dev/zero", f"{tmp}/afile", "/proc/p"]),
        ("paper", "--seeds"): ints_outside(1, c.MAX_SEEDS),
        ("paper", "--seed"): ints_outside(0, c.MAX_SEED),
        ("paper", "--bench-seeds"): ints_outside(0, c.MAX_SEEDS),
        ("report", "--out"): st.sampled_from(["", "/dev/zero", f"{tmp}/afile", "/proc/r"]),
        ("report", "--seeds"): ints_outside(1, c.MAX_SEEDS),
        ("report", "--study"): st.sampled_from(["", "/dev/zero", tmp, f"{tmp}/none.csv"]),
        ("report", "--tuning"): st.sampled_from(["", "/dev/zero", tmp, f"{tmp}/none.db"]),
        ("tune", "--n-trials"): ints_outside(1, 100_000),
        ("tune", "--storage"): st.sampled_from(["", tmp, "/dev/zero", f"{tmp}/fifo"]),
        ("tune", "--workers"): ints_outside(1, c.MAX_WORKERS),
        ("tune", "--scheduler"): st.sampled_from(["", " ", "localhost", "tcp://", "x:8786"]),
        ("tune", "--sensitivity"): ints_outside(2, 50),
        ("tune", "--plot"): st.one_of(paths, st.sampled_from([f"{tmp}/x.nope", "x"])),
        ("solve", "--solver"): NAME.filter(lambda t: t not in ("closed-form", "unconstrained")),
        ("solve", "--no-fast-path"): st.just("=x"),  # a flag takes no value
        ("export", "--controller"): NAME.filter(lambda t: t not in ("dmc", "admc", "pid")),
        ("export", "--solver"): NAME,
        ("export", "--p"): ints_outside(1, 1000),
        ("export", "--c"): ints_outside(1, 64),
        ("export", "--sigma-y"): floats_outside(1e-6, 1e3),
        ("export", "--dt"): floats_outside(*c.DT_RANGE),
        ("export", "--plant"): st.just("=x"),  # a flag takes no value
        ("export", "--overwrite"): st.just("=x"),
    }


#: Parser options no fuzz row needs: help, and flags whose every value is valid.
NO_BAD_VALUE = {"-h", "--help", "--no-check", "--scaling", "--no-fast-path"}


def test_the_table_covers_every_option() -> None:
    """Every option of every command (but ``study``, another module's: its fuzz is
    tests/test_study_fuzz.py, and ``demo``/``solvers``, which take none) has a row."""
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    rows = {(cmd.split()[0], opt) for cmd, opt in bad_values("/tmp")}
    for name, command in sub.choices.items():
        if name in ("study", "demo", "solvers"):
            continue
        for action in command._actions:
            for opt in action.option_strings:
                if opt not in NO_BAD_VALUE:
                    assert (name, opt) in rows, f"no fuzz row for admc {name} {opt}"


@settings(max_examples=examples(150), deadline=None)
@given(data=st.data())
def test_every_option_s_bad_values_are_one_line(data: st.DataObject, tmp_path_factory) -> None:
    tmp = tmp_path_factory.getbasetemp() / "fuzz_cli"
    if not tmp.exists():
        tmp.mkdir()
        (tmp / "afile").write_text("x")
        os.mkfifo(tmp / "fifo")
    table = bad_values(str(tmp))
    command, option = data.draw(st.sampled_from(sorted(table)), label="option")
    value = data.draw(table[(command, option)], label="value")
    base = [arg.format(tmp=tmp) for arg in BASE[command]]
    if option in ("--no-check", "--scaling"):
        argv = [*base, option]
    elif value.startswith("="):
        argv = [*base, option + value]
    else:
        argv = [*base, option, value]
    rc, out, err = run(argv, stdin="{}")
    event(f"{command} {option}: exit {rc}")
    assert rc == 2, (argv, out, err)
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, (argv, err)
    assert lines[0].startswith(f"admc {command.split()[0]}"), (argv, lines)
    assert option in lines[0] or option.lstrip("-") in lines[0], (argv, lines)
