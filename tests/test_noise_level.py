"""The altimeter's noise measured in the loop (admc.estimation.noise_level) against the sample
standard deviation of the noise that was added (numpy), and the measured-noise schedule of the
physical ADMC against the declared-noise controller flown beside it.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admc import SCENARIOS, ProblemError, Quadrotor, admc_loop, simulate
from admc.adaptive.physical import MIN_SIGMA, QUIET_SIGMA
from admc.estimation.noise_level import MEAN_ABS_PER_SIGMA, SensorNoiseEstimator

DT = 0.025


def test_the_constant_is_the_mean_absolute_second_difference_of_unit_white_noise() -> None:
    """E|n_k - 2 n_{k-1} + n_{k-2}| for unit white Gaussian n, by Monte Carlo (1e6 draws)."""
    n = np.random.default_rng(0).standard_normal(1_000_002)
    d = n[2:] - 2.0 * n[1:-1] + n[:-2]
    assert np.mean(np.abs(d)) == pytest.approx(MEAN_ABS_PER_SIGMA, rel=3e-3)


@settings(max_examples=25, deadline=None)
@given(
    sigma=st.floats(1e-3, 0.05),
    seed=st.integers(0, 2**31 - 1),
    sigma0=st.floats(1e-3, 0.05),
)
def test_the_estimate_meets_the_noise_added_to_a_flight(
    sigma: float, seed: int, sigma0: float
) -> None:
    """A smooth climb-and-hover profile (accelerations below 0.5 m/s²) plus white noise: the
    estimate's median over the second half is within 10 % of the added noise's own standard
    deviation, whatever the declared starting value."""
    rng = np.random.default_rng(seed)
    t = np.arange(3000) * DT
    h = 1.0 + 0.5 * np.sin(0.5 * t) + 0.3 * np.sin(0.9 * t + 1.0)
    noise = sigma * rng.standard_normal(t.size)
    est = SensorNoiseEstimator(sigma0)
    s = np.array([est.update(v) for v in (h + noise).tolist()])
    assert np.median(s[1500:]) == pytest.approx(np.std(noise), rel=0.10)


def test_a_quiet_sensor_reads_near_zero_and_noise_arriving_is_found() -> None:
    """Noise-free readings of a hover take the estimate below 0.1 mm within 80 samples; 2 cm
    of noise from then on takes it back to 2 cm ± 15 % within 10 s (the clip's floor lets it
    grow from zero)."""
    est = SensorNoiseEstimator(0.005)
    for _ in range(80):
        est.update(1.0)
    assert est.sigma < 1e-4
    noise = 0.02 * np.random.default_rng(3).standard_normal(400)
    for v in (1.0 + noise).tolist():
        est.update(v)
    assert est.sigma == pytest.approx(0.02, rel=0.15)


def test_one_spike_moves_the_estimate_by_at_most_the_clip_over_the_window() -> None:
    """After 200 readings of 1 cm noise, a 1e6 m spike raises the mean |d| by at most
    clip · mean / window (the cap), whatever its size."""
    rng = np.random.default_rng(1)
    est = SensorNoiseEstimator(0.01)
    for v in (0.01 * rng.standard_normal(200)).tolist():
        est.update(v)
    before = est.sigma
    est.update(1e6)
    assert est.sigma <= before * (1.0 + (est.clip - 1.0) / est.window) + 1e-15


def test_a_skip_breaks_the_run_of_readings() -> None:
    """Readings 0, 0, 0 | skip | 5, 5, 5: no difference spans the skip, so a 5 m step read
    across a rejected sample is no noise."""
    est = SensorNoiseEstimator(0.01)
    for v in (0.0, 0.0, 0.0):
        est.update(v)
    est.skip()
    for v in (5.0, 5.0, 5.0):
        est.update(v)
    assert est.sigma == 0.0
    assert est.n == 2  # 0,0,0 and 5,5,5: one difference each


def test_after_a_rejected_sample_repeats_are_no_evidence_until_the_reading_changes() -> None:
    """1 cm of noise, then a frozen reading: 300 bitwise repeats take the estimate down when
    no sample was rejected (a sensor at rest reads so), and leave it exactly where it was
    after a rejected one (the filter flagged the frozen sensor); the first different reading
    counts again."""
    noise = (0.01 * np.random.default_rng(2).standard_normal(200)).tolist()
    believed, flagged = SensorNoiseEstimator(0.01), SensorNoiseEstimator(0.01)
    for v in noise:
        believed.update(v)
        flagged.update(v)
    before = flagged.sigma
    flagged.skip()
    for _ in range(300):
        believed.update(noise[-1])
        flagged.update(noise[-1])
    assert believed.sigma < 0.1 * before
    assert flagged.sigma == before
    n = flagged.n
    for v in (0.02, -0.01, 0.015):
        flagged.update(v)
    assert flagged.n == n + 1  # the run restarted at the first new reading: one difference


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [({"sigma0": 0.0}, "sigma0"), ({"sigma0": 0.01, "window": 1}, "window")],
)
def test_bad_settings_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ProblemError, match=field):
        SensorNoiseEstimator(**kwargs)
    assert issubclass(ProblemError, ValueError)


def test_admc_loop_names_a_bad_noise_mode() -> None:
    with pytest.raises(ProblemError, match="noise"):
        admc_loop(noise="guessed")


# --------------------------------------------------------------------------- in the loop


def _fly(noise: float, declared: float, mode: str, case: str = "payload", seed: int = 4):
    ctl = admc_loop(solver="daqp", sigma_y=declared, noise=mode)
    scenario = SCENARIOS[case].with_(noise_std=noise)
    return ctl, simulate(Quadrotor(), ctl, scenario, seed=seed)


def test_a_right_declaration_changes_nothing() -> None:
    """2 cm of noise declared as 2 cm: no re-design, and the thrust is the declared-noise
    controller's sample for sample."""
    ctl, measured = _fly(0.02, 0.02, "measured")
    _, declared = _fly(0.02, 0.02, "declared")
    assert ctl.adaptation.n_redesign == 0
    np.testing.assert_array_equal(measured.thrust, declared.thrust)


def test_a_quiet_sensor_declared_noisy_gets_the_finest_design() -> None:
    """A noise-free sensor declared at 5 mm: the filter is re-designed down the ladder
    5 mm · 2^-i to its last step at or above min_sigma, under the full schedule."""
    ctl, _ = _fly(0.0, 0.005, "measured")
    level = 0.005
    while level / 2.0 >= MIN_SIGMA:
        level /= 2.0
    assert ctl.adaptation.design_sigma == level
    assert ctl.estimator.sigma_y == level
    assert ctl.estimator.sigma_y <= QUIET_SIGMA  # the full schedule


def _iae(trace) -> float:
    return float(np.sum(np.abs(trace.altitude - trace.setpoint)) * trace.dt)


def test_a_noisy_sensor_declared_quiet_gets_the_quiet_schedule() -> None:
    """2 cm of noise declared as 5 mm: the level climbs to 2 cm (5 → 10 → 20 mm), the
    filter leaves the full schedule (its force state at the quiet rate), and the hover's
    error is within 25 % of the right declaration's, against several times it when the
    declaration is believed."""
    ctl, trace = _fly(0.02, 0.005, "measured", case="hover")
    assert ctl.adaptation.design_sigma == pytest.approx(0.02)
    assert ctl.estimator.sigma_y > QUIET_SIGMA
    assert ctl.estimator.force_rate == pytest.approx(ctl.adaptation.force_rates[0])
    _, believed = _fly(0.02, 0.005, "declared", case="hover")
    _, right = _fly(0.02, 0.02, "declared", case="hover")
    assert _iae(trace) <= 1.25 * _iae(right)
    assert _iae(trace) <= 0.5 * _iae(believed)
