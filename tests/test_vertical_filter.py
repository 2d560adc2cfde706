"""admc.estimation.vertical.VerticalKalman against python-control's dlqe, a hand Riccati
iteration, an exact hand-integrated double integrator, hand-computed predictions
A x + B (u - m g) for rejected readings, and the fault rules of its docstring worked by hand.

The prediction and the slow averages are recomputed here from ``force_model``'s matrices (which
tests/test_observer.py checks against scipy's ZOH discretisation), never read back from the
filter's internals.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import control
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import admc
from admc import ProblemError
from admc.estimation.kalman import force_model
from admc.estimation.vertical import VerticalKalman

P = admc.QuadrotorParams()
DT = 0.025


def exact_step(h: float, v: float, u: float, force: float, mass: float = P.mass):
    """Exact ZOH step of h'' = (u - m g + F)/m over DT (u and F held)."""
    acc = (u - mass * P.gravity + force) / mass
    return h + v * DT + 0.5 * acc * DT**2, v + acc * DT


def prediction(x: np.ndarray, u_applied: float, mass: float = P.mass) -> np.ndarray:
    """A x + B (u - m g) with the matrices written out (the module docstring of kalman.py)."""
    a = DT * DT / (2.0 * mass)
    A = np.array([[1.0, DT, a], [0.0, 1.0, DT / mass], [0.0, 0.0, 1.0]])
    B = np.array([a, DT / mass, 0.0])
    return A @ x + B * (u_applied - mass * P.gravity)


def riccati_gain(A, C, Q, R, iters: int = 200_000):
    """Predict/update Riccati recursion from P = I to convergence: (prior P, gain, S)."""
    Pk = np.eye(3)
    for _ in range(iters):
        S = (C @ Pk @ C.T + R).item()
        K = (Pk @ C.T).ravel() / S
        Pn = A @ (Pk - np.outer(K, C @ Pk)) @ A.T + Q
        if np.abs(Pn - Pk).max() <= 1e-16 * max(1.0, np.abs(Pk).max()):
            Pk = Pn
            break
        Pk = Pn
    S = (C @ Pk @ C.T + R).item()
    return Pk, (Pk @ C.T).ravel() / S, S


def noisy_run(est: VerticalKalman, n: int, seed: int, sigma: float = 0.02):
    """Feed ``n`` samples of hover at 1 m plus N(0, sigma²) noise, applying the hover thrust;
    return the list of estimates after each sample."""
    rng = np.random.default_rng(seed)
    xs = []
    for k in range(n):
        est.update(1.0 + sigma * rng.standard_normal())
        est.record_applied(P.hover_thrust + 0.01 * math.sin(0.3 * k))
        xs.append(est.x)
    return xs


# --------------------------------------------------------------------------- gains


@pytest.mark.parametrize(
    ("sigma_y", "force_rate", "force_rate_fast", "rate_noise"),
    [
        (0.02, 0.05, 0.4, 0.0),
        (0.005, 0.2, 1.0, 0.0),
        (0.1, 0.01, 0.05, 0.02),
        (0.02, 0.05, 0.05, 0.1),
    ],
)
def test_gains_match_dlqe_and_riccati_iteration(
    sigma_y, force_rate, force_rate_fast, rate_noise
) -> None:
    est = VerticalKalman(
        P,
        DT,
        sigma_y=sigma_y,
        force_rate=force_rate,
        force_rate_fast=force_rate_fast,
        rate_noise=rate_noise,
    )
    A, _, C = force_model(P.mass, DT)
    C2 = C[None, :]
    R = np.array([[sigma_y**2]])
    for q_f, K, name in ((force_rate, est.K, "slow"), (force_rate_fast, est.K_fast, "fast")):
        Q = np.diag([0.0, rate_noise**2, q_f**2])
        # python-control 0.10.2: P of dlqe is the prior covariance, L = A P C' / S the
        # predictor gain; the current-estimate gain is A^-1 L
        L, Pd, _ = control.dlqe(A, np.eye(3), C2, Q, R)
        np.testing.assert_allclose(
            K, np.linalg.solve(A, L).ravel(), rtol=1e-8, atol=1e-14, err_msg=name
        )
        Ph, Kh, S = riccati_gain(A, C2, Q, R)
        np.testing.assert_allclose(K, Kh, rtol=1e-6, atol=1e-13, err_msg=name)
        if name == "slow":
            np.testing.assert_allclose(est.P_prior, Pd, rtol=1e-8, atol=1e-14)
            np.testing.assert_allclose(est.P_prior, Ph, rtol=1e-6, atol=1e-13)
            np.testing.assert_allclose(est.innovation_std, math.sqrt(S), rtol=1e-6)
            assert est.threshold == pytest.approx(
                max(est.gate * math.sqrt(S), est.min_gate), rel=1e-6
            )
        else:
            assert est.threshold_fast == pytest.approx(
                max(est.gate * math.sqrt(S), est.min_gate), rel=1e-6
            )


def test_fast_gain_is_larger_on_the_force() -> None:
    """A larger random walk of the force trusts the sensor more: the force gain grows."""
    est = VerticalKalman(P, DT, force_rate=0.05, force_rate_fast=0.4)
    assert est.K_fast[2] > est.K[2] > 0
    assert est.K_fast[0] > est.K[0] > 0


# --------------------------------------------------------------------------- convergence


@pytest.mark.parametrize("force", [-1.0, 0.4])
def test_noise_free_run_converges_to_the_step_force(force: float) -> None:
    """Exact double integrator, a known thrust profile and a step force at 1 s: after 30 s the
    estimate is the true [h, v, F] (the model is exact, so the error decays as ρ^k with ρ the
    spectral radius of (I - K C) A)."""
    est = VerticalKalman(P, DT, sigma_y=0.02)
    A, _, C = force_model(P.mass, DT)
    rho = max(abs(np.linalg.eigvals((np.eye(3) - np.outer(est.K, C)) @ A)))
    n = 1200
    assert rho**600 < 1e-8  # the last half of the run decays any start error below 1e-8
    h, v = 1.0, 0.0
    for k in range(n):
        est.update(h)
        # a thrust that keeps the reading changing (no "stuck"), bounded motion
        u = P.hover_thrust - (force if k >= 40 else 0.0) + 0.2 * math.sin(0.05 * k)
        est.record_applied(u)
        assert est.fault == "ok"
        f_true = force if k >= 40 else 0.0
        truth = np.array([h, v, f_true])
        h, v = exact_step(h, v, u, f_true)
    for i, atol in enumerate((1e-9, 1e-8, 1e-6)):
        np.testing.assert_allclose(est.x[i], truth[i], rtol=0, atol=atol)


# --------------------------------------------------------------------------- invalid, stuck


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e100])
def test_invalid_reading_gives_the_model_prediction(bad: float) -> None:
    est = VerticalKalman(P, DT, sigma_y=0.02)
    xs = noisy_run(est, 200, seed=3)
    u_prev = P.hover_thrust + 0.05
    est.record_applied(u_prev)
    x_prev = est.x
    # the slow averages of the docstring (1 s low-pass over the ok samples after the first)
    b = DT / (DT + 1.0)
    v_avg = f_avg = 0.0
    for x in xs[1:]:
        v_avg += b * (x[1] - v_avg)
        f_avg += b * (x[2] - f_avg)
    out = est.update(bad)
    p = prediction(x_prev, u_prev)
    assert est.fault == "invalid"
    assert est.counts["invalid"] == 1
    assert out == est.altitude
    np.testing.assert_allclose(est.altitude, p[0], rtol=1e-14, atol=1e-14)
    # entering the fault: rate and force restart from their slow averages
    np.testing.assert_allclose(est.x[1:], [v_avg, f_avg], rtol=1e-9, atol=1e-12)
    # further invalid readings: the full model prediction, sample after sample
    for _ in range(5):
        x_prev = est.x
        est.record_applied(P.hover_thrust + 0.1)
        est.update(bad)
        np.testing.assert_allclose(
            est.x, prediction(x_prev, P.hover_thrust + 0.1), rtol=1e-14, atol=1e-14
        )
    assert est.counts["invalid"] == 6
    assert est.faulty


def test_invalid_readings_before_the_first_valid_one() -> None:
    est = VerticalKalman(P, DT)
    for bad in (math.nan, math.inf, 1e200):
        assert est.update(bad) == 0.0
    assert est.counts["invalid"] == 3
    assert est.update(2.5) == 2.5
    np.testing.assert_array_equal(est.x, [2.5, 0.0, 0.0])


@pytest.mark.parametrize("stuck_samples", [2, 3, 6])
def test_identical_readings_are_stuck(stuck_samples: int) -> None:
    est = VerticalKalman(P, DT, stuck_samples=stuck_samples)
    noisy_run(est, 100, seed=5)
    est.record_applied(P.hover_thrust)
    y = 1.0123456789
    faults = []
    for _ in range(stuck_samples + 3):
        x_prev = est.x
        est.update(y)
        faults.append(est.fault)
        if est.fault == "stuck":
            p = prediction(x_prev, P.hover_thrust)
            np.testing.assert_allclose(est.altitude, p[0], rtol=0, atol=1e-14)
        est.record_applied(P.hover_thrust)
    # the stuck_samples-th identical reading in a row is the first one rejected
    assert all(f in ("ok", "outlier") for f in faults[: stuck_samples - 1])
    assert faults[stuck_samples - 1 :] == ["stuck"] * 4
    assert est.counts["stuck"] == 4
    # a new value ends it
    est.update(y + 1e-3)
    assert est.fault == "ok"


# --------------------------------------------------------------------------- spikes, resync


_BASES: dict[int, tuple[VerticalKalman, float]] = {}


def _spike_base(seed: int) -> tuple[VerticalKalman, float]:
    """A filter after 120 noisy samples, the thrust hover - 0.02 N applied last (cached), and
    its last innovation, recomputed here from the written-out prediction."""
    if seed not in _BASES:
        base = VerticalKalman(P, DT, sigma_y=0.02)
        noisy_run(base, 119, seed=seed)
        x_prev, u_prev = base.x, P.hover_thrust + 0.01 * math.sin(0.3 * 118)
        y = 1.0 + 0.02 * np.random.default_rng(seed + 1000).standard_normal()
        base.update(y)
        assert base.fault == "ok"
        base.record_applied(P.hover_thrust - 0.02)
        _BASES[seed] = (base, y - prediction(x_prev, u_prev)[0])
    return _BASES[seed]


@settings(max_examples=100, deadline=None)
@given(
    exponent=st.floats(min_value=-1.0, max_value=300.0),
    sign=st.sampled_from([-1.0, 1.0]),
    seed=st.integers(0, 3),
)
@example(exponent=-1.0, sign=1.0, seed=0)  # inside the gate
@example(exponent=math.log10(0.16), sign=-1.0, seed=1)  # between the gate and twice it: a jump
@example(exponent=6.0, sign=1.0, seed=2)  # SCENARIOS["spike"]'s size: a jump
@example(exponent=150.0, sign=-1.0, seed=3)  # not a reading at all
def test_a_single_spike_moves_the_estimate_by_at_most_k_threshold(exponent, sign, seed) -> None:
    """A spike of 0.1 m .. 1e300 m of either sign: the altitude estimate ends within
    K_h·threshold of the model prediction (not at all for a jump — beyond twice the gate, or
    the innovation moved by more than the gate since the last sample — or a reading of 1e100
    or more); the rate and force move by at most K·threshold when the innovation is clipped.
    The next clean reading is accepted again."""
    base, nu_prev = _spike_base(seed)
    est = copy.deepcopy(base)
    p = prediction(est.x, P.hover_thrust - 0.02)
    size = sign * 10.0**exponent
    y = 1.0 + size
    est.update(y)
    thr, K = est.threshold, est.K
    nu = y - p[0]
    assert abs(est.altitude - p[0]) <= abs(K[0]) * thr * (1 + 1e-12) + 1e-15
    if not abs(y) < 1e100 or abs(nu) > 2 * thr or (abs(nu) > thr and abs(nu - nu_prev) > thr):
        assert est.altitude == pytest.approx(p[0], rel=1e-15, abs=1e-15)
        assert est.fault in ("invalid", "outlier")
    elif abs(nu) > thr:
        assert est.fault == "outlier"
        np.testing.assert_allclose(est.x, p + K * thr * np.sign(nu), rtol=1e-12, atol=1e-15)
    else:
        np.testing.assert_allclose(est.x, p + K * nu, rtol=1e-12, atol=1e-15)
    est.record_applied(P.hover_thrust)
    est.update(1.0 + 0.003)
    assert est.fault == "ok"


@pytest.mark.parametrize("resync_samples", [1, 4, 8])
def test_resync_after_consecutive_outliers(resync_samples: int) -> None:
    """A 1 m bias steps in (a jump far beyond twice the gate): the first resync_samples - 1
    readings are outliers flown on the model, the next resets ĥ to y exactly and keeps the
    predicted rate and force."""
    est = VerticalKalman(P, DT, sigma_y=0.02, resync_samples=resync_samples)
    noisy_run(est, 150, seed=7)
    est.record_applied(P.hover_thrust)
    rng = np.random.default_rng(99)
    faults = []
    for _ in range(resync_samples):
        x_prev, u_prev = est.x, P.hover_thrust
        y = 2.0 + 0.02 * rng.standard_normal()
        out = est.update(y)
        faults.append(est.fault)
        est.record_applied(P.hover_thrust)
    assert faults == ["outlier"] * (resync_samples - 1) + ["resync"]
    assert out == y
    assert est.altitude == y
    p = prediction(x_prev, u_prev)
    # the jump the cascade re-references to: the reading against the written-out prediction
    assert est.resync_shift == pytest.approx(y - p[0], rel=1e-12)
    if resync_samples > 1:  # a jump's run keeps predicting the rate and force
        np.testing.assert_allclose(est.x[1:], p[1:], rtol=1e-12, atol=1e-14)
    assert est.counts["resync"] == 1
    assert not est.faulty
    # the sensor is believed again: the next reading near 2 m is accepted
    est.update(2.0 + 0.001)
    assert est.fault == "ok"


def test_a_gradual_crossing_is_followed_and_a_sudden_one_is_not() -> None:
    """Noise free at hover, the readings leave the prediction at thr/4 per sample (a plant
    change seen through the sensor): the first sample outside the gate is clipped, the state
    moving by K·thr exactly. The same crossing in one sample, from inside the gate to between
    one and two gates (a drift's end, a bias smaller than twice the gate), is flown on the
    model: the estimate is the written-out prediction. Neither has a resync shift."""
    for sudden in (False, True):
        est = VerticalKalman(P, DT, sigma_y=0.02)
        est.update(1.0)
        thr, K = est.threshold, est.K
        offset = 0.0
        for k in range(200):
            x_prev = est.x
            p = prediction(x_prev, P.hover_thrust)
            offset = (1.5 * thr if k >= 5 else 0.0) if sudden else offset + thr / 4.0
            y = p[0] + offset
            est.update(y)
            est.record_applied(P.hover_thrust)
            if abs(y - p[0]) > thr:
                break
            assert est.fault == "ok"
        assert est.fault == "outlier"
        assert est.resync_shift == 0.0
        expected = p if sudden else p + K * thr
        np.testing.assert_allclose(est.x, expected, rtol=1e-12, atol=1e-15)


def test_a_jump_keeps_the_momentum_and_a_dropout_restarts_from_the_averages() -> None:
    """While moving (a noisy climb at 0.5 m/s): a jump's outlier is the written-out
    prediction of the whole state, rate and force included (a run of at most resync_samples
    samples: the momentum is kept); a NaN reading keeps the altitude prediction but restarts
    the rate from its 1 s average (a fault that can last seconds), here well below 0.5 m/s."""
    est = VerticalKalman(P, DT, sigma_y=0.01)
    rng = np.random.default_rng(3)
    for k in range(30):  # the average of the rate still far below the rate
        est.update(1.0 + 0.5 * k * DT + 0.01 * rng.standard_normal())
        est.record_applied(P.hover_thrust)
    x_prev = est.x
    jumped = copy.deepcopy(est)
    jumped.update(x_prev[0] + 5.0)
    assert jumped.fault == "outlier"
    np.testing.assert_allclose(jumped.x, prediction(x_prev, P.hover_thrust), rtol=1e-12)
    est.update(math.nan)
    assert est.fault == "invalid"
    assert est.altitude == pytest.approx(prediction(x_prev, P.hover_thrust)[0], rel=1e-12)
    assert abs(est.rate) < 0.5 * abs(x_prev[1])


# --------------------------------------------------------------------------- with_mass


@settings(max_examples=15, deadline=None)
@given(mass=st.floats(min_value=0.3, max_value=2.0))
def test_with_mass_is_a_fresh_filter_with_the_force_carried(mass: float) -> None:
    est = VerticalKalman(P, DT, sigma_y=0.03, force_rate=0.07, force_rate_fast=0.3)
    noisy_run(est, 60, seed=1, sigma=0.03)
    before = est.x
    new = est.with_mass(mass)
    fresh = VerticalKalman(
        replace(P, mass=mass), DT, sigma_y=0.03, force_rate=0.07, force_rate_fast=0.3
    )
    np.testing.assert_allclose(new.K, fresh.K, rtol=1e-12, atol=0)
    np.testing.assert_allclose(new.K_fast, fresh.K_fast, rtol=1e-12, atol=0)
    np.testing.assert_allclose(new.A, force_model(mass, DT)[0], rtol=1e-15, atol=0)
    assert new.threshold == pytest.approx(fresh.threshold, rel=1e-12)
    expected = before + np.array([0.0, 0.0, (mass - P.mass) * P.gravity])
    np.testing.assert_allclose(new.x, expected, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(est.x, before)  # pure: self unchanged
    assert est.params.mass == P.mass


def test_with_mass_keeps_a_balanced_state_balanced() -> None:
    """Thrust u and force F in balance under m (u - m g + F = 0): under m' the carried force
    F' = F + (m' - m) g balances too, so the predicted acceleration stays 0."""
    est = VerticalKalman(P, DT)
    u = P.hover_thrust + 0.7
    est.reset(1.0)
    est._x = [1.0, 0.2, P.hover_thrust - u]
    est.record_applied(u)
    new = est.with_mass(0.9)
    for f in (est, new):
        x = f.x
        p = prediction(x, u, mass=f.params.mass)
        np.testing.assert_allclose(p[1], 0.2, rtol=0, atol=1e-15)
        np.testing.assert_allclose(p[0], 1.0 + 0.2 * DT, rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf, "0.02", None])
def test_bad_sigma_y_names_the_field(bad) -> None:
    with pytest.raises(ProblemError, match="sigma_y"):
        VerticalKalman(P, DT, sigma_y=bad)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("force_rate", 0.0),
        ("force_rate", math.nan),
        ("force_rate_fast", 0.01),  # below force_rate = 0.05
        ("dt", 0.0),
        ("gate", 0.5),
        ("stuck_samples", 1),
        ("resync_samples", 0),
        ("rate_noise", -0.1),
    ],
)
def test_bad_options_name_the_field(field: str, value) -> None:
    kwargs = {"dt": DT, field: value}
    with pytest.raises(ProblemError, match=field):
        VerticalKalman(P, **kwargs)


def test_with_mass_rejects_a_bad_mass() -> None:
    est = VerticalKalman(P, DT)
    for bad in (0.0, -0.5, math.nan, math.inf):
        with pytest.raises(ProblemError, match="mass"):
            est.with_mass(bad)


@settings(max_examples=25, deadline=None)
@given(
    mass=st.floats(0.3, 3.0),
    force=st.floats(-2.0, 2.0),
    dt=st.sampled_from([0.025, 0.01, 1e-3]),
)
def test_a_refreshed_filter_model_is_casadis_relinearisation_at_the_estimate(
    mass: float, force: float, dt: float
) -> None:
    """What a refresh swaps in (``with_mass``: the closed form the C step repeats bitwise) is
    the quadrotor re-linearised by CasADi at the estimated mass and force: eqs (1)-(2)'s
    Jacobians at hover (:func:`admc.models.quadrotor.linearize`, and ``casadi.jacobian`` of the
    same ODE in the force parameter), the altitude channel h = -z, F entering as a state,
    discretised by scipy's matrix exponential (ZOH)."""
    import casadi as ca
    from scipy.linalg import expm

    from admc.models.quadrotor.equations import hover_input, hover_state, linearize, ode
    from admc.models.quadrotor.params import IVZ, IZ, NP, NU, NX

    lin = linearize(P, mass=mass, disturbance=force)
    x, u, p = ca.SX.sym("x", NX), ca.SX.sym("u", NU), ca.SX.sym("p", NP)
    dfdp = ca.Function("dfdp", [x, u, p], [ca.jacobian(ode(x, u, p, P), p)])
    x0, u0 = hover_state(), hover_input(P, mass=mass, disturbance=force)
    d_force = float(np.asarray(dfdp(x0, u0, [mass, force]))[IVZ, 1])
    # h = -z, v = -vz: the channel's rows from the z rows, signs flipped twice on h and v
    Ac = np.array(
        [
            [lin.A[IZ, IZ], lin.A[IZ, IVZ], 0.0],
            [lin.A[IVZ, IZ], lin.A[IVZ, IVZ], -d_force],
            [0.0, 0.0, 0.0],
        ]
    )
    Bc = np.array([0.0, -lin.B[IVZ, 0], 0.0])
    aug = np.zeros((4, 4))
    aug[:3, :3], aug[:3, 3] = Ac * dt, Bc * dt
    zoh = expm(aug)
    refreshed = VerticalKalman(P, DT if dt == 0.025 else dt).with_mass(mass)
    np.testing.assert_allclose(refreshed.A, zoh[:3, :3], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(refreshed.B, zoh[:3, 3], rtol=1e-12, atol=1e-15)
