"""The PID against hand sums, python-control's loop analysis and the nonlinear plant."""

from __future__ import annotations

import dataclasses
import math
import re

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from admc.exceptions import ProblemError
from admc.models.pid import (
    PID,
    PIDGains,
    altitude_closed_loop,
    altitude_loop,
    altitude_loop_margins,
    altitude_pid,
    altitude_plant_tf,
    pid_transfer_functions,
    tune_altitude_pid,
)
from admc.models.quadrotor import Quadrotor, QuadrotorParams, altitude_channel

P = QuadrotorParams()
DT = 0.025
GAINS = tune_altitude_pid(P, DT)


# --------------------------------------------------------------------------- gains


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kp": -1.0}, "kp"),
        ({"kp": math.nan}, "kp"),
        ({"kp": 1.0, "ki": -1.0}, "ki"),
        ({"kp": 1.0, "kd": math.inf}, "kd"),
        ({"kp": 1.0, "tf": -0.1}, "tf"),
        ({"kp": 1.0, "dt": 0.0}, "dt"),
        ({"kp": 1.0, "u_min": 1.0, "u_max": 1.0}, "u_min, u_max"),
        ({"kp": 1.0, "u_min": math.inf}, "u_min"),
        ({"kp": 1.0, "tt": 0.01}, "tt"),
        ({"kp": 1.0, "setpoint_weight": 1.5}, "setpoint_weight"),
        ({"kp": 1.0, "u_offset": math.nan}, "u_offset"),
        ({"kp": "big"}, "kp"),
    ],
)
def test_gains_validation_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ProblemError, match=r"^" + re.escape(field)):
        PIDGains(**kwargs)


def test_tuning_is_the_pole_placement() -> None:
    m, a, w, zeta = P.mass, 0.9, 3.0, 1.0
    target = m * np.polymul([1.0, a], [1.0, 2 * zeta * w, w * w])
    assert_allclose([m, GAINS.kd, GAINS.kp, GAINS.ki], target, rtol=1e-14, atol=0)
    assert_allclose(GAINS.filter_n, 20.0, rtol=1e-14, atol=0)
    assert (GAINS.u_min, GAINS.u_max, GAINS.dt) == (0.0, P.max_thrust, DT)
    assert GAINS.u_offset == P.hover_thrust


# --------------------------------------------------------------------------- PID arithmetic


def test_constant_error_gives_the_p_plus_i_sums() -> None:
    g = PIDGains(kp=2.0, ki=3.0, kd=0.5, tf=0.05, dt=0.1, u_offset=1.0)
    pid = PID(g)
    e = 0.7
    u = [pid.step(y=0.3, setpoint=1.0) for _ in range(10)]
    expected = [1.0 + 2.0 * e + 3.0 * 0.1 * e * k for k in range(10)]
    assert_allclose(u, expected, rtol=1e-14, atol=1e-15)


def test_derivative_kick_is_the_backward_euler_filter() -> None:
    kd, tf, dt, dy = 0.8, 0.05, 0.025, 0.2
    pid = PID(PIDGains(kp=0.0, kd=kd, tf=tf, dt=dt))
    y = [0.0, 0.0, 0.0] + [dy] * 5
    u = [pid.step(yk, setpoint=0.0) for yk in y]
    kick = -kd * dy / (tf + dt)
    expected = [0.0, 0.0, 0.0] + [kick * (tf / (tf + dt)) ** j for j in range(5)]
    assert_allclose(u, expected, rtol=1e-14, atol=1e-16)
    assert abs(kick) < kd * dy / dt  # the filter bounds the kick below the raw difference


def test_setpoint_step_does_not_kick_and_first_sample_does_not_kick() -> None:
    pid = PID(PIDGains(kp=0.0, kd=5.0, tf=0.01, dt=DT, u_offset=2.0))
    assert pid.step(y=3.0, setpoint=0.0) == 2.0  # first y initialises y_prev
    assert pid.step(y=3.0, setpoint=10.0) == 2.0  # derivative acts on y only


def test_back_calculation_step_is_the_formula() -> None:
    g = PIDGains(kp=2.0, ki=1.0, kd=0.0, u_max=1.0, dt=0.1, tt=0.5)
    pid = PID(g)
    u = pid.step(y=0.0, setpoint=1.0)  # v = 2 > 1
    assert u == 1.0
    assert_allclose(pid.integral, 1.0 * 0.1 * 1.0 + (0.1 / 0.5) * (1.0 - 2.0), rtol=1e-14, atol=0)


def test_record_applied_tracks_the_actuator() -> None:
    g = PIDGains(kp=2.0, ki=1.0, u_max=10.0, dt=0.1, tt=0.5)
    pid = PID(g)
    u = pid.step(y=0.0, setpoint=1.0)  # unsaturated: v = u = 2
    integral = pid.integral
    pid.record_applied(1.5)  # the plant's slew limit delivered less
    assert_allclose(pid.integral - integral, (0.1 / 0.5) * (1.5 - u), rtol=1e-14, atol=0)
    assert pid.last_output == 1.5
    pid.record_applied(math.nan)
    assert pid.last_output == 1.5


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-100.0, 100.0), min_size=1, max_size=60),
    st.floats(-10.0, 10.0),
    st.booleans(),
)
def test_output_limits_hold(ys: list[float], sp: float, aw: bool) -> None:
    pid = PID(PIDGains(kp=5.0, ki=2.0, kd=1.0, tf=0.02, u_min=-1.0, u_max=3.0, anti_windup=aw))
    for y in ys:
        u = pid.step(y, sp)
        assert -1.0 <= u <= 3.0


def test_non_finite_measurement_holds_the_output() -> None:
    pid = PID(PIDGains(kp=1.0, ki=1.0))
    u = pid.step(0.0, 1.0)
    integral = pid.integral
    assert pid.step(math.nan, 1.0) == u and pid.last_held
    assert pid.integral == integral
    pid.reset()
    assert pid.integral == 0.0 and pid.derivative == 0.0


def test_step_equals_the_transfer_functions() -> None:
    # unsaturated, no offset: u = C_r r - C_y y, simulated by python-control
    g = dataclasses.replace(GAINS, u_min=-math.inf, u_max=math.inf, u_offset=0.0)
    rng = np.random.default_rng(1)
    n = 80
    r, y = rng.normal(size=n), rng.normal(size=n)
    y[0] = 0.0  # the transfer functions start from rest
    pid = PID(g)
    u = np.array([pid.step(y[k], r[k]) for k in range(n)])
    cr, cy = pid_transfer_functions(g)
    t = np.arange(n) * DT
    ref = control.forced_response(cr, t, r).outputs - control.forced_response(cy, t, y).outputs
    assert_allclose(u, ref, rtol=1e-10, atol=1e-10)


# --------------------------------------------------------------------------- altitude loop


def test_plant_tf_is_zoh_of_double_integrator() -> None:
    ours = altitude_plant_tf(P, DT)
    for other in (
        control.c2d(control.tf([1.0 / P.mass], [1.0, 0.0, 0.0]), DT, "zoh"),
        control.tf(altitude_channel(P, DT)),
    ):
        w = np.array([0.3, 3.0, 30.0])
        assert_allclose(ours(np.exp(1j * w * DT)), other(np.exp(1j * w * DT)), rtol=1e-9, atol=0)


def test_tuned_loop_margins() -> None:
    mg = altitude_loop_margins(GAINS, P)
    assert mg.phase_margin >= 45.0
    assert mg.gain_margin_db >= 6.0
    assert mg.lower_gain_margin_db <= -6.0
    # python-control's own summary of the same loop agrees
    gm, pm, _, wc = control.margin(altitude_loop(GAINS, P))
    assert abs(20 * np.log10(gm)) >= 6.0 and pm >= 45.0
    assert_allclose(pm, mg.phase_margin, rtol=1e-9, atol=0)
    assert_allclose(wc, mg.crossover_frequency, rtol=1e-9, atol=0)


def closed_loop_radius(k: float) -> float:
    """Largest closed-loop pole modulus with the loop gain scaled by k."""
    L = altitude_loop(GAINS, P)
    num, den = L.num[0][0], L.den[0][0]
    return float(np.abs(np.roots(np.polyadd(den, k * num))).max())


def test_gain_margins_are_where_the_closed_loop_goes_unstable() -> None:
    # independent of stability_margins: roots of den + k num
    mg = altitude_loop_margins(GAINS, P)
    assert closed_loop_radius(1.0) < 1.0
    assert closed_loop_radius(2.0) < 1.0 and closed_loop_radius(0.5) < 1.0  # +-6 dB
    assert (
        closed_loop_radius(0.99 * mg.gain_margin) < 1.0 < closed_loop_radius(1.01 * mg.gain_margin)
    )
    lo = mg.lower_gain_margin
    assert closed_loop_radius(1.01 * lo) < 1.0 < closed_loop_radius(0.99 * lo)


def test_closed_loop_poles_and_dc_gain() -> None:
    T = altitude_closed_loop(GAINS, P)
    poles = control.poles(T)
    assert np.abs(poles).max() < 1.0
    assert_allclose(control.dcgain(T), 1.0, rtol=1e-9, atol=0)
    # dominant pole near the paper's identified 0.978 (eq. (6))
    assert_allclose(np.abs(poles).max(), 0.978, rtol=0, atol=0.005)


def fly(pid: PID, h_ref: float, t_end: float, **kw: float) -> tuple[np.ndarray, np.ndarray]:
    q = Quadrotor(P)
    q.reset(altitude=0.0)
    n = round(t_end / DT)
    h, u = np.empty(n), np.empty(n)
    for k in range(n):
        h[k] = q.altitude()
        q.step(pid.step(h[k], h_ref), DT, **kw)
        u[k] = q.last_applied[0]
    return h, u


def test_small_step_on_nonlinear_plant_matches_linear_closed_loop() -> None:
    step = 0.1
    h, u = fly(altitude_pid(P, DT), step, 8.0)
    t = np.arange(h.size) * DT
    lin = control.forced_response(altitude_closed_loop(GAINS, P), t, np.full(h.size, step))
    # no limit is active for 0.1 m, and the level altitude channel is exactly linear:
    # the requirement is 2 % of the step, the agreement is at rounding level
    assert np.all(np.abs(np.diff(u)) < P.thrust_slew_rate * DT)
    assert_allclose(h, lin.outputs, rtol=0, atol=1e-6 * step)


def test_one_metre_step_settles_with_zero_error() -> None:
    h, u = fly(altitude_pid(P, DT), 1.0, 20.0)
    t = np.arange(h.size) * DT
    assert np.all((u >= 0.0) & (u <= P.max_thrust))
    assert u.max() == P.max_thrust  # the thrust limit was hit: this is the nonlinear case
    assert np.all(np.abs(h[t >= 7.0] - 1.0) < 0.02)
    assert abs(h[-1] - 1.0) < 1e-4


def test_anti_windup_limits_recovery_overshoot() -> None:
    # a 5 m climb saturates thrust for ~1 s; without back-calculation the integral winds up
    h_aw, _ = fly(PID(GAINS), 5.0, 10.0)
    h_no, _ = fly(PID(dataclasses.replace(GAINS, anti_windup=False)), 5.0, 10.0)
    os_aw, os_no = h_aw.max() - 5.0, h_no.max() - 5.0
    assert os_aw < 0.25 * os_no
    assert abs(h_aw[-1] - 5.0) < 0.05


def test_step_force_disturbance_is_rejected() -> None:
    # §4: a step force at hover; +-1 N is about 19 % of the weight
    pid = PID(GAINS)
    q = Quadrotor(P)
    q.reset(altitude=1.0)
    h = []
    for k in range(round(12.0 / DT)):
        f = -1.0 if k * DT >= 1.0 else 0.0
        h.append(q.altitude())
        q.step(pid.step(h[-1], 1.0), DT, disturbance=f)
    h_arr = np.array(h)
    assert h_arr.min() < 0.99  # the force pushed it down
    assert abs(h_arr[-1] - 1.0) < 1e-3  # integral action removed the offset
    assert_allclose(q.last_applied[0], P.hover_thrust + 1.0, rtol=0, atol=1e-3)
