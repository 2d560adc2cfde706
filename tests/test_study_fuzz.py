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
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import admc
from admc.apps.cli import main
from admc.apps.study import Study, check_names, check_settings, load_study
from tests.fuzz_strategies import check_contract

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


# --- the study entry points: load, run_study, write_report (issue 18) ------------------------


@pytest.fixture(scope="module")
def result_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real result file of 2 runs (pid, 0.2 s each)."""
    from admc.apps.study import run_study

    path = tmp_path_factory.mktemp("res") / "r.csv"
    run_study(Study("f", "pid", ("step",), grid={"omega": (2.0, 3.0)}, t_end=0.2), path, workers=1)
    return path


def _odd_paths(tmp: Path) -> dict[str, object]:
    fifo = tmp / "fifo.csv"
    if not fifo.exists() and hasattr(os, "mkfifo"):
        os.mkfifo(fifo)
    return {
        "int": 123,
        "none": None,
        "empty": "",
        "bytes": b"r.csv",
        "dot": ".",
        "folder": tmp,
        "dev-null": "/dev/null",
        "dev-zero": "/dev/zero",
        "fifo": fifo,
        "missing": tmp / "missing.csv",
        "list": ["r.csv"],
        "nul": "r\x00.csv",
    }


ODD_PATHS = ["int", "none", "empty", "bytes", "dot", "folder", "dev-null", "dev-zero", "fifo",
             "missing", "list", "nul"]  # fmt: skip


@pytest.mark.parametrize("kind", ODD_PATHS)
def test_load_of_odd_paths_names_the_argument(kind: str, tmp_path: Path) -> None:
    """load(123), load(None), load("."), a device, a FIFO (which would block): admc's error
    naming ``path``, a TypeError too where the type is wrong; never a hang or native error."""
    value = _odd_paths(tmp_path)[kind]
    if kind == "fifo" and not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs on this platform")
    with pytest.raises(admc.ProblemError, match=r"^path: ") as info:
        admc.study.load(value)
    assert isinstance(info.value, TypeError) == (kind in ("int", "none", "bytes", "list"))


@pytest.mark.parametrize(
    "kwargs, field, is_type",
    [
        ({"keys": "abc"}, "keys", True),
        ({"keys": b"abc"}, "keys", True),
        ({"keys": 5}, "keys", True),
        ({"keys": [1, 2]}, "keys", True),
        ({"study": 3}, "study", True),
        ({"study": "nope"}, "study", False),
        ({"generation": 1.5}, "generation", True),
        ({"generation": "zzz"}, "generation", False),
        ({"all_studies": 1}, "all_studies", True),
        ({"all_generations": "yes"}, "all_generations", True),
        ({"bad_lines": "ignore"}, "bad_lines", False),
    ],
)
def test_load_arguments_name_the_field(result_csv: Path, kwargs, field: str, is_type) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}: ") as info:
        admc.study.load(result_csv, **kwargs)
    assert isinstance(info.value, TypeError) == is_type


def test_load_with_keys_of_no_row_is_empty_not_an_error(result_csv: Path) -> None:
    assert len(admc.study.load(result_csv, keys=set())) == 0
    keys = set(pd_read(result_csv)["key"])
    assert set(admc.study.load(result_csv, keys=keys)["key"]) == keys


def pd_read(path: Path) -> Any:
    """A second reader: pandas on the raw file."""
    import pandas as pd

    return pd.read_csv(path)


@pytest.mark.parametrize(
    "kind", ["int", "none", "empty", "bytes", "folder", "dev-null", "fifo", "nul"]
)
def test_run_study_refuses_odd_outputs_up_front(kind: str, tmp_path: Path) -> None:
    from admc.apps.study import run_study

    if kind == "fifo" and not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs on this platform")
    value = _odd_paths(tmp_path)[kind]
    study = Study("o", "pid", ("step",), t_end=0.2)
    with pytest.raises(admc.ProblemError, match=r"^out: "):
        run_study(study, value, workers=1)  # type: ignore[arg-type]


def test_admc_study_run_refuses_a_fifo_and_a_device_in_one_line(tmp_path: Path) -> None:
    if not hasattr(os, "mkfifo"):
        pytest.skip("no FIFOs on this platform")
    toml = tmp_path / "s.toml"
    toml.write_text(HEAD + "t_end = 0.2\n")
    for out in (str(_odd_paths(tmp_path)["fifo"]), "/dev/null", "/dev/full"):
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            code = main(["study", "run", str(toml), "--out", out])
        assert code == 2 and err.getvalue().count("\n") == 1
        assert err.getvalue().startswith(f"admc study: --out: {out} is a ")


def test_a_grid_over_the_limit_is_refused_before_its_values_are_read(tmp_path: Path) -> None:
    """1,001 x 1,000 values (each a string that would fail if read): refused by size, naming
    the grid key, with the limit; also through ``admc study check``, in one line."""
    from admc.apps.study.spec import MAX_RUNS

    values = ", ".join(f'"v{i}"' for i in range(1000))
    path = tmp_path / "big.toml"
    path.write_text(HEAD + f"[grid]\nr = [{values}, 0.5]\np = [{values}]\n")
    with pytest.raises(admc.ProblemError, match=rf"^grid\.p: .*at most {MAX_RUNS} runs"):
        load_study(path)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert main(["study", "check", str(path)]) == 2
    assert err.getvalue().count("\n") == 1 and "grid.p" in err.getvalue()
    few = Study("f", "pid", ("step", "noise"), grid={"omega": tuple(range(1, 51))}, replicates=10)
    assert few.n_runs == 1000  # 50 x 2 x 10, by hand
    with pytest.raises(admc.ProblemError, match=r"^grid: 50 grid points x 2 scenarios x "):
        Study("f", "pid", ("step", "noise"), grid={"omega": tuple(range(1, 51))},
              replicates=MAX_RUNS // 100 + 1)  # fmt: skip


def test_a_huge_study_file_is_refused_by_its_size(tmp_path: Path) -> None:
    from admc.apps.study.spec import MAX_FILE_BYTES

    path = tmp_path / "huge.toml"
    path.write_text(HEAD + "description = '" + "x" * MAX_FILE_BYTES + "'\n")
    with pytest.raises(admc.ProblemError, match=rf"^study: .* at most {MAX_FILE_BYTES} bytes"):
        load_study(path)


def test_study_check_samples_a_large_grid_and_says_so(tmp_path: Path) -> None:
    """A 40 x 40 grid (1,600 points): the run count and an estimate come first, then at most
    CHECK_POINTS points are built, every value of both settings among them."""
    from admc.apps.study import cli as study_cli
    from admc.apps.study.settings import sample_points

    grid = {
        "omega": tuple(1.0 + i / 10 for i in range(40)),
        "zeta": tuple(0.5 + i / 100 for i in range(40)),
    }
    study = Study("big", "pid", ("step",), grid=grid, replicates=3)
    points = sample_points(study, study_cli.CHECK_POINTS)
    assert len(points) == study_cli.CHECK_POINTS < 1600
    for key, values in grid.items():
        assert {p[key] for p in points} == set(values)
    assert len({tuple(sorted(p.items())) for p in points}) == len(points)
    path = tmp_path / "big.toml"
    omegas = ", ".join(repr(v) for v in grid["omega"])
    zetas = ", ".join(repr(v) for v in grid["zeta"])
    path.write_text(
        'name = "big"\ncontroller = "pid"\nscenarios = ["step"]\nreplicates = 3\n'
        f"[grid]\nomega = [{omegas}]\nzeta = [{zetas}]\n"
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["study", "check", str(path)]) == 0
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("study big (") and "= 4800 runs" in lines[0]  # 1600 x 3
    assert "about " in lines[0]
    assert lines[1].startswith(f"checking {study_cli.CHECK_POINTS} of 1600 grid points")
    assert lines[2].startswith("study big: valid; 1600 grid points")


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"frame": "x.csv"}, "frame"),
        ({"frame": 123}, "frame"),
        ({"out": 123}, "out"),
        ({"out": None}, "out"),
        ({"metric": 3}, "metric"),
        ({"metric": "nope"}, "metric"),
        ({"summary_md": "yes"}, "summary_md"),
    ],
)
def test_write_report_arguments_name_the_field(result_csv: Path, tmp_path: Path, kwargs, field):
    args = {"frame": admc.study.load(result_csv), "out": tmp_path / "rep", **kwargs}
    with pytest.raises(admc.ProblemError, match=rf"^{field}: "):
        admc.study.write_report(args.pop("frame"), **args)
    assert not (tmp_path / "rep").exists()


SLOW = [HealthCheck.too_slow, HealthCheck.function_scoped_fixture]


def _quiet(text: str) -> None:
    assert text and "\n" not in text


LOAD_FIELDS = ("path", "keys", "study", "generation", "all_studies", "all_generations",
               "bad_lines")  # fmt: skip
odd = st.one_of(
    st.none(),
    st.integers(-2, 2),
    st.floats(allow_nan=True),
    st.text(max_size=6),
    st.binary(max_size=4),
    st.booleans(),
    st.lists(st.one_of(st.text(max_size=4), st.integers()), max_size=3),
    st.sampled_from([np.int64(1), np.bool_(True), "skip", "error", "f", ""]),
)


@settings(max_examples=LONG or 80, derandomize=not LONG, deadline=None, suppress_health_check=SLOW)
@given(data=st.data())
def test_fuzz_load_gives_a_frame_or_names_a_field(result_csv: Path, data: st.DataObject) -> None:
    kwargs = {}
    fine = {
        "keys": st.sets(st.text(max_size=3)),
        "study": st.sampled_from(["f", "g"]),
        "generation": st.text("0123456789abcdef", max_size=4),
        "all_studies": st.booleans(),
        "all_generations": st.booleans(),
        "bad_lines": st.sampled_from(["skip", "error"]),
    }
    for name in data.draw(st.lists(st.sampled_from(LOAD_FIELDS[1:]), max_size=3, unique=True)):
        kwargs[name] = data.draw(st.one_of(fine[name], odd), label=name)
    good = st.sampled_from([result_csv, str(result_csv)])
    path = data.draw(st.one_of(good, good, good, odd), label="path")
    frame = check_contract(LOAD_FIELDS, lambda: admc.study.load(path, **kwargs, notify=_quiet))
    if frame is not None:
        assert set(frame["key"]) <= set(pd_read(result_csv)["key"])


RUN_FIELDS = ("study", "out", "workers", "chunk", "retry_failed", "wait", "grid")


@settings(
    max_examples=LONG // 4 or 30, derandomize=not LONG, deadline=None, suppress_health_check=SLOW
)
@given(data=st.data())
def test_fuzz_run_study_runs_or_names_a_field(tmp_path: Path, data: st.DataObject) -> None:
    """run_study's arguments and a grid of numbers with look-alike duplicates: a run (each
    run exactly once in the file) or admc's error naming the field."""
    from admc.apps.study import run_study

    numbers = st.sampled_from([2, 2.0, 3, 3.5, np.int64(2), np.float64(3.5), 4])
    omegas = data.draw(st.lists(numbers, min_size=1, max_size=3), label="omega")
    kwargs = {}
    for name in data.draw(st.lists(st.sampled_from(RUN_FIELDS[2:6]), max_size=2, unique=True)):
        kwargs[name] = data.draw(st.one_of(odd, st.integers(1, 3)), label=name)
    out = tmp_path / f"run{data.draw(st.integers(0, 10**9))}.csv"
    study = check_contract(
        RUN_FIELDS, lambda: Study("z", "pid", ("step",), grid={"omega": omegas}, t_end=0.1)
    )
    if study is None:
        assert len({float(v) for v in omegas}) < len(omegas)  # refused only for a duplicate
        return
    assert len({float(v) for v in omegas}) == len(omegas)
    frame = check_contract(RUN_FIELDS, lambda: run_study(study, out, **kwargs, notify=_quiet))
    if frame is not None:
        assert len(frame) == len(omegas) and frame["key"].is_unique
