"""``admc paper``'s adaptive benchmark stage (admc/apps/paper/benchmark.py): the rows it writes
are the runner's, resumed; its headline's ratios are recomputed here from the written CSV with
pandas, per seed, not read back from the summary code."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from admc.apps.bench.cases import CONTROLLERS, NOISE_LEVELS
from admc.apps.paper.benchmark import HEADLINE_CONTROLLERS, adaptive_benchmark, headline


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    path = tmp_path_factory.mktemp("bench") / "adaptive_benchmark.csv"
    rows = adaptive_benchmark(path, 2, workers=2, cases=["disturbance"])
    return path, rows


def test_every_controller_noise_and_seed_is_written(written: tuple[Path, list[dict]]) -> None:
    path, rows = written
    df = pd.read_csv(path)
    assert set(df.controller) == set(CONTROLLERS)
    assert sorted(df.noise.unique()) == sorted(NOISE_LEVELS)
    # noise free the case is deterministic: one seed; with noise two
    per = df.groupby(["noise", "controller"]).seed.nunique()
    assert (per.loc[0.0] == 1).all() and (per.drop(0.0, level="noise") == 2).all()
    assert (df.status == "ok").all()
    assert len(rows) == len(df)


def test_a_second_call_resumes_and_runs_nothing(written: tuple[Path, list[dict]]) -> None:
    path, rows = written
    before = path.read_bytes()
    calls = []
    again = adaptive_benchmark(
        path, 2, cases=["disturbance"], progress=lambda i, n: calls.append(i)
    )
    assert calls == [] and path.read_bytes() == before and len(again) == len(rows)


def test_the_headline_ratios_are_the_csvs_paired_per_seed(
    written: tuple[Path, list[dict]],
) -> None:
    path, rows = written
    df = pd.read_csv(path)
    table = headline(rows)
    assert set(table.controller) == set(HEADLINE_CONTROLLERS)
    iae = df.pivot_table(index=["noise", "seed"], columns="controller", values="iae")
    for noise in NOISE_LEVELS:
        at = iae.loc[noise]
        for name in HEADLINE_CONTROLLERS:
            row = table[(table.noise == noise) & (table.controller == name)].iloc[0]
            ratio = at[name] / at["DMC0"]
            assert row.vs_dmc0 == pytest.approx(ratio.median(), rel=1e-12)
            assert row.vs_dmc0_worst == pytest.approx(ratio.max(), rel=1e-12)
            filt = at[name] / at["DMC+filter"]
            assert row.vs_filtered == pytest.approx(filt.median(), rel=1e-12)


def test_the_paper_stage_writes_the_tables_and_prints_the_headline(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from admc.apps.cli import paper as cli_paper
    from admc.apps.paper import benchmark

    real = benchmark.adaptive_benchmark
    monkeypatch.setattr(  # one case keeps it short; the stage is what is tested
        benchmark,
        "adaptive_benchmark",
        lambda path, seeds, **kw: real(path, seeds, cases=["disturbance"], **kw),
    )
    stages: list[int] = []
    cli_paper._benchmark(1, tmp_path, lambda i, name: stages.append(i))
    assert stages == [8]
    assert (tmp_path / "adaptive_benchmark.csv").exists()
    md = (tmp_path / "adaptive_benchmark.md").read_text()
    assert "### plant change" in md and "| disturbance | 1 | ADMC |" in md
    out = capsys.readouterr().out
    assert "## The adaptive benchmark (1 seeds" in out
    assert all(name in out for name in HEADLINE_CONTROLLERS)


def test_a_row_cut_short_is_dropped_and_run_again(
    written: tuple[Path, list[dict]], tmp_path: Path
) -> None:
    """A run killed while writing its row leaves a last line without its newline: the resume
    cuts it and runs that row again, so the file ends as the complete one did."""
    path, rows = written
    cut = tmp_path / "cut.csv"
    whole = path.read_bytes()
    cut.write_bytes(whole[: whole.rstrip(b"\n").rfind(b"\n") + 1] + b"hover,no change,0,0")
    again = adaptive_benchmark(cut, 2, workers=1, cases=["disturbance"])
    lines = cut.read_bytes().splitlines()
    assert len(again) == len(rows) and len(lines) == len(whole.splitlines())
    assert all(line.count(b",") == lines[0].count(b",") for line in lines)


def test_a_file_of_another_kind_is_refused_before_any_run(tmp_path: Path) -> None:
    import subprocess
    import sys

    from admc.exceptions import ProblemError

    foreign = tmp_path / "foreign.csv"
    foreign.write_text("a,b,c\n1,2,3\n")
    calls: list[int] = []
    with pytest.raises(ProblemError, match=r"^csv: .*foreign.csv is not a result file"):
        adaptive_benchmark(foreign, 1, cases=["disturbance"], progress=lambda i, n: calls.append(i))
    assert calls == [] and foreign.read_text() == "a,b,c\n1,2,3\n"
    res = subprocess.run(
        [sys.executable, "-m", "admc", "bench", "cases", "--seeds", "1", "--csv", str(foreign)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith("admc bench: --csv: ")
