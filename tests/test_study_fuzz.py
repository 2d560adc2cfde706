"""Study files: every malformed document gives admc's ProblemError naming the field, never a
native exception (issue 11), checked on the issue's examples and on generated TOML.

The fuzz is derandomized (CI sees the same cases every time). A longer profile::

    ADMC_FUZZ_EXAMPLES=2000 python -m pytest -q tests/test_study_fuzz.py -p no:cacheprovider
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import admc
from admc.apps.cli import main
from admc.apps.study import Study, check_names, check_settings, load_study

LONG = int(os.environ.get("ADMC_FUZZ_EXAMPLES", "0"))
FUZZ = settings(
    max_examples=LONG or 60,
    derandomize=not LONG,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

HEAD = 'name = "x"\ncontroller = "dmc"\nscenarios = ["step"]\n'


@pytest.mark.parametrize(
    "text, field",
    [
        ('name = "x"\ncontroller = "dmc"\nscenarios = 3\n', "scenarios"),
        ('name = "x"\ncontroller = "dmc"\nscenarios = "step"\n', "scenarios"),
        (HEAD + "grid = [1]\n", "grid"),
        (HEAD + "fixed = 3\n", "fixed"),
        (HEAD + "seed = 1" + "0" * 400 + "\n", "seed"),
        (HEAD + "seed = -1\n", "seed"),
        (HEAD + "seed = 1.5\n", "seed"),
        (HEAD + "replicates = 0\n", "replicates"),
        (HEAD + "replicates = 1" + "0" * 30 + "\n", "replicates"),
        (HEAD + "dt = 1e400\n", "dt"),
        (HEAD + "dt = nan\n", "dt"),
        (HEAD + 'dt = "fast"\n', "dt"),
        (HEAD + "time_limit = -1\n", "time_limit"),
        (HEAD + "margins = 1\n", "margins"),
        (HEAD + "[grid]\np = [1" + "0" * 400 + "]\n", "grid.p"),
        (HEAD + "[grid]\np = []\n", "grid.p"),
        (HEAD + "[grid]\np = 5\n", "grid.p"),
        (HEAD + "[grid]\np = [5, 5]\n", "grid.p"),
        (HEAD + "[grid]\np = [[5]]\n", "grid.p"),
        (HEAD + "[fixed]\nr = nan\n", "fixed.r"),
        (HEAD + "[fixed]\nr = [0.1]\n", "fixed.r"),
        (HEAD + "[fixed]\nr = 0.1\n[grid]\nr = [1.0]\n", "grid.r"),
        (HEAD + "[fixed]\nstatus = 1\n", "fixed.status"),
        (HEAD + "bogus = 1\n", "bogus"),
        ('controller = "dmc"\nscenarios = ["step"]\nname = "a/b"\n', "name"),
        ('name = "x"\nscenarios = ["step"]\n', "controller"),
        ('name = "x"\ncontroller = 3\nscenarios = ["step"]\n', "controller"),
        ('name = "x"\ncontroller = "dmc"\nscenarios = ["step", "step"]\n', "scenarios"),
    ],
)
def test_malformed_study_files_name_the_field(tmp_path: Path, text: str, field: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(text)
    with pytest.raises(admc.ProblemError) as info:
        load_study(path)
    assert str(info.value).startswith(f"{field}:"), str(info.value)
    assert len(str(info.value)) < 400  # a 400-digit integer is not echoed whole


def test_unreadable_files_are_problem_errors(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(HEAD.encode() + b'description = "caf\xe9"\n')
    with pytest.raises(admc.ProblemError, match=r"^study: .* line 4: not UTF-8"):
        load_study(path)
    with pytest.raises(admc.ProblemError, match=r"^study: .*not valid TOML"):
        (tmp_path / "bad.toml").write_text("name = [")
        load_study(tmp_path / "bad.toml")
    with pytest.raises(admc.ProblemError, match=r"^study: cannot read"):
        load_study(tmp_path / "missing.toml")
    with pytest.raises(admc.ProblemError, match=r"^study: cannot read"):
        load_study(tmp_path)  # a folder


def test_big_values_that_reach_the_controller_are_reported_per_point() -> None:
    """A value in range for TOML that the controller rejects or cannot hold is a grid
    point's failure (key, value, reason), not an OverflowError."""
    study = Study("b", "dmc", ("step",), grid={"p": (20, 2**62), "r": (0.01, -1.0)})
    with pytest.raises(admc.ProblemError, match=r"^3 of 4 grid points of b") as info:
        check_settings(study)
    msg = str(info.value)
    assert "p=20, r=-1.0: r: must be " in msg  # the field, then its range
    assert "p=4611686018427387904, r=0.01: " in msg


# --- generated documents ------------------------------------------------------------------

KEYS = [
    "name", "description", "controller", "scenarios", "seed", "replicates", "dt", "t_end",
    "time_limit", "envelope", "margins", "fixed", "grid", "junk",
]  # fmt: skip
SETTINGS = ["p", "c", "r", "alpha", "solver", "model", "climb_rate", "variant", "dither", "x"]

scalars = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, 1, 2, 5, 20, 10**400, -1]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.01, 0.5, 1.0, 0.025, 1e-300, 1e300]),
    st.booleans(),
    st.sampled_from(["dmc", "step", "daqp", "osqp", "paper", "rls", "", "x y"]),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=3),
        st.dictionaries(st.sampled_from(SETTINGS), inner, max_size=2),
    ),
    max_leaves=6,
)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, str):
        return '"' + "".join(c if c.isprintable() and c not in '"\\' else "_" for c in v) + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    assert isinstance(v, dict)
    return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"


@st.composite
def documents(draw: st.DrawFn) -> str:
    """A TOML study file: mostly plausible (the valid keys, sensible values), some junk."""
    doc = {
        "name": '"fuzz"',
        "controller": _toml_value(draw(st.sampled_from(["dmc", "pid", "admc", "lqr"]))),
        "scenarios": _toml_value(draw(st.sampled_from([["step"], ["noise"], ["x"], []]))),
    }
    for key in draw(st.lists(st.sampled_from(KEYS), max_size=4, unique=True)):
        doc[key] = _toml_value(draw(values))
    lines = [f"{k} = {v}" for k, v in doc.items()]
    for table in ("fixed", "grid"):
        if table in doc or not draw(st.booleans()):
            continue
        lines.append(f"[{table}]")
        for name in draw(st.lists(st.sampled_from(SETTINGS), max_size=2, unique=True)):
            if table == "grid":
                cell = draw(st.lists(scalars, min_size=0, max_size=3))
            else:
                cell = draw(values)
            lines.append(f"{name} = {_toml_value(cell)}")
    return "\n".join(lines) + "\n"


def _contract(path: Path) -> None:
    """load_study and check_names: a valid Study or admc's own error, nothing else."""
    try:
        study = load_study(path)
    except admc.ProblemError as err:
        assert str(err) and "\n" not in str(err)
        return
    assert isinstance(study, Study)
    try:
        check_names(study)
    except admc.ProblemError:
        pass


@FUZZ
@given(text=documents())
def test_generated_documents_give_a_study_or_a_problem_error(text: str, tmp_path_factory) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "s.toml"
    path.write_text(text)
    _contract(path)


@FUZZ
@given(data=st.binary(max_size=200))
def test_generated_bytes_give_a_study_or_a_problem_error(data: bytes, tmp_path_factory) -> None:
    path = tmp_path_factory.mktemp("fuzzb") / "s.toml"
    path.write_bytes(HEAD.encode() + data)
    _contract(path)


@settings(
    max_examples=LONG // 4 or 25,
    derandomize=not LONG,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(text=documents())
def test_admc_study_check_exits_0_or_2_with_one_line(text: str, tmp_path_factory) -> None:
    """``admc study check``: exit 0 (valid, every controller built) or 2 with one line on
    stderr, never a traceback or an internal error."""
    path = tmp_path_factory.mktemp("cli") / "s.toml"
    path.write_text(text)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["study", "check", str(path)])
    lines = err.getvalue().splitlines()
    if code == 0:
        assert "valid" in out.getvalue() and not lines
    else:
        assert code == 2, err.getvalue()
        assert len(lines) == 1 and lines[0].startswith("admc study: "), lines
        assert "internal error" not in lines[0] and "Traceback" not in err.getvalue()
