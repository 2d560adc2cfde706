"""The robust preset (admc.ROBUST_TUNING, ROBUST_ADMC) keeps its promise: >= 45° and >= 6 dB
at the command and at the sensor break, with the filter in the loop, at every declared noise
from 5 mm to 2 cm and in both modes of the ADMC; the default does not (the reason it exists).

The margins come from the fast path, which tests/test_margins_fast.py checks against the
python-control interconnection."""

from __future__ import annotations

import math

import pytest

from admc import ROBUST_ADMC, ROBUST_TUNING, admc_loop, dmc_loop
from admc.models.linear import cascade_margins


def _worst(m) -> tuple[float, float]:
    pm = min(m.outer.phase_margin, m.sensor.phase_margin)
    gm = min(
        m.outer.gain_margin_db,
        -m.outer.lower_gain_margin_db,
        m.sensor.gain_margin_db,
        -m.sensor.lower_gain_margin_db,
    )
    return pm, gm


@pytest.mark.parametrize("sigma_y", [0.005, 0.01, 0.02])
def test_robust_tuning_meets_45_degrees_and_6_db_at_both_breaks(sigma_y: float) -> None:
    dmc = cascade_margins(dmc_loop(sigma_y=sigma_y, **ROBUST_TUNING))
    pm, gm = _worst(dmc)
    assert pm >= 45.0 and gm >= 6.0, (pm, gm)
    assert dmc.spectral_radius < 1.0
    admc = admc_loop(sigma_y=sigma_y, **ROBUST_ADMC)
    assert admc.adaptation.quiet(sigma_y)  # no feed-forward, no fast gain at any noise
    for mode in (False, True):
        m = cascade_margins(admc, feed_forward=mode)
        assert _worst(m) == pytest.approx((pm, gm), abs=1e-9)  # every mode: the same loop


def test_the_default_filtered_cascade_does_not_meet_it_at_the_sensor() -> None:
    """What the preset buys: the default filtered DMC has 25.6° at the sensor break."""
    m = cascade_margins(dmc_loop(sigma_y=0.02, alpha=0.7))
    assert m.sensor.phase_margin < 45.0
    assert math.isfinite(m.sensor.phase_margin)
