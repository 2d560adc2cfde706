"""admc.estimation.kalman against python-control's dlqe, a hand Riccati iteration, Monte Carlo noise
statistics, an exact hand-integrated double integrator and the nonlinear quadrotor."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import cont2discrete

import admc
from admc.estimation.kalman import ForceObserver, force_model
from admc.models.pid import PID, tune_altitude_pid

P = admc.QuadrotorParams()
DT = 0.025


def double_integrator_step(h: float, v: float, u: float, force: float, mass: float = P.mass):
    """Exact ZOH step of h'' = (u - m g + F)/m over DT (u, F held)."""
    acc = (u - mass * P.gravity + force) / mass
    return h + v * DT + 0.5 * acc * DT**2, v + acc * DT


# --------------------------------------------------------------------------- 5. gains, noise


def test_force_model_is_the_zoh_discretisation() -> None:
    m = 0.7
    # continuous [h, v, F]: h' = v, v' = (u + F)/m, F' = 0, input u (deviation from m g)
    Ac = np.array([[0, 1, 0], [0, 0, 1 / m], [0, 0, 0]], dtype=float)
    Bc = np.array([[0], [1 / m], [0]], dtype=float)
    Ad, Bd, *_ = cont2discrete((Ac, Bc, np.eye(3), np.zeros((3, 1))), DT, method="zoh")
    A, B, C = force_model(m, DT)
    np.testing.assert_allclose(A, Ad, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(B, Bd.ravel(), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(C, [1.0, 0.0, 0.0])


@pytest.mark.parametrize(("noise_std", "force_rate"), [(0.02, 0.05), (0.005, 0.2), (0.1, 0.01)])
def test_gain_and_prior_match_dlqe_and_riccati_iteration(noise_std, force_rate) -> None:
    obs = ForceObserver(P, DT, noise_std=noise_std, force_rate=force_rate)
    A, C = obs.A, obs.C[None, :]
    Q, R = np.diag([0.0, 0.0, force_rate**2]), np.array([[noise_std**2]])
    # python-control 0.10.2: P from dare(A', C', Q, R) is the *prior* (predicted) covariance,
    # L = A P C'(C P C' + R)^-1 the predictor gain; the filter gain is A^-1 L
    L, Pd, _ = control.dlqe(A, np.eye(3), C, Q, R)
    np.testing.assert_allclose(obs.P_prior, Pd, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(obs.K, np.linalg.solve(A, L).ravel(), rtol=1e-9, atol=1e-14)
    # hand Riccati recursion (predict, update) to convergence
    Pk = np.eye(3)
    for _ in range(20000):
        S = (C @ Pk @ C.T + R).item()
        K = (Pk @ C.T).ravel() / S
        Pk_new = A @ (Pk - np.outer(K, C @ Pk)) @ A.T + Q
        if np.abs(Pk_new - Pk).max() < 1e-18:
            break
        Pk = Pk_new
    S = (C @ Pk @ C.T + R).item()
    np.testing.assert_allclose(obs.P_prior, Pk, rtol=1e-7, atol=1e-14)
    np.testing.assert_allclose(obs.K, (Pk @ C.T).ravel() / S, rtol=1e-7)


def test_force_std_matches_monte_carlo() -> None:
    """2e5 samples of pure Gaussian noise of noise_std at hover, zero force.

    The estimate is autocorrelated (poles ~0.93), so the tolerance comes from batch means:
    100 batches of 2000 samples (≫ the ~15-sample correlation time) give the standard error
    of the variance; |s² - σ²| must lie within 4 of them, and that standard error must itself
    be under 1.5 % of σ², so the check is sharp."""
    obs = ForceObserver(P, DT)
    rng = np.random.default_rng(12345)
    n, burn = 200_000, 400
    y = 1.0 + rng.normal(0.0, obs.noise_std, n + burn)
    est = np.empty(n + burn)
    for k in range(n + burn):
        est[k] = obs.update(y[k])
        obs.record_applied(P.hover_thrust)
    f = est[burn:]
    var_ref = obs.force_std**2
    batch_var = (f.reshape(100, -1) ** 2).mean(axis=1)
    se = batch_var.std(ddof=1) / math.sqrt(batch_var.size)
    assert se < 0.015 * var_ref
    assert abs((f**2).mean() - var_ref) < 4 * se
    assert f.std() == pytest.approx(obs.force_std, rel=0.03)
    assert abs(f.mean()) < 4 * obs.force_std * math.sqrt(30 / n)  # unbiased
    assert obs.n_invalid == 0


# --------------------------------------------------------------------------- 6. convergence


def _linear_run(force: float, seed: int, n: int = 400, k_step: int = 40):
    """Observer on the exact linear plant, random thrust around hover, force step at k_step.
    Returns the relative error |F̂ - F|/|F| from k_step on."""
    obs = ForceObserver(P, DT)
    rng = np.random.default_rng(seed)
    h, v = 1.0, 0.0
    err = []
    for k in range(n):
        est = obs.update(h)
        if k >= k_step:
            err.append(abs(est - force) / abs(force))
        u = P.hover_thrust + rng.normal(0.0, 0.2)
        obs.record_applied(u)
        h, v = double_integrator_step(h, v, u, force if k >= k_step else 0.0)
    return np.array(err)


def _settle_time(err: np.ndarray, tol: float) -> float:
    bad = np.nonzero(err >= tol)[0]
    return (bad[-1] + 1) * DT if bad.size else 0.0


@settings(max_examples=20, deadline=None)
@given(
    force=st.floats(0.01, 5.0) | st.floats(-5.0, -0.01),
    seed=st.integers(0, 2**32 - 1),
)
def test_step_force_on_linear_plant_converges(force: float, seed: int) -> None:
    """Measured speed: within 5 % 1.05 s after the step, 1e-6 after 4.9 s (the default
    noise_std 0.02, force_rate 0.05); the error dynamics are (I - KC)A, poles 0.93, 0.93,
    0.87, so they do not depend on the thrust or the size of the force."""
    err = _linear_run(force, seed)
    assert _settle_time(err, 0.05) <= 1.2
    assert _settle_time(err, 1e-6) <= 5.5
    assert err[-1] < 1e-9
    assert err[8] > 0.5  # it does take time: not already there after 0.2 s


def test_nonlinear_hover_with_a_step_force() -> None:
    """Nonlinear quadrotor under the PID at hover, a 0.8 N force from 1 s; the observer is
    fed the altitude and the applied thrust. At zero attitude RK4 is exact on the altitude
    channel, so the estimate converges to rounding."""
    F, h0, n, k_step = 0.8, 1.0, 480, 40
    plant, pid, obs = admc.Quadrotor(P), PID(tune_altitude_pid(P, DT)), ForceObserver(P, DT)
    plant.reset(h0)
    err = []
    for k in range(n):
        h = plant.altitude()
        est = obs.update(h)
        if k >= k_step:
            err.append(abs(est - F) / F)
        thrust = pid.step(h, h0)
        plant.step(thrust, DT, disturbance=F if k >= k_step else 0.0)
        applied = float(plant.last_applied[0])
        pid.record_applied(applied)
        obs.record_applied(applied)
    err = np.array(err)
    assert _settle_time(err, 0.05) <= 1.2
    assert err[-1] < 1e-6


@pytest.mark.parametrize("extra", [0.05, 0.2])
def test_payload_is_estimated_as_its_weight(extra: float) -> None:
    """Mass m' = (1 + extra) m from 1 s; at steady state the PID holds hover with
    u1 = m' g, and the observer's model (u1 - m g + F)/m = 0 gives F = -(m' - m) g."""
    h0, n, k_step = 1.0, 1600, 40
    plant, pid, obs = admc.Quadrotor(P), PID(tune_altitude_pid(P, DT)), ForceObserver(P, DT)
    plant.reset(h0)
    m2 = P.mass * (1 + extra)
    for k in range(n):
        if k == k_step:
            plant.set_mass(m2)
        h = plant.altitude()
        est = obs.update(h)
        thrust = pid.step(h, h0)
        plant.step(thrust, DT)
        applied = float(plant.last_applied[0])
        pid.record_applied(applied)
        obs.record_applied(applied)
    assert est == pytest.approx(-(m2 - P.mass) * P.gravity, rel=1e-6)
    assert plant.altitude() == pytest.approx(h0, abs=1e-6)


# --------------------------------------------------------------------------- invalid input


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_measurement_is_counted_and_does_not_raise(bad: float) -> None:
    obs = ForceObserver(P, DT)
    obs.update(1.0)
    obs.update(1.0)
    before = obs.force
    out = obs.update(bad)
    assert out == before and math.isfinite(out)
    assert obs.n_invalid == 1
    assert np.isfinite(obs.x).all()
    obs.update(bad)
    assert obs.n_invalid == 2
    assert math.isfinite(obs.update(1.0))
    obs.reset()
    assert obs.n_invalid == 0
    # before the first finite sample too
    assert math.isfinite(obs.update(bad)) and obs.n_invalid == 1


def test_dropped_measurement_keeps_the_prediction() -> None:
    """Noise-free exact linear plant, converged on F: with the prediction kept through a
    dropout the estimate stays exact (prior = truth); it must stay within 1e-6."""
    obs = ForceObserver(P, DT)
    F, h, v = 0.7, 1.0, 1.0  # climbing at ~1 m/s; the thrust about cancels the force
    rng = np.random.default_rng(1)
    worst = 0.0
    for k in range(600):
        y = math.nan if k == 450 else h
        est = obs.update(y)
        if k > 450:
            worst = max(worst, abs(est - F))
        u = P.hover_thrust - F + rng.normal(0.0, 0.05)
        obs.record_applied(u)
        h, v = double_integrator_step(h, v, u, F)
    assert 0.5 < v < 1.5
    assert worst < 1e-6


def test_non_finite_thrust_is_counted() -> None:
    obs = ForceObserver(P, DT)
    obs.update(1.0)
    obs.record_applied(math.nan)
    obs.update(1.0)
    assert obs.n_invalid == 1


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.01}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"dt": math.inf}, "dt"),
        ({"dt": "fast"}, "dt"),
        ({"noise_std": 0.0}, "noise_std"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"noise_std": None}, "noise_std"),
        ({"force_rate": 0.0}, "force_rate"),
        ({"force_rate": math.inf}, "force_rate"),
        ({"params": "quad"}, "params"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=field) as info:
        ForceObserver(**kwargs)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(("mass", "dt", "field"), [(0.0, DT, "mass"), (1.0, -1.0, "dt")])
def test_force_model_rejects_bad_arguments(mass, dt, field) -> None:
    with pytest.raises(admc.ProblemError, match=field):
        force_model(mass, dt)
