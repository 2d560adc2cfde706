"""A study's identity in every row (issue 18): a file of two studies or two generations is
never pooled silently; ``load`` and ``admc study report`` keep one and say what they set
aside. The expected row counts are worked out by hand from each study's declaration."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import admc
from admc.apps.cli import main
from admc.apps.study import Study, load, run_study


def _pid(name: str, omegas: tuple[float, ...], t_end: float = 0.5) -> Study:
    """omega values x 1 scenario x 2 replicates."""
    return Study(name, "pid", ("step",), grid={"omega": omegas}, replicates=2, t_end=t_end)


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One CSV holding ``small`` (2 x 2 = 4 runs), then ``long`` (3 x 2 = 6 runs)."""
    path = tmp_path_factory.mktemp("mixed") / "both.csv"
    run_study(_pid("small", (2.0, 3.0)), path, workers=1)
    run_study(_pid("long", (2.0, 3.0, 4.0)), path, workers=1)
    return path


def test_every_row_carries_its_study_and_definition(mixed: Path) -> None:
    raw = pd.read_csv(mixed, dtype={"definition": str})
    assert len(raw) == 10  # same settings, other studies: nothing skipped as done
    by = raw.groupby("study")["definition"].unique()
    assert list(by["small"]) == [_pid("small", (2.0,)).definition]  # the grid's values aside
    assert list(by["long"]) == [_pid("long", (9.0,)).definition]
    assert len(by["small"][0]) == 12 and int(by["small"][0], 16) >= 0


def test_a_file_of_two_studies_is_never_pooled_silently(mixed: Path) -> None:
    notes: list[str] = []
    last = load(mixed, notify=notes.append)
    assert len(last) == 6 and set(last["study"]) == {"long"}  # the last row's study
    assert len(notes) == 1 and "set aside 4 rows of other studies: small (4 rows)" in notes[0]
    assert last.attrs["set_aside"] == notes
    notes.clear()
    small = load(mixed, study="small", notify=notes.append)
    assert len(small) == 4 and set(small["study"]) == {"small"}
    assert "set aside 6 rows of other studies: long (6 rows)" in notes[0]
    notes.clear()
    assert len(load(mixed, all_studies=True, notify=notes.append)) == 10 and notes == []
    with pytest.raises(admc.ProblemError, match=r"^study: no rows of 'nope' .*small \(4 rows\)"):
        load(mixed, study="nope", notify=notes.append)
    with pytest.warns(admc.apps.study.StudyFileWarning, match="set aside 4 rows"):
        load(mixed)


def test_study_report_keeps_one_study_and_says_so(mixed: Path, tmp_path: Path, capsys) -> None:
    capsys.readouterr()
    assert main(["study", "report", str(mixed), "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "set aside 4 rows of other studies: small (4 rows)" in err[0]
    text = (tmp_path / "r" / "summary.md").read_text()
    assert text.startswith("# Study long\n") and "\n6 runs: ok 6" in text
    assert (
        main(["study", "report", str(mixed), "--out", str(tmp_path / "s"), "--name", "small"]) == 0
    )
    text = (tmp_path / "s" / "summary.md").read_text()
    assert text.startswith("# Study small\n") and "\n4 runs: ok 4" in text
    argv = ["study", "report", str(mixed), "--out", str(tmp_path / "a"), "--all-studies"]
    assert main(argv) == 0
    assert "\n10 runs: ok 10" in (tmp_path / "a" / "summary.md").read_text()
    capsys.readouterr()
    argv = ["study", "report", str(mixed), "--out", str(tmp_path / "n"), "--name", "nope"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("admc study: study: no rows of 'nope'")


def test_an_edited_definition_is_a_new_generation(tmp_path: Path, capsys) -> None:
    """t_end edited from 0.5 to 0.6: the resume runs all 4 again; a reader keeps the 4 new
    rows and says it set 4 aside; both on request, or the old ones by their hash."""
    path = tmp_path / "g.csv"
    old, new = _pid("g", (2.0, 3.0), t_end=0.5), _pid("g", (2.0, 3.0), t_end=0.6)
    assert old.definition != new.definition
    run_study(old, path, workers=1)
    run_study(new, path, workers=1)
    assert len(pd.read_csv(path)) == 8
    notes: list[str] = []
    kept = load(path, notify=notes.append)
    assert len(kept) == 4 and set(kept["t_end"]) == {0.6}
    assert len(notes) == 1 and "set aside 4 rows of other generations" in notes[0]
    assert f"{old.definition} (4 rows)" in notes[0]
    assert len(load(path, all_generations=True, notify=notes.append)) == 8
    back = load(path, generation=old.definition[:6], notify=notes.append)
    assert len(back) == 4 and set(back["t_end"]) == {0.5}
    with pytest.raises(admc.ProblemError, match=r"^generation: no rows of definition 'ffff'"):
        load(path, generation="ffff")
    capsys.readouterr()
    argv = ["study", "report", str(path), "--out", str(tmp_path / "r")]
    assert main(argv) == 0 and "other generations" in capsys.readouterr().err
    assert "\n4 runs: ok 4" in (tmp_path / "r" / "summary.md").read_text()
    assert main([*argv, "--all-generations"]) == 0
    assert "\n8 runs: ok 8" in (tmp_path / "r" / "summary.md").read_text()


def test_adding_a_grid_value_keeps_the_generation(tmp_path: Path) -> None:
    """omega [2, 3] then [2, 3, 4]: only the 2 new runs are done, and all 6 rows are one
    generation (nothing set aside)."""
    path = tmp_path / "a.csv"
    run_study(_pid("a", (2.0, 3.0)), path, workers=1)
    frame = run_study(_pid("a", (2.0, 3.0, 4.0)), path, workers=1)
    assert len(frame) == 6 and len(pd.read_csv(path)) == 6
    notes: list[str] = []
    assert len(load(path, notify=notes.append)) == 6 and notes == []


def test_numpy_integers_are_integers_here() -> None:
    """docs/api.md: numpy integers count as integers; the same study from plain ints has the
    same runs (keys) and definition."""
    plain = Study("n", "pid", ("step",), grid={"omega": (2, 3)}, seed=1, replicates=2)
    numpy = Study(
        "n",
        "pid",
        ("step",),
        grid={"omega": (np.int64(2), np.int32(3))},
        seed=np.int64(1),
        replicates=np.int64(2),
    )
    assert numpy.definition == plain.definition
    assert [r.key for r in numpy.runs()] == [r.key for r in plain.runs()]


@pytest.mark.parametrize(
    "values, same",
    [((1, 1.0), "1 and 1.0"), ((0.5, 2, 0.5), "0.5 and 0.5"), ((0.0, -0.0), "0.0 and -0.0")],
)
def test_grid_values_equal_as_numbers_are_refused(values: tuple, same: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^grid\.r: {same} are the same value"):
        Study("d", "dmc", ("step",), grid={"r": values})
    Study("d", "dmc", ("step",), grid={"flag": (True, 1)})  # a bool is not the number 1
