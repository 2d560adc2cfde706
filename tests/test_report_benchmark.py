"""The report's adaptive-benchmark section (admc/apps/report/benchmark.py): the table of a
synthetic CSV shows the medians and worst seeds worked out by hand below, the section names
where its numbers come from, says so when the file is absent, and on the committed CSV shows
every plant change and sensor fault with every controller."""

from __future__ import annotations

import csv
import statistics
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from admc.apps.bench.cases import CONTROLLERS, FIELDS
from admc.apps.report import benchmark, summary
from admc.sim.scenarios import PLANT_CHANGE_CASES, SENSOR_FAULT_CASES


def _row(case: str, group: str, noise: float, seed: int, controller: str, **kw: Any) -> dict:
    row = dict.fromkeys(FIELDS, "0")
    row |= {"case": case, "group": group, "noise": str(noise), "seed": str(seed)}
    row |= {"controller": controller, "status": "ok"}
    return row | {k: str(v) for k, v in kw.items()}


def _write(path: Path, rows: list[dict]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    return path


def _synthetic(path: Path) -> Path:
    """By hand:

    - payload, 1 cm, seeds 0-2: DMC0's IAE 1, 2, 4 and the ADMC's 0.5, 1.8, 0.8, so the
      paired ratios are 0.5, 0.9, 0.2: median 0.50, worst 0.90 (the unpaired ratio of the
      medians would be 0.8 / 2 = 0.40). The ADMC's peaks 5, 12, 7 cm: median 7.0, worst 12.0;
      back within 5 cm after 0, 4.0, 1.5 s: median 1.5, worst 4.0; on a limit 0, 30, 10 %:
      median 10.0; oscillating in seeds 1 and 2: 2/3.
    - gust, 1 cm, one seed, written first: shown after payload (PLANT_CHANGE_CASES' order).
    - stuck, noise free, one run: IAE 0.5 against DMC0's 2.0, a ratio of 0.25, shown alone.
    - step (a no-change case): not in the section. One ADMC gust run "diverged".
    """
    rows = [
        _row("gust", "plant change", 0.01, 0, "DMC0", iae=1.0),
        _row("gust", "plant change", 0.01, 0, "ADMC", iae=0.7, status="diverged"),
        _row("step", "no change", 0.0, 0, "DMC0", iae=1.0),
        _row("step", "no change", 0.0, 0, "ADMC", iae=3.0),
    ]
    admc = [
        (0.5, 0.05, 0.0, 0.0, 0),
        (1.8, 0.12, 4.0, 0.3, 1),
        (0.8, 0.07, 1.5, 0.1, 1),
    ]
    for seed, (dmc0, (iae, peak, back, limit, osc)) in enumerate(
        zip((1.0, 2.0, 4.0), admc, strict=True)
    ):
        rows.append(_row("payload", "plant change", 0.01, seed, "DMC0", iae=dmc0, peak=0.2))
        rows.append(
            _row("payload", "plant change", 0.01, seed, "ADMC", iae=iae, peak=peak)
            | {"back_5cm": str(back), "limit_share": str(limit), "oscillating": str(osc)}
        )
    rows.append(_row("stuck", "sensor fault", 0.0, 0, "DMC0", iae=2.0))
    rows.append(_row("stuck", "sensor fault", 0.0, 0, "ADMC", iae=0.5, peak=0.031))
    return _write(path, rows)


class _Tables(HTMLParser):
    """Each table's head cells and body rows (cell texts), the case heading rows apart:
    ``tables[i] = (head, {case: {controller: cells}})``."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[tuple[list[str], dict[str, dict[str, list[str]]]]] = []
        self._cell: list[str] | None = None
        self._row: list[str] = []
        self._in_head = False
        self._case = ""

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "table":
            self.tables.append(([], {}))
        elif tag == "thead":
            self._in_head = True
        elif tag == "tbody":
            self._in_head = False
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = []

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag: str) -> None:
        head, body = self.tables[-1] if self.tables else ([], {})
        if tag in ("td", "th") and self._cell is not None:
            text = "".join(self._cell).strip()
            self._cell = None
            if self._in_head:
                head.append(text)
            elif tag == "th":  # a case's heading row
                self._case = text
                body[text] = {}
            else:
                self._row.append(text)
        elif tag == "tr" and not self._in_head and self._row:
            body[self._case][self._row[0]] = self._row[1:]


def _tables(parts: list[str]) -> _Tables:
    p = _Tables()
    p.feed("".join(parts))
    return p


def test_the_table_shows_the_medians_and_worst_seeds_worked_by_hand(tmp_path: Path) -> None:
    bench = benchmark.read(_synthetic(tmp_path / "bench.csv"))
    assert bench is not None
    assert (bench.runs, bench.seeds, bench.not_ok) == (12, (0, 1, 2), 1)
    parts = benchmark.section(bench)
    text = "".join(parts)
    plant, fault = _tables(parts).tables
    head, rows = plant
    assert head[:2] == ["controller", "noise 1 cm"]  # only the noise level in the file
    assert head[2:] == list(benchmark.HEADS)
    assert list(rows) == ["payload", "gust"]  # PLANT_CHANGE_CASES' order, not the file's
    assert rows["payload"]["ADMC"] == ["0.50 (0.90)", "7.0 (12.0)", "1.5 (4.0)", "10.0", "2/3"]
    assert rows["payload"]["DMC0"][0] == "1.00 (1.00)"
    assert rows["payload"]["DMC0"][1] == "20.0 (20.0)"
    assert rows["gust"]["ADMC"][0] == "0.70"  # a single run: its value alone
    head, rows = fault
    assert head[1] == "noise 0 cm"
    assert rows["stuck"]["ADMC"] == ["0.25", "3.1", "0.0", "0.0", "0/1"]
    assert set(rows) == {"stuck"}  # the no-change case (step) is not shown
    # where the numbers come from, and that the report does not recompute them
    assert "Not recomputed by this report" in text
    assert "<code>bench.csv</code>: 12 runs" in text and "seeds 0-2;" in text
    assert "1 of them not <code>ok</code>" in text
    assert "docs/adaptive_benchmark.md" in text


def test_metrics_keep_the_rows_shown(tmp_path: Path) -> None:
    bench = benchmark.read(_synthetic(tmp_path / "bench.csv"))
    m = benchmark.metrics(bench)
    assert m is not None
    assert (m["source"], m["runs"], m["seeds"], m["not_ok"]) == ("bench.csv", 12, [0, 1, 2], 1)
    assert {r["group"] for r in m["rows"]} == {"plant change", "sensor fault"}
    row = next(r for r in m["rows"] if (r["case"], r["controller"]) == ("payload", "ADMC"))
    assert row["vs_dmc0"] == pytest.approx(0.5) and row["vs_dmc0_worst"] == pytest.approx(0.9)
    assert row["oscillating"] == 2 and row["runs"] == 3


def test_a_group_without_rows_says_so(tmp_path: Path) -> None:
    path = _write(
        tmp_path / "only_plant.csv",
        [
            _row("payload", "plant change", 0.0, 0, "DMC0", iae=1.0),
            _row("payload", "plant change", 0.0, 0, "ADMC", iae=0.5),
        ],
    )
    text = "".join(benchmark.section(benchmark.read(path)))
    assert "No sensor fault rows in only_plant.csv" in text
    assert "every run ok" in text and "seeds 0;" in text


def test_without_the_file_the_section_says_so() -> None:
    assert benchmark.read(None) is None
    assert benchmark.metrics(None) is None
    parts = benchmark.section(None)
    text = "".join(parts)
    assert f"id='{benchmark.ANCHOR}'" in text
    assert "was not found" in text and "no benchmark table" in text
    assert "<table" not in text


def test_the_committed_csv_every_case_and_controller() -> None:
    path = summary.benchmark_path()
    assert path is not None
    bench = benchmark.read(path)
    assert bench is not None and bench.source == "studies/results/adaptive_benchmark.csv"
    with open(path, newline="") as f:
        raw = list(csv.DictReader(f))
    assert bench.runs == len(raw)
    plant, fault = _tables(benchmark.section(bench)).tables
    for (head, rows), cases in ((plant, PLANT_CHANGE_CASES), (fault, SENSOR_FAULT_CASES)):
        assert head[1:4] == ["noise 0 cm", "noise 1 cm", "noise 2 cm"]
        assert list(rows) == list(cases)
        for case in cases:
            assert list(rows[case]) == list(CONTROLLERS)
    # one cell recomputed from the raw rows with the standard library: the ADMC on payload
    # +30 % at 2 cm, its IAE over DMC0's paired per seed
    iae = {
        (r["seed"], r["controller"]): float(r["iae"])
        for r in raw
        if r["case"] == "payload" and float(r["noise"]) == 0.02
    }
    seeds = {s for s, c in iae if c == "ADMC"}
    ratios = [iae[(s, "ADMC")] / iae[(s, "DMC0")] for s in seeds]
    expected = f"{statistics.median(ratios):.2f} ({max(ratios):.2f})"
    noise_2cm = 2 * len(benchmark.HEADS)  # the third column group
    assert plant[1]["payload"]["ADMC"][noise_2cm] == expected


def _judged(tmp_path: Path, ratios: dict[tuple[str, float], list[float]]) -> dict:
    """DMC0's IAE 1.0 per seed, the ADMC's the given ratios: the medians known by hand."""
    rows = []
    for (case, noise), per_seed in ratios.items():
        for seed, ratio in enumerate(per_seed):
            rows.append(_row(case, "plant change", noise, seed, "DMC0", iae=1.0))
            rows.append(_row(case, "plant change", noise, seed, "ADMC", iae=ratio))
    verdict = benchmark.judge(benchmark.read(_write(tmp_path / "b.csv", rows)))
    assert verdict is not None
    return verdict


def test_the_benchmark_target_is_judged_per_case_and_noise(tmp_path: Path) -> None:
    every = {(c, n): [0.4, 0.3, 0.5] for c in PLANT_CHANGE_CASES for n in (0.0, 0.01, 0.02)}
    held = _judged(tmp_path, every)
    assert held["level"] == "holds" and held["kind"] == "target"
    assert "1 cm: 7 of 7 cases (0.40-0.40)" in held["measured"]
    # payload at 1 cm: median of 0.3, 0.6, 0.7 is 0.6 > 0.5 (the mean, 0.53, would be too)
    partly = _judged(tmp_path, every | {("payload", 0.01): [0.3, 0.6, 0.7]})
    assert partly["level"] == "partly" and partly["verdict"] == "partly: not at 1 cm"
    assert "1 cm: 6 of 7 cases (0.40-0.60)" in partly["measured"]
    failed = _judged(tmp_path, {k: [0.7, 0.6, 0.9] for k in every})
    assert failed["level"] == "does not hold"
    # a noise level or a case missing from the file is a miss, named, not a pass
    no_1cm = {k: v for k, v in every.items() if k[1] != 0.01 and k != ("gust", 0.02)}
    missing = _judged(tmp_path, no_1cm)
    assert missing["level"] == "partly"
    assert "1 cm: 0 of 7 cases" in missing["measured"]
    assert "2 cm: 6 of 7 cases (0.40-0.40), not in the file: gust" in missing["measured"]
    assert benchmark.judge(None) is None
