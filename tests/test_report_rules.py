"""The report's verdict rules (admc/apps/report/rules.py, docs/report.md "Verdict rules") on
synthetic numbers whose answer is known by hand, and each section's judge on a synthetic table:
the verdict follows the numbers its table shows, whatever the wording."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from admc import ProblemError
from admc.apps.report import rules
from admc.apps.report.common import verdict
from admc.apps.report.rules import FAILS, HOLDS, PARTLY

INF = math.inf
NAN = math.nan


@pytest.mark.parametrize(
    ("checks", "level"),
    [
        ([True, True], HOLDS),
        ([True, False], PARTLY),
        ([False, True, True], PARTLY),
        ([False, False], FAILS),
        ([], FAILS),  # no evidence is not a pass
    ],
)
def test_all_of(checks: list[bool], level: str) -> None:
    assert rules.all_of(checks) == level


@pytest.mark.parametrize(
    ("a", "b", "level"),
    [
        (0.5, 1.0, HOLDS),
        (0.9, 1.0, HOLDS),  # exactly 10 % lower
        (0.95, 1.0, PARTLY),
        (1.0, 1.0, FAILS),  # a tie is not "lower"
        (2.0, 1.0, FAILS),
        (1.0, NAN, HOLDS),  # b never measured (e.g. never back): a finite a is lower
        (NAN, 1.0, FAILS),
    ],
)
def test_lower(a: float, b: float, level: str) -> None:
    assert rules.lower(a, b) == level


@given(
    st.floats(0.001, 1e3),
    st.floats(0.001, 1e3),
)
def test_lower_is_antisymmetric(a: float, b: float) -> None:
    # a and b cannot both be lower than the other; swapping a "holds" gives "does not hold"
    forward, backward = rules.lower(a, b), rules.lower(b, a)
    assert not (forward != FAILS and backward != FAILS)
    if forward == HOLDS:
        assert backward == FAILS


@pytest.mark.parametrize(
    ("times", "level"),
    [
        ([1.0, 2.0, 3.0], HOLDS),
        ([1.0, 3.0, 2.0], PARTLY),  # ADMC < DMC, but DMC slower than PID
        ([3.0, 2.0, 1.0], FAILS),
        ([1.0, 1.01, 3.0], PARTLY),  # within the tie: not faster
        ([1.0, 2.0, INF], HOLDS),  # PID never back while the force acts
        ([INF, INF, INF], FAILS),  # none back: nobody is faster
        ([NAN, 2.0, 3.0], PARTLY),  # NaN counts as never
    ],
)
def test_faster_chain(times: list[float], level: str) -> None:
    assert rules.faster_chain(times, tie=0.025) == level


@pytest.mark.parametrize(
    ("ratio", "level"),
    [(0.3, HOLDS), (0.5, HOLDS), (0.7, PARTLY), (1.0, FAILS), (1.4, FAILS), (NAN, FAILS)],
)
def test_ratio_target(ratio: float, level: str) -> None:
    assert rules.ratio_target(ratio, 0.5) == level


@pytest.mark.parametrize(
    ("fast", "slow", "level"),
    [
        ((1.0, 2.0, 3.0), (2.0, 4.0, 5.0), HOLDS),
        ((1.0, 2.0, INF), (2.0, 4.0, INF), PARTLY),  # b1 never stays (the 29 % case)
        ((1.0, 2.0, 3.0), (0.5, 4.0, 5.0), PARTLY),  # a1 converges faster with the small P(0)
        ((INF, INF, INF), (INF, INF, INF), FAILS),
    ],
)
def test_converges_slower(fast: tuple, slow: tuple, level: str) -> None:
    names = ("a1", "a2", "b1")
    assert (
        rules.converges_slower(
            dict(zip(names, fast, strict=True)), dict(zip(names, slow, strict=True))
        )
        == level
    )


@pytest.mark.parametrize(
    ("swing", "fails"), [(0.0, False), (0.099, False), (0.1, False), (0.5, True), (NAN, True)]
)
def test_loop_fails(swing: float, fails: bool) -> None:
    assert rules.loop_fails(swing, step=1.0) is fails


@pytest.mark.parametrize(
    ("rho", "pm", "gm", "level"),
    [
        (0.98, 60.0, 10.0, HOLDS),
        (0.98, 30.0, 10.0, PARTLY),
        (0.98, 60.0, 3.0, PARTLY),
        (1.05, -22.7, 3.0, FAILS),  # the paper's configuration (issue 17)
        (0.98, -5.0, 3.0, FAILS),
        (NAN, 60.0, 10.0, FAILS),
    ],
)
def test_stable_with_margins(rho: float, pm: float, gm: float, level: str) -> None:
    assert rules.stable_with_margins(rho, pm, gm) == level


def test_a_verdict_has_one_of_three_levels_and_a_kind() -> None:
    v = verdict("Fig. 1", "claim", "measured", PARTLY, "the altitude, not the thrust")
    assert v["level"] == PARTLY and v["kind"] == "paper"
    assert v["verdict"].startswith("partly")
    with pytest.raises(ProblemError, match="level"):
        verdict("Fig. 1", "c", "m", "holds for the altitude")  # free wording is no level
    with pytest.raises(ProblemError, match="kind"):
        verdict("Fig. 1", "c", "m", HOLDS, kind="issue")


def test_the_colour_follows_the_level_not_the_words() -> None:
    from admc.apps.report.html import verdict_box

    box = verdict_box(verdict("F", "c", "m", PARTLY, "holds for the altitude"))
    assert 'class="v-partly"' in box and "v-holds" not in box
    target = verdict_box(verdict("F", "Issue target: x", "m", HOLDS, kind="target"))
    assert "paper's claim" not in target and "target (not the paper's)" in target


# -- each section's judge on a synthetic table ---------------------------------------------


def _s4(rows: dict[tuple[str, str], dict[str, float]]) -> pd.DataFrame:
    base = {"iae": 1.0, "back_in_band_s": 1.0, "peak_sag": 0.05, "altitude_std_tail": 0.01}
    base |= {"thrust_tv": 10.0, "du_on_limit_share": 0.0}
    out = []
    cases = ("ramp", "sinusoid", "disturbance", "noise", "payload", "payload50")
    for case in (*cases, "thrust_loss", "gust"):
        for name in ("PID", "DMC", "ADMC"):
            out.append({"case": case, "controller": name, **base, **rows.get((case, name), {})})
    return pd.DataFrame(out)


def test_fig9_is_judged_on_the_time_back_while_the_force_acts() -> None:
    from admc.apps.report.cases import judge

    # the case: ADMC slower back than DMC, DMC faster than PID: partly, not "holds"
    v = judge(
        _s4(
            {
                ("disturbance", "ADMC"): {"back_in_band_s": 9.41},
                ("disturbance", "DMC"): {"back_in_band_s": 8.86},
                ("disturbance", "PID"): {"back_in_band_s": INF},
            }
        )
    )["disturbance"]
    assert v["level"] == PARTLY and "8.86 s" in v["measured"] and "9.41 s" in v["measured"]
    v = judge(
        _s4(
            {
                ("disturbance", "ADMC"): {"back_in_band_s": 0.5},
                ("disturbance", "DMC"): {"back_in_band_s": 1.5},
                ("disturbance", "PID"): {"back_in_band_s": 4.0},
            }
        )
    )["disturbance"]
    assert v["level"] == HOLDS


def test_fig10_partial_is_partly() -> None:
    from admc.apps.report.cases import judge

    v = judge(
        _s4(
            {
                ("noise", "PID"): {"altitude_std_tail": 0.02, "thrust_tv": 50.0},
                ("noise", "ADMC"): {"altitude_std_tail": 0.01, "thrust_tv": 80.0},
            }
        )
    )["noise"]
    assert v["level"] == PARTLY and "not the thrust" in v["verdict"]


def test_plant_changes_are_targets_not_claims() -> None:
    from admc.apps.report.cases import judge

    out = judge(_s4({("payload", "ADMC"): {"iae": 0.4}, ("gust", "ADMC"): {"iae": 0.8}}))
    assert out["payload"]["kind"] == "target" and out["payload"]["level"] == HOLDS
    assert out["gust"]["level"] == PARTLY
    assert out["ramp"]["kind"] == "paper"


def test_rls_first_crossing_is_not_convergence() -> None:
    from admc.apps.report.rls import judge

    def row(rho: float, settle: tuple[float, float, float], b1: float) -> dict[str, float]:
        r: dict[str, float] = {"rho": rho, "a1": -1.5, "a1_ref": -1.5, "a2": 0.6}
        r |= {"a2_ref": 0.6, "b1": b1, "b1_ref": 0.01}
        for n, s in zip(("a1", "a2", "b1"), settle, strict=True):
            r[f"settle_{n}_s"] = s
            r[f"first_{n}_s"] = 0.1  # a crossing in the transient: must not decide anything
        return r

    # b1 never stays within 5 % and ends 29 % off: not "holds"
    v = judge([row(1e6, (1.0, 1.0, INF), 0.0129), row(1e4, (2.0, 2.0, INF), 0.0129)])
    assert v["level"] == PARTLY and "29%" in v["measured"] and "never" in v["verdict"]
    v = judge([row(1e6, (1.0, 1.0, 1.0), 0.01), row(1e4, (2.0, 2.0, 2.0), 0.01)])
    assert v["level"] == HOLDS


def test_the_undamped_fine_sampling_loop_is_a_failure() -> None:
    from admc.apps.report.sampling import judge

    def rows(coarse: float, fine: float) -> list[dict[str, float | str]]:
        out: list[dict[str, float | str]] = []
        for dt, swing in ((0.1, coarse), (0.025, 0.001), (1e-4, fine)):
            for name in ("DMC", "ADMC"):
                out.append({"dt": dt, "controller": name, "late_swing": swing})
                out[-1]["max_altitude"] = 2.0 + swing
        return out

    v = judge(rows(0.001, 0.5))  # settles at 0.1 s, swings ±0.5 m at 1e-4 s
    assert v["level"] == PARTLY and "at 1e-4 s it fails" in v["verdict"]
    assert judge(rows(0.5, 0.5))["level"] == HOLDS
    assert judge(rows(0.001, 0.001))["level"] == FAILS


def test_the_closed_form_claim_follows_its_table() -> None:
    from admc.apps.report.qp_vs_closed_form import judge

    def rows(cf_iae: float, cf_os: float) -> list[dict[str, float | str]]:
        return [
            {"solver": "closed-form", "iae": cf_iae, "overshoot": cf_os},
            {"solver": "closed-form-clipped", "iae": 1.0, "overshoot": 5.0},
            {"solver": "daqp", "iae": 1.0, "overshoot": 2.0},
        ]

    assert judge(rows(1.05, 2.5))["level"] == HOLDS
    assert judge(rows(1.5, 2.5))["level"] == PARTLY
    assert judge(rows(1.5, 20.0))["level"] == FAILS


def test_margins_partial_and_the_paper_configuration() -> None:
    from admc.apps.report.stability_margins import PAPER_ROW, TARGET_ROWS, judge

    rows = [
        {"controller": n, "outer_pm_deg": 70.0, "outer_gm_db": 14.0, "sensor_pm_deg": 25.0}
        | {"sensor_gm_db": 7.0, "spectral_radius": 0.986}
        for n in TARGET_ROWS
    ]
    rows.append(
        {"controller": PAPER_ROW, "outer_pm_deg": -22.7, "outer_gm_db": 2.0}
        | {"sensor_pm_deg": -10.0, "sensor_gm_db": 1.0, "spectral_radius": 1.05}
    )
    out = judge(pd.DataFrame(rows))
    assert out["margins"]["level"] == PARTLY  # met at the command, not at the sensor
    assert out["margins"]["kind"] == "target"
    assert out["paper_config"]["level"] == FAILS and "1.050" in out["paper_config"]["measured"]
    assert judge(None) == {}


def test_statistics_rule_per_noise_family() -> None:
    from admc.apps.report.seed_statistics import judge

    def summary(r0: float, r1: float) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "case": ["disturbance"] * 2,
                "controller": ["ADMC"] * 2,
                "noise": [0.0, 0.01],
                "ratio_to_dmc_median": [r0, r1],
                "ratio_to_dmc_worst": [r0, r1],
            }
        )

    assert judge(summary(0.4, 0.8))["level"] == HOLDS
    v = judge(summary(0.4, 1.2))
    assert v["level"] == PARTLY and "1 cm" in v["verdict"]
    assert judge(summary(1.1, 1.2))["level"] == FAILS
    assert judge(summary(1.1, 1.2).assign(case="step")) is None


def test_while_acting_on_a_hand_known_sag() -> None:
    """A triangular sag of 10 cm from the onset (2 s) peaking at 2.4 s and back at 0 by 4 s,
    inside a force window of 2-10 s: back within ±2 cm when the falling edge crosses 2 cm,
    at 2.4 + 0.8 × 1.6 = 3.68 s, i.e. 1.68 s after the onset; peak sag 0.1 m."""
    from admc.apps.report.cases import while_acting

    t = np.arange(0.0, 20.0, 0.025)
    sag = np.interp(t, [0.0, 2.0, 2.4, 4.0, 20.0], [0.0, 0.0, 0.1, 0.0, 0.0])
    back, peak = while_acting(t, 1.0 - sag, np.ones_like(t), (2.0, 10.0), 0.02)
    assert peak == pytest.approx(0.1, abs=1e-12)
    assert back == pytest.approx(1.68, abs=1e-9)
    # an excursion that lasts past the window's end is "not while it acts" (inf), even if it
    # returns later: the old recovery time counted the return after the force was removed
    stuck = np.where((t >= 2.0) & (t < 12.0), 0.05, 0.0)
    back, peak = while_acting(t, 1.0 - stuck, np.ones_like(t), (2.0, 10.0), 0.02)
    assert back == INF and peak == pytest.approx(0.05)
    back, _ = while_acting(t, np.ones_like(t), np.ones_like(t), (2.0, 10.0), 0.02)
    assert back == 0.0
