"""The report's summary (admc/apps/report/summary.py): the findings come from the numbers they
quote, the benchmark headline from the CSV it names (a synthetic one here, medians known by
hand), the paper's claims apart from the targets."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from admc.apps.bench.cases import FIELDS
from admc.apps.report import benchmark, summary
from admc.apps.report.common import verdict
from admc.apps.report.rules import FAILS, HOLDS, PARTLY


def _write_bench(path: Path, ratios: dict[tuple[str, float], float]) -> None:
    """One seed per (case, noise): DMC0's and DMC+filter's IAE 1.0 and 2.0, the ADMC's the
    given ratio to DMC0."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for (case, noise), ratio in ratios.items():
            for name, iae in (("DMC0", 1.0), ("DMC+filter", 2.0), ("ADMC", ratio)):
                row = dict.fromkeys(FIELDS, "0")
                row |= {"case": case, "group": "plant change", "noise": str(noise)}
                row |= {"seed": "0", "controller": name, "iae": str(iae), "status": "ok"}
                w.writerow(row)


def test_benchmark_headline_medians_and_ranges(tmp_path: Path) -> None:
    path = tmp_path / "bench.csv"
    _write_bench(
        path,
        {
            ("payload", 0.0): 0.3,
            ("gust", 0.0): 0.7,
            ("thrust_loss", 0.0): 0.4,
            ("payload", 0.02): 0.6,
            ("gust", 0.02): 0.5,
            ("thrust_loss", 0.02): 0.9,
        },
    )
    head = summary.benchmark_headline(path)
    assert head is not None
    assert head["cases"] == ["gust", "payload", "thrust_loss"]
    assert head["vs_dmc0"]["0"] == pytest.approx({"median": 0.4, "min": 0.3, "max": 0.7})
    assert head["vs_dmc0"]["0.02"] == pytest.approx({"median": 0.6, "min": 0.5, "max": 0.9})
    # against the filtered DMC (IAE 2.0): half the ratio to DMC0
    assert head["vs_filtered"]["0"]["median"] == pytest.approx(0.2)
    text = " ".join(summary.findings({}, head))
    assert "0.40 (0.30-0.70) of DMC₀'s at 0 cm" in text
    assert "0.60 (0.50-0.90) of DMC₀'s at 2 cm" in text
    assert "href='#adaptive-benchmark'" in text  # every case: the benchmark section
    assert summary.benchmark_headline(None) is None


def test_the_committed_benchmark_is_found_and_read() -> None:
    path = summary.benchmark_path()
    assert path is not None and path.name == "adaptive_benchmark.csv"
    head = summary.benchmark_headline(path)
    assert head is not None and set(head["vs_dmc0"]) == {"0", "0.01", "0.02"}
    assert len(head["cases"]) == 7  # the benchmark's plant changes (docs/adaptive.md)
    # the report reads the file once: the headline from the section's summary is the same
    bench = benchmark.read(path)
    assert bench is not None and summary.headline(bench.table) == head


def test_the_paper_configuration_finding_quotes_the_margins_table() -> None:
    metrics = {
        "margins": [
            {"controller": "DMC", "spectral_radius": 0.986, "outer_pm_deg": 79.6},
            {"controller": "DMC-paper (eqs 6-7, p = c = 5)", "spectral_radius": 1.0486}
            | {"outer_pm_deg": -22.69},
        ]
    }
    first = summary.findings(metrics, None)[0]
    assert "is unstable" in first and "1.049 (≥ 1" in first and "-22.7°" in first
    metrics["margins"][1] |= {"spectral_radius": 0.97, "outer_pm_deg": 30.0}
    stable = summary.findings(metrics, None)[0]
    assert "is stable" in stable and "0.970 (< 1" in stable
    # without a margins table the finding says so instead of inventing numbers
    assert "not computed" in summary.findings({}, None)[0]


def test_the_equal_finding_names_the_runs_within_5_mm() -> None:
    metrics = {
        "admc_minus_dmc": {"ramp": 0.0375, "disturbance": 0.036},
        "admc_minus_dmc_sampling": {"step dt=0.0001": 0.0034, "step dt=0.1": 0.5},
    }
    text = summary.findings(metrics, None)[1]
    assert "step at dt = 0.0001 s (max |Δh| 3.4 mm)" in text
    assert "ramp" not in text.split("Elsewhere")[0]
    assert "3.6-50.0 cm" in text


def test_claims_and_targets_are_separate_tables() -> None:
    verdicts = {
        "ramp": verdict("Fig. 7", "paper says", "m", HOLDS),
        "payload": verdict("not in the paper", "Issue target: x", "m", PARTLY, kind="target"),
        "sampling": verdict("§4", "paper says", "m", FAILS),
    }
    html = "".join(summary.section(verdicts, {}, None, "a machine", ((1, 2, 3), (4, 5, 6))))
    claims, targets = html.split("Targets and questions beyond the paper")
    assert "Issue target" not in claims and "Issue target" in targets
    assert "#case-ramp" in claims and "#sampling" in claims
    assert "v-holds" in claims and "v-fails" in claims and "v-partly" in targets
    assert "1.00, 2.00, 3.00 at the start" in html and "4.00, 5.00, 6.00 at its end" in html
    assert "a machine" in html
