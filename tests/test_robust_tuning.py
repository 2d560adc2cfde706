"""The robust preset (admc.ROBUST_TUNING, ROBUST_ADMC) keeps its promise: >= 45° and >= 6 dB
at the command and at the sensor break, with the filter in the loop, at every declared noise
from 5 mm to 2 cm and in both modes of the ADMC; the default does not (the reason it exists).
ROBUST_ADMC's refresh scales the PID's derivative filter with its gains, which removed its
sustained oscillations at 2 cm (docs/adaptive.md, "The robust tuning").

The margins come from the fast path, which tests/test_margins_fast.py checks against the
python-control interconnection."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from admc import ROBUST_ADMC, ROBUST_TUNING, SCENARIOS, Quadrotor, admc_loop, dmc_loop, simulate
from admc.models.linear import cascade_margins
from admc.models.pid import altitude_pid
from admc.sim.presets import ROBUST_TUNING_FIRST


def _worst(m) -> tuple[float, float]:
    pm = min(m.outer.phase_margin, m.sensor.phase_margin)
    gm = min(
        m.outer.gain_margin_db,
        -m.outer.lower_gain_margin_db,
        m.sensor.gain_margin_db,
        -m.sensor.lower_gain_margin_db,
    )
    return pm, gm


def test_the_worst_margins_are_the_written_out_minima() -> None:
    """``CascadeMargins.worst_phase_margin`` / ``worst_gain_margin_db`` against :func:`_worst`."""
    for loop in (dmc_loop(sigma_y=0.02, **ROBUST_TUNING), dmc_loop(sigma_y=0.02), dmc_loop()):
        m = cascade_margins(loop)
        assert (m.worst_phase_margin, m.worst_gain_margin_db) == _worst(m)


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


#: The robust presets before the oscillations were removed (docs/adaptive.md, "The robust
#: tuning"): N = 27, and the ADMC's refresh scaling the derivative's noise gain with the mass.
OLD_TUNING: dict[str, Any] = ROBUST_TUNING_FIRST
OLD_ADMC: dict[str, Any] = {**OLD_TUNING, "quiet_sigma": 0.0, "noise": "declared"}


def _oscillates(trace: Any, sigma: float) -> bool:
    """The benchmark's criterion by hand: the tracking error's std over the last 8 s above
    3σ + 1 cm."""
    last = trace.t >= trace.t[-1] - 8.0
    return bool(np.std(trace.altitude[last] - trace.setpoint[last]) > 3.0 * sigma + 0.01)


@pytest.mark.parametrize(
    ("variant", "case", "seed"),
    [
        ("dmc", "payload80", 17),
        ("admc", "payload80", 25),
        ("admc", "payload50", 10),
        ("admc", "thrust_loss40", 5),
    ],
)
def test_the_seeds_that_oscillated_at_2_cm_no_longer_do(variant: str, case: str, seed: int) -> None:
    """Seeds of the benchmark on which the old presets oscillated at 2 cm (the criterion by
    hand, the Python engine; the benchmark flies C) do not with the new ones."""
    scenario = SCENARIOS[case].with_(noise_std=0.02)

    def fly(options: dict[str, Any]) -> tuple[Any, Any]:
        build = dmc_loop if variant == "dmc" else admc_loop
        ctl = build(solver="daqp", sigma_y=0.02, **options)
        return ctl, simulate(Quadrotor(), ctl, scenario, seed=seed)

    old_ctl, old = fly(OLD_TUNING if variant == "dmc" else OLD_ADMC)
    ctl, new = fly(ROBUST_TUNING if variant == "dmc" else ROBUST_ADMC)
    assert _oscillates(old, 0.02)
    assert not _oscillates(new, 0.02)
    if variant == "admc":  # the refresh scaled T_f with the gains; the old one did not
        assert ctl.adaptation.n_refresh > 0 and old_ctl.adaptation.n_refresh > 0
        assert ctl.inner.filter_scale == ctl.inner.gain_scale > 1.4
        assert old_ctl.inner.filter_scale == 1.0


def test_the_filter_scale_keeps_the_derivatives_noise_gain() -> None:
    """``set_filter_scale(s)`` with ``set_gain_scale(s)``: the first derivative sample after a
    measurement step δ is backward Euler's :math:`-s k_d δ / (s T_f + Δt)`, whose limit
    :math:`k_d/T_f` as Δt → 0 does not depend on s; ``reset`` restores the nominal filter."""
    pid = altitude_pid(**ROBUST_TUNING["pid_tuning"])
    g = pid.gains
    pid.set_gain_scale(1.8)
    pid.set_filter_scale(1.8)
    pid.step(0.0, 0.0)
    pid.step(0.01, 0.0)
    assert pid.derivative == pytest.approx(-1.8 * g.kd * 0.01 / (1.8 * g.tf + g.dt), rel=1e-12)
    pid.reset()
    assert (pid.gain_scale, pid.filter_scale) == (1.0, 1.0)
    pid.step(0.0, 0.0)
    pid.step(0.01, 0.0)
    assert pid.derivative == pytest.approx(-g.kd * 0.01 / (g.tf + g.dt), rel=1e-12)
    pid.set_filter_scale(math.nan)  # ignored, as set_gain_scale ignores it
    assert pid.filter_scale == 1.0
