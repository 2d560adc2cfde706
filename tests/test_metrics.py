"""Tests of admc.metrics on signals whose metrics are known in closed form.

Tolerances: event times are interpolated linearly, so on smooth signals they are off by
O(dt^2); trapezoidal integrals likewise by O(dt^2). With dt = 1e-3 and tau = 0.5 both are
below ~1e-6, hence the atol/rtol used. Piecewise-linear signals are exact to rounding.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from admc.exceptions import ProblemError
from admc.sim import metrics
from admc.sim.metrics import (
    ComputeTimeStats,
    ConstraintViolation,
    compute_time_stats,
    constraint_violation,
    control_effort,
    iae,
    ise,
    itae,
    overshoot,
    peak_deviation,
    recovery_time,
    rise_time,
    settling_time,
    steady_state_error,
    summarize,
    total_variation,
)

TAU = 0.5
DT = 1e-3
T = np.arange(0.0, 20 * TAU + DT / 2, DT)  # 20 time constants: e^-20 ~ 2e-9 left over
FIRST_ORDER = 1.0 - np.exp(-T / TAU)


def second_order(zeta, wn, t):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    wd = wn * math.sqrt(1 - zeta**2)
    phase = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * t) * np.sin(wd * t + phase) / math.sqrt(1 - zeta**2)


# -- tracking ----------------------------------------------------------------------------------


def test_first_order_step():
    assert_allclose(rise_time(T, FIRST_ORDER, 1.0, 0.0), TAU * math.log(9), rtol=0, atol=1e-6)
    assert_allclose(settling_time(T, FIRST_ORDER, 1.0, 0.0), TAU * math.log(50), rtol=0, atol=1e-6)
    assert_allclose(
        settling_time(T, FIRST_ORDER, 1.0, 0.0, band=0.05), TAU * math.log(20), rtol=0, atol=1e-6
    )
    assert overshoot(FIRST_ORDER, 1.0, 0.0) == 0.0


def test_first_order_step_down_is_the_mirror_image():
    y = 3.0 - 2.0 * FIRST_ORDER  # from 3 down to 1
    assert_allclose(rise_time(T, y, 1.0), TAU * math.log(9), rtol=0, atol=1e-6)
    assert_allclose(settling_time(T, y, 1.0), TAU * math.log(50), rtol=0, atol=1e-6)
    assert overshoot(y, 1.0) == 0.0


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.7])
def test_second_order_overshoot(zeta):
    t = np.arange(0.0, 60.0, DT)
    y = second_order(zeta, 2.0, t)
    expected = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    # Sampled peak: relative error ~ (wd dt)^2 / 2 of the peak deviation, far below 1e-4 %.
    assert_allclose(overshoot(y, 1.0, 0.0), expected, rtol=0, atol=1e-4)


def test_second_order_settling_uses_the_last_exit():
    t = np.arange(0.0, 60.0, DT)
    zeta, wn = 0.3, 2.0
    y = second_order(zeta, wn, t)
    ts = settling_time(t, y, 1.0, 0.0)
    # After ts the response stays inside the band; just before, it was outside.
    assert np.all(np.abs(y[t >= ts + DT] - 1.0) <= 0.02)
    assert np.abs(y[(t > ts - 0.3) & (t < ts)] - 1.0).max() > 0.02
    # The envelope bound ln(1/(0.02 sqrt(1-zeta^2))) / (zeta wn) is an upper bound.
    assert ts < math.log(1 / (0.02 * math.sqrt(1 - zeta**2))) / (zeta * wn)


def test_error_integrals_of_an_exponential():
    e = np.exp(-T / TAU)
    left = math.exp(-20.0)  # truncation at 20 tau
    # Trapezoid error is (dt/tau)^2 / 12 ~ 3.3e-7 relative for e^(-t/tau), four times that
    # for the ISE integrand e^(-2t/tau).
    assert_allclose(iae(T, e, 0.0), TAU * (1 - left), rtol=1e-6, atol=0)
    assert_allclose(iae(T, -e, 0.0), TAU * (1 - left), rtol=1e-6, atol=0)
    assert_allclose(iae(T, 1.0 - e, 1.0), TAU * (1 - left), rtol=1e-6, atol=0)
    assert_allclose(ise(T, e, 0.0), TAU / 2 * (1 - left**2), rtol=2e-6, atol=0)
    assert_allclose(itae(T, e, 0.0), TAU**2 * (1 - 21 * left), rtol=1e-6, atol=0)
    # Reference given per sample, and ITAE with a shifted origin.
    assert_allclose(iae(T, FIRST_ORDER, np.ones_like(T)), TAU * (1 - left), rtol=1e-6, atol=0)
    assert_allclose(itae(T + 5.0, e, 0.0, t0=5.0), TAU**2 * (1 - 21 * left), rtol=1e-6, atol=0)


def test_iae_of_a_sign_changing_error():
    t = np.linspace(0.0, 2 * math.pi, 20_001)
    assert_allclose(iae(t, np.sin(t), 0.0), 4.0, rtol=0, atol=1e-6)
    assert_allclose(ise(t, np.sin(t), 0.0), math.pi, rtol=0, atol=1e-9)


def test_integrals_on_nonuniform_time():
    t = np.array([0.0, 1.0, 1.5, 4.0])
    e = np.array([0.0, 2.0, 2.0, 3.0])  # piecewise linear, no sign change: trapezoid exact
    assert_allclose(iae(t, e, 0.0), 1.0 + 1.0 + 6.25, rtol=1e-15, atol=0)
    assert_allclose(
        itae(t, e, 0.0),
        0.5 * 2.0 + 0.5 * 0.5 * (2.0 + 3.0) + 0.5 * 2.5 * (3.0 + 12.0),
        rtol=1e-15,
        atol=0,
    )
    # Across a sign change the trapezoid of |e| over-estimates (the kink between samples):
    # e from 2 to -3 on [1.5, 4] gives 6.25, the exact area of |linear| is 3.25.
    e2 = np.array([0.0, 2.0, 2.0, -3.0])
    assert_allclose(iae(t, e2, 0.0), 8.25, rtol=1e-15, atol=0)


def test_steady_state_error():
    y = np.r_[np.zeros(90), np.full(10, 0.9)]
    assert_allclose(steady_state_error(y, 1.0, fraction=0.1), 0.1, rtol=1e-12, atol=0)
    assert_allclose(steady_state_error(y, 1.0, fraction=0.2), 0.55, rtol=1e-12, atol=0)
    assert_allclose(steady_state_error(y, np.full(100, 0.5)), -0.4, rtol=1e-12, atol=0)
    assert steady_state_error(y, 1.0, fraction=1e-9) == pytest.approx(0.1)  # at least 1 sample


def test_undetermined_events_are_nan():
    t = np.linspace(0.0, 1.0, 101)
    y = 0.5 * t  # never reaches 90 % of a unit step, and is outside the band at the end
    assert math.isnan(rise_time(t, y, 1.0, 0.0))
    assert math.isnan(settling_time(t, y, 1.0, 0.0))
    assert settling_time(t, np.ones_like(t), 1.0, 0.0) == 0.0  # already there


def test_summarize_gathers_the_tracking_metrics():
    u = np.sin(T)
    s = summarize(T, FIRST_ORDER, 1.0, u, u_bounds=(-0.5, 0.5))
    assert_allclose(s["rise_time"], TAU * math.log(9), rtol=0, atol=1e-6)
    assert_allclose(s["settling_time"], TAU * math.log(50), rtol=0, atol=1e-6)
    assert s["overshoot"] == 0.0
    assert s["iae"] == iae(T, FIRST_ORDER, 1.0)
    assert s["ise"] == ise(T, FIRST_ORDER, 1.0)
    assert s["itae"] == itae(T, FIRST_ORDER, 1.0)
    assert s["steady_state_error"] == steady_state_error(FIRST_ORDER, 1.0)
    assert s["control_effort"] == control_effort(T, u)
    assert s["total_variation"] == total_variation(u)
    assert s["max_violation"] == pytest.approx(0.5)
    assert s["n_violations"] == constraint_violation(u, -0.5, 0.5).n_violations
    # No step: step metrics undefined, integrals still there.
    flat = summarize(T, np.zeros_like(T), 0.0)
    assert math.isnan(flat["overshoot"]) and math.isnan(flat["rise_time"])
    assert flat["iae"] == 0.0


# -- disturbance -------------------------------------------------------------------------------


def test_recovery_and_peak_of_a_hand_built_disturbance():
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    # Zero until t_d = 2, jumps to 1, decays linearly to 0 at t = 4, stays 0.
    y = np.where(t < 2.0, 0.0, np.clip(1.0 - (t - 2.0) / 2.0, 0.0, None))
    # |y| <= 0.1 from 1 - (t - 2)/2 = 0.1, i.e. t = 3.8: recovery 1.8 (linear, so exact).
    assert_allclose(recovery_time(t, y, 0.0, 2.0, 0.1), 1.8, rtol=0, atol=1e-9)
    assert peak_deviation(t, y, 0.0, 2.0) == 1.0
    # A later excursion outside the band moves the recovery to its end.
    y2 = y.copy()
    y2[(t >= 6.0) & (t <= 6.5)] = -0.3
    assert_allclose(
        recovery_time(t, y2, 0.0, 2.0, 0.1), 6.5 + 0.01 * 2 / 3 - 2.0, atol=1e-9, rtol=0
    )
    # Around a nonzero reference; never leaving the band gives 0; never recovering gives nan.
    assert_allclose(recovery_time(t, y + 5.0, 5.0, 2.0, 0.1), 1.8, rtol=0, atol=1e-9)
    assert recovery_time(t, 0.05 * y, 0.0, 2.0, 0.1) == 0.0
    assert math.isnan(recovery_time(t, np.where(t < 2, 0.0, 1.0), 0.0, 2.0, 0.1))
    # Deviations before the onset are ignored.
    y3 = y.copy()
    y3[t < 1.0] = 9.0
    assert peak_deviation(t, y3, 0.0, 2.0) == 1.0
    assert_allclose(recovery_time(t, y3, 0.0, 2.0, 0.1), 1.8, rtol=0, atol=1e-9)


# -- effort ------------------------------------------------------------------------------------


def test_control_effort_is_the_zero_order_hold_integral():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    u = np.array([1.0, -2.0, 3.0, 100.0])  # the last sample's hold lies outside the record
    assert control_effort(t, u) == 1.0 + 2.0 + 3.0 * 2.0
    assert control_effort(t, u, squared=True) == 1.0 + 4.0 + 9.0 * 2.0
    assert control_effort(t, u, u_ref=1.0) == 0.0 + 3.0 + 2.0 * 2.0
    assert control_effort(t, u, u_ref=np.array([1.0, 1.0, 0.0, 0.0])) == 0.0 + 3.0 + 6.0


def test_total_variation_of_a_square_wave():
    amplitude, n_levels = 1.5, 10
    u = np.repeat(amplitude * (-1.0) ** np.arange(n_levels), 7)  # 9 transitions
    assert_allclose(total_variation(u), 2 * amplitude * (n_levels - 1), rtol=1e-15, atol=0)
    assert total_variation([3.0]) == 0.0


# -- constraints -------------------------------------------------------------------------------


def test_constraint_violation_of_a_hand_made_signal():
    u = np.array([0.0, 2.5, -3.0, 0.5, 1.9, 2.0, -1.0])
    cv = constraint_violation(u, -1.0, 2.0)
    assert cv == ConstraintViolation(max_violation=2.0, n_violations=2)  # bounds are inclusive
    assert constraint_violation(u, -1.0, 2.0, tol=0.6).n_violations == 1
    assert constraint_violation(u) == ConstraintViolation(0.0, 0)
    # Per-sample bounds and a 2-input record (a row counts once).
    lo = np.array([0.1, 0.0, -5.0, 0.0, 0.0, 0.0, -1.0])
    assert constraint_violation(u, lo, np.inf) == ConstraintViolation(0.1, 1)
    u2 = np.column_stack([u, np.zeros_like(u)])
    assert constraint_violation(u2, [-1.0, 0.0], [2.0, 0.0]) == ConstraintViolation(2.0, 2)


# -- compute time ------------------------------------------------------------------------------


def test_compute_time_stats_on_known_data():
    times = np.arange(1, 101) * 1e-4  # 0.1 ms ... 10 ms
    stats = compute_time_stats(times, dt=5e-3)
    assert isinstance(stats, ComputeTimeStats)
    assert_allclose(stats.median, 5.05e-3, rtol=1e-12, atol=0)
    assert_allclose(stats.p99, np.percentile(times, 99), rtol=1e-15, atol=0)
    assert_allclose(stats.p99, 9.901e-3, rtol=1e-12, atol=0)
    assert stats.max == 1e-2
    assert stats.n_miss == 50  # 5.0 ms exactly is on time
    assert stats.miss_fraction == 0.5
    rng = np.random.default_rng(0)
    x = rng.exponential(1e-3, 1000)
    s = compute_time_stats(x, 0.025)
    assert s.median == np.median(x) and s.p99 == np.percentile(x, 99) and s.max == x.max()
    assert s.n_miss == int((x > 0.025).sum())


# -- validation --------------------------------------------------------------------------------

GOOD_T = np.linspace(0.0, 1.0, 11)
GOOD_Y = GOOD_T.copy()


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: iae(GOOD_T, GOOD_Y[:-1], 1.0), "y"),
        (lambda: iae(GOOD_T, GOOD_Y, np.ones(3)), "r"),
        (lambda: iae(GOOD_T, np.r_[GOOD_Y[:-1], np.nan], 1.0), "y"),
        (lambda: iae(np.r_[GOOD_T[:-1], np.inf], GOOD_Y, 1.0), "t"),
        (lambda: iae(GOOD_T, GOOD_Y, math.nan), "r"),
        (lambda: iae([], [], 1.0), "t"),
        (lambda: iae(GOOD_T[::-1], GOOD_Y, 1.0), "t"),
        (lambda: ise(np.zeros(11), GOOD_Y, 1.0), "t"),
        (lambda: itae(GOOD_T, GOOD_Y, 1.0, t0=math.inf), "t0"),
        (lambda: overshoot([], 1.0), "y"),
        (lambda: overshoot(GOOD_Y, 0.0, 0.0), "y_final"),
        (lambda: overshoot(GOOD_Y, math.nan), "y_final"),
        (lambda: rise_time(GOOD_T, GOOD_Y, 1.0, low=0.9, high=0.1), "low"),
        (lambda: rise_time(GOOD_T, GOOD_Y, 1.0, high=1.5), "high"),
        (lambda: settling_time(GOOD_T, GOOD_Y, 1.0, band=0.0), "band"),
        (lambda: settling_time(GOOD_T, GOOD_Y, 1.0, t0=2.0), "t0"),
        (lambda: steady_state_error(GOOD_Y, 1.0, fraction=0.0), "fraction"),
        (lambda: steady_state_error(GOOD_Y, np.ones(3)), "r"),
        (lambda: steady_state_error(np.empty(0), 1.0), "y"),
        (lambda: recovery_time(GOOD_T, GOOD_Y, 0.0, 5.0, 0.1), "t_d"),
        (lambda: recovery_time(GOOD_T, GOOD_Y, 0.0, 0.5, -0.1), "band"),
        (lambda: peak_deviation(GOOD_T, GOOD_Y, np.ones(4), 0.5), "ref"),
        (lambda: control_effort(GOOD_T, GOOD_Y[:5]), "u"),
        (lambda: control_effort(GOOD_T, GOOD_Y, u_ref=np.ones(2)), "u_ref"),
        (lambda: total_variation([]), "u"),
        (lambda: total_variation([1.0, math.inf]), "u"),
        (lambda: constraint_violation([], -1.0, 1.0), "u"),
        (lambda: constraint_violation([0.0, math.nan], -1.0, 1.0), "u"),
        (lambda: constraint_violation([0.0], 2.0, 1.0), "lo"),
        (lambda: constraint_violation([0.0], math.nan, 1.0), "lo"),
        (lambda: constraint_violation([0.0], -1.0, -math.inf), "hi"),
        (lambda: constraint_violation([0.0, 1.0], [-1.0, 0.0, 1.0], 1.0), "lo, hi"),
        (lambda: constraint_violation([0.0], -1.0, 1.0, tol=-1.0), "tol"),
        (lambda: compute_time_stats([], 0.025), "times"),
        (lambda: compute_time_stats([1e-3, -1e-3], 0.025), "times"),
        (lambda: compute_time_stats([1e-3, math.nan], 0.025), "times"),
        (lambda: compute_time_stats([1e-3], 0.0), "dt"),
        (lambda: summarize(GOOD_T, GOOD_Y, np.ones(2)), "r"),
        (lambda: summarize(GOOD_T, GOOD_Y, 1.0, u=GOOD_Y[:3]), "u"),
    ],
)
def test_bad_input_names_the_argument(call, field):
    with pytest.raises(ProblemError, match=f"^{field}:"):
        call()


def test_limit_share_counts_samples_on_either_limit_after_t0_by_hand() -> None:
    t = np.arange(10) * 0.5  # 0 … 4.5 s
    u = np.array([0.0, 9.0, 5.0, 0.0, 10.0, 5.0, 5.0, 10.0 - 1e-9, 1e-9, 5.0])
    # from t0 = 1.5 s: samples 3..9 (7 of them); 0.0, 10.0, 10-1e-9, 1e-9 are on a limit
    assert metrics.limit_share(t, u, 0.0, 10.0, t0=1.5) == pytest.approx(4 / 7)
    assert metrics.limit_share(t, u, 0.0, 10.0, t0=100.0) == 0.0  # nothing after t0
    assert metrics.limit_share(t, u, -1.0, 11.0) == 0.0


def test_oscillating_compares_the_last_window_std_with_three_sigma_plus_a_centimetre() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    r = np.ones_like(t)
    wave = 0.02 * np.sqrt(2.0) * np.sin(2 * np.pi * t)  # std 0.02 m over whole periods
    assert metrics.oscillating(t, r + wave, r, sigma=0.0) == 1.0  # 0.02 > 0.01
    assert metrics.oscillating(t, r + wave, r, sigma=0.005) == 0.0  # 0.02 < 0.025
    early = np.where(t < 10.0, wave * 10, 0.0)  # a transient before the last 8 s is not one
    assert metrics.oscillating(t, r + early, r, sigma=0.0) == 0.0
