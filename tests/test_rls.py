"""Tests of admc.estimation.rls against independent references.

References: the exponentially weighted, regularised least squares (the cost of eq. (12) plus
the prior of eqs. (13)-(14)) solved by SVD and from its normal equations; the paper's
eqs. (9)-(11) and the textbook forgetting-factor recursion implemented densely; batch least
squares; the true parameters of the paper's ARX model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from admc.estimation.rls import (
    PAPER_ARX_THETA0,
    PAPER_LAMBDA,
    PAPER_RHO,
    RLS,
)
from admc.exceptions import ProblemError
from admc.models.arx import ARXRegressor, arx_regressors

#: The paper's identified model, eqs. (6)-(7): theta = [a1, a2, b1].
THETA_PAPER = np.array([-1.811, 0.8147, 0.0044])


def weighted_ls(Phi, Y, lam, rho, theta0):
    """argmin sum lam^(k-i) (y_i - phi_i' th)^2 + lam^k (th - th0)' P0^-1 (th - th0), P0 = rho I.

    Solved from the normal equations with numpy.linalg.solve. Returns the minimiser, P_k (the
    inverse normal matrix) and the normal matrix's condition number, which bounds this
    oracle's own relative error (~cond * eps: it reaches 5e-10 when k < n and rho = 1e6).
    """
    k, n = Phi.shape
    w = lam ** (k - 1 - np.arange(k))
    reg = lam**k / rho
    normal = (Phi * w[:, None]).T @ Phi + reg * np.eye(n)
    rhs = (Phi * w[:, None]).T @ Y + reg * theta0
    return np.linalg.solve(normal, rhs), np.linalg.solve(normal, np.eye(n)), np.linalg.cond(normal)


def weighted_ls_stacked(Phi, Y, lam, rho, theta0):
    """The same minimiser as an ordinary least-squares problem on stacked weighted rows.

    [sqrt(w_i) phi_i'; sqrt(lam^k / rho) I] th ~ [sqrt(w_i) y_i; sqrt(lam^k / rho) th0], solved
    by SVD (numpy.linalg.lstsq), which does not square the condition number. Returns the
    minimiser and P_k = V diag(1/s^2) V'. Agrees with exact rational arithmetic to ~5e-15.
    """
    k, n = Phi.shape
    sw = np.sqrt(lam ** (k - 1 - np.arange(k)))
    sr = math.sqrt(lam**k / rho)
    A = np.vstack([Phi * sw[:, None], sr * np.eye(n)])
    b = np.r_[Y * sw, sr * np.asarray(theta0)]
    theta = np.linalg.lstsq(A, b, rcond=None)[0]
    _, sv, vt = np.linalg.svd(A, full_matrices=False)
    return theta, (vt.T / sv**2) @ vt


def paper_eqs_9_11(Phi, Y, rho, theta0):
    """The paper's eqs. (9)-(11) verbatim (no forgetting), with P(0) = rho I."""
    n = Phi.shape[1]
    P = rho * np.eye(n)
    th = np.array(theta0, dtype=float)
    for phi, y in zip(Phi, Y, strict=True):
        eps = y - th @ phi  # (11)
        P = P - np.outer(P @ phi, phi @ P) / (1.0 + phi @ P @ phi)  # (10)
        th = th + P @ phi * eps  # (9)
    return th


def simulate_arx(theta, u, y_init=(0.0, 0.0), noise=None):
    """y(k) = -a1 y(k-1) - a2 y(k-2) + b1 u(k-1) (+ noise), eqs. (3)-(7)."""
    a1, a2, b1 = theta
    y = np.zeros(u.size)
    y1, y2, u1 = y_init[0], y_init[1], 0.0
    for k in range(u.size):
        y[k] = -a1 * y1 - a2 * y2 + b1 * u1 + (0.0 if noise is None else noise[k])
        y2, y1, u1 = y1, y[k], u[k]
    return y


def prbs(n, hold, rng):
    """A +-1 pseudo-random binary sequence with each level held ``hold`` samples."""
    return np.repeat(rng.choice([-1.0, 1.0], size=-(-n // hold)), hold)[:n]


def run(rls, Phi, Y):
    for phi, y in zip(Phi, Y, strict=True):
        rls.update(phi, y)
    return rls.theta


def assert_spd(P):
    assert_array_equal(P, P.T)  # symmetrised every step: exactly symmetric
    assert np.isfinite(P).all()
    assert np.linalg.eigvalsh(P).min() > 0.0


# -- the oracle --------------------------------------------------------------------------------


@settings(max_examples=150, deadline=None)
@given(
    n=st.integers(1, 5),
    k=st.integers(1, 200),
    lam=st.floats(0.9, 1.0),
    log_rho=st.floats(-2.0, 6.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_equals_weighted_least_squares(n, k, lam, log_rho, seed):
    rng = np.random.default_rng(seed)
    rho = 10.0**log_rho
    theta0 = rng.standard_normal(n)
    Phi = rng.standard_normal((k, n))
    Y = Phi @ rng.standard_normal(n) + rng.standard_normal(k)
    rls = RLS(n, lam, rho, theta0)
    run(rls, Phi, Y)
    # Precondition of exactness: the safeguard never acted.
    assert rls.n_bounded == 0 and rls.n_rejected == 0 and rls.n_updates == k
    # Against the accurate (SVD) oracle: the brief asks 1e-9; the UD update reaches ~1e-13
    # (worst of 3000 random cases at n = 5, rho = 1e6: 6.8e-14), so check 1e-10.
    theta_ref, P_ref = weighted_ls_stacked(Phi, Y, lam, rho, theta0)
    scale = np.abs(theta_ref).max()
    assert_allclose(rls.theta, theta_ref, rtol=1e-10, atol=1e-10 * scale, equal_nan=False)
    assert_allclose(rls.P, P_ref, rtol=0, atol=1e-10 * np.abs(P_ref).max(), equal_nan=False)
    assert rls.trace_P == pytest.approx(np.trace(rls.P), rel=1e-13)
    # Against numpy.linalg.solve of the normal equations, within that oracle's own error.
    theta_ne, _, cond = weighted_ls(Phi, Y, lam, rho, theta0)
    tol = max(1e-9, 100 * cond * np.finfo(float).eps)
    assert_allclose(rls.theta, theta_ne, rtol=tol, atol=tol * scale, equal_nan=False)


def test_paper_tuning_on_arx_data_equals_weighted_least_squares():
    rng = np.random.default_rng(1)
    u = prbs(300, 5, rng)
    y = simulate_arx(THETA_PAPER, u, noise=1e-3 * rng.standard_normal(u.size))
    Phi, Y = arx_regressors(u, y, 2, 1)
    rls = RLS.paper_arx()
    run(rls, Phi, Y)
    theta_ref, _ = weighted_ls_stacked(Phi, Y, PAPER_LAMBDA, PAPER_RHO, PAPER_ARX_THETA0)
    assert rls.n_bounded == 0
    assert_allclose(rls.theta, theta_ref, rtol=1e-9, atol=0, equal_nan=False)


def test_lambda_one_is_the_papers_eqs_9_to_11():
    rng = np.random.default_rng(2)
    Phi = rng.standard_normal((50, 3))
    Y = rng.standard_normal(50)
    theta0 = [0.5, -1.0, 2.0]
    rls = RLS(3, lam=1.0, rho=1e3, theta0=theta0)
    assert_allclose(run(rls, Phi, Y), paper_eqs_9_11(Phi, Y, 1e3, theta0), rtol=1e-9, atol=1e-12)


def test_textbook_forgetting_form():
    """P+ = [P - P phi phi' P / (lam + phi' P phi)] / lam, theta+ = theta + P+ phi eps."""
    rng = np.random.default_rng(3)
    lam, rho = 0.95, 100.0
    P, th = rho * np.eye(4), np.zeros(4)
    rls = RLS(4, lam, rho)
    for _ in range(100):
        phi, y = rng.standard_normal(4), rng.standard_normal()
        eps = y - phi @ th
        P = (P - np.outer(P @ phi, phi @ P) / (lam + phi @ P @ phi)) / lam
        th = th + P @ phi * eps
        rls.update(phi, y)
    assert_allclose(rls.theta, th, rtol=1e-9, atol=1e-12)
    assert_allclose(rls.P, P, rtol=1e-9, atol=1e-12)


# -- safeguards --------------------------------------------------------------------------------


def test_zero_excitation_keeps_P_bounded_for_1e5_steps():
    rls = RLS(3, theta0=[0.1, 0.2, 0.3])
    zero = np.zeros(3)
    for i in range(100_000):
        rls.update(zero, 1.0)
        if i % 20_000 == 0:
            assert_spd(rls.P)
    assert_spd(rls.P)
    assert rls.trace_P <= rls.trace_max * (1 + 1e-12)  # up to rounding
    assert rls.trace_P > 0.99 * rls.trace_max  # it did wind up, to the bound and no further
    assert_array_equal(rls.theta, [0.1, 0.2, 0.3])  # phi = 0 carries no information
    assert rls.n_updates == 100_000 and rls.n_rejected == 0


def test_textbook_rls_overflows_under_zero_excitation():
    """The pitfall the bound prevents: tr P ~ n rho lam^-k passes 1e308 after ~2.3e4 steps."""
    rls = RLS(3, trace_max=math.inf)
    zero = np.zeros(3)
    for _ in range(24_000):
        rls.update(zero, 1.0)
    assert rls.trace_P > 1e300
    assert rls.n_rejected > 0  # the overflowing steps were rejected, state kept finite
    assert np.isfinite(rls.P).all()


def test_one_direction_excitation_keeps_P_bounded_for_1e5_steps():
    rng = np.random.default_rng(4)
    v = np.array([-1.0, -1.0, 0.84])  # hover: phi = [-y, -y, u] stays along one direction
    theta_true = np.array([0.3, -0.2, 1.5])
    rls = RLS(3)
    for i in range(100_000):
        phi = (1.0 + 0.1 * rng.standard_normal()) * v
        rls.update(phi, phi @ theta_true + 1e-3 * rng.standard_normal())
        if i % 20_000 == 0:
            assert_spd(rls.P)
            assert rls.trace_P <= rls.trace_max * (1 + 1e-12)  # up to rounding
    assert_spd(rls.P)
    assert rls.trace_P <= rls.trace_max * (1 + 1e-12)  # up to rounding
    assert np.isfinite(rls.theta).all()
    assert np.linalg.norm(rls.theta) < 10.0
    # The excited direction is learnt; the others are not (and must not blow up).
    assert abs(v @ rls.theta - v @ theta_true) < 1e-3


def test_excitation_burst_after_long_hover():
    """12.5 min of exact hover at 40 Hz (3e4 steps; textbook P overflows at ~2.3e4), then PRBS."""
    rng = np.random.default_rng(5)
    a1, a2, b1 = THETA_PAPER
    y_eq, u_eq = 1.0, (1.0 + a1 + a2) / b1  # A(1) y = B(1) u
    guarded = RLS.paper_arx()
    textbook = RLS.paper_arx(trace_max=math.inf)
    phi_hover = np.array([-y_eq, -y_eq, u_eq])
    for _ in range(30_000):
        guarded.update(phi_hover, y_eq)
        textbook.update(phi_hover, y_eq)
    assert textbook.n_rejected > 0  # textbook P overflowed during the hover
    assert guarded.n_rejected == 0
    assert_spd(guarded.P)

    u = u_eq + prbs(400, 5, rng)
    y = simulate_arx(THETA_PAPER, u - u_eq, y_init=(0.0, 0.0)) + y_eq
    reg = ARXRegressor(2, 1, y_init=y_eq, u_init=u_eq)
    largest = 0.0
    for yk, uk in zip(y, u, strict=True):
        theta = guarded.update(reg.phi(), yk)
        largest = max(largest, float(np.abs(theta).max()))
        reg.push(yk, uk)
    assert largest < 5.0  # |theta_true| <= 1.811: the burst does not throw theta away
    assert_allclose(guarded.theta, THETA_PAPER, rtol=0, atol=1e-6)
    assert np.abs(textbook.theta - THETA_PAPER).max() > 0.1  # dead: every sample rejected


def test_non_finite_samples_are_rejected_and_counted():
    rng = np.random.default_rng(6)
    rls = RLS(3)
    for _ in range(10):
        rls.update(rng.standard_normal(3), rng.standard_normal())
    theta, P = rls.theta.copy(), rls.P.copy()
    bad = [
        ([np.nan, 0.0, 1.0], 1.0),
        ([1.0, np.inf, 1.0], 1.0),
        ([1.0, 2.0, -np.inf], 1.0),
        ([1.0, 2.0, 3.0], np.nan),
        ([1.0, 2.0, 3.0], -np.inf),
        ([1e200, 0.0, 0.0], 1.0),  # finite but |phi|^2 overflows
    ]
    for phi, y in bad:
        out = rls.update(phi, y)
        assert_array_equal(out, theta)
    assert rls.n_rejected == len(bad)
    assert rls.n_updates == 10
    assert_array_equal(rls.theta, theta)
    assert_array_equal(rls.P, P)
    rls.update([1.0, 0.0, 0.0], 0.5)  # and it carries on
    assert rls.n_updates == 11


def test_returned_estimates_are_read_only_snapshots():
    rls = RLS(2)
    first = rls.update([1.0, 0.0], 1.0)
    kept = first.copy()
    rls.update([0.0, 1.0], 2.0)
    assert_array_equal(first, kept)
    with pytest.raises(ValueError):
        first[0] = 5.0
    with pytest.raises(ValueError):
        rls.P[0, 0] = 5.0


# -- identification ----------------------------------------------------------------------------


def test_identifies_paper_arx_from_noise_free_prbs():
    rng = np.random.default_rng(7)
    u = prbs(600, 4, rng)
    y = simulate_arx(THETA_PAPER, u)
    rls = RLS.paper_arx()
    reg = ARXRegressor(2, 1)
    for yk, uk in zip(y, u, strict=True):
        rls.update(reg.phi(), yk)
        reg.push(yk, uk)
    assert_allclose(rls.theta, THETA_PAPER, rtol=0, atol=1e-6)
    # Batch least squares on the same record, as a cross-check of the regressors.
    Phi, Y = arx_regressors(u, y, 2, 1)
    assert_allclose(np.linalg.lstsq(Phi, Y, rcond=None)[0], THETA_PAPER, rtol=0, atol=1e-10)


def test_tracks_a_slowly_varying_parameter():
    rng = np.random.default_rng(8)
    n_steps = 4000
    k = np.arange(n_steps)
    theta_t = np.column_stack([1.0 + 0.5 * np.sin(2 * np.pi * k / 2000), np.full(n_steps, -0.5)])
    Phi = rng.standard_normal((n_steps, 2))
    Y = np.einsum("ij,ij->i", Phi, theta_t) + 1e-3 * rng.standard_normal(n_steps)
    err = {}
    for lam in (0.95, 1.0):
        rls = RLS(2, lam=lam, rho=100.0)
        est = np.array([rls.update(p, y) for p, y in zip(Phi, Y, strict=True)])
        err[lam] = np.abs(est[500:] - theta_t[500:]).max()
    # Lag ~ drift rate x memory = (0.5 * 2pi / 2000) / (1 - 0.95) ~ 0.03.
    assert err[0.95] < 0.06
    assert err[1.0] > 0.3  # growing memory cannot follow


# -- regressors --------------------------------------------------------------------------------


def test_arx_regressor_matches_definition_and_batch():
    rng = np.random.default_rng(9)
    u, y = rng.standard_normal(20), rng.standard_normal(20)
    na, nb = 2, 3
    reg = ARXRegressor(na, nb)
    rows = []
    for k in range(20):
        rows.append(reg.phi())
        reg.push(y[k], u[k])
    rows = np.array(rows)
    k = 7
    assert_array_equal(rows[k], [-y[6], -y[5], u[6], u[5], u[4]])
    assert_array_equal(rows[0], np.zeros(5))  # zero initial past
    Phi, Y = arx_regressors(u, y, na, nb)
    assert Phi.shape == (17, 5) and Y.shape == (17,)
    assert_array_equal(Phi, rows[3:])
    assert_array_equal(Y, y[3:])


@pytest.mark.parametrize(("na", "nb"), [(0, 1), (1, 0), (3, 1), (1, 4)])
def test_arx_orders(na, nb):
    rng = np.random.default_rng(10)
    u, y = rng.standard_normal(12), rng.standard_normal(12)
    reg = ARXRegressor(na, nb, y_init=2.0, u_init=-1.0)
    assert_array_equal(reg.phi(), [-2.0] * na + [-1.0] * nb)
    for k in range(12):
        reg.push(y[k], u[k])
    Phi, _ = arx_regressors(u, y, na, nb)
    assert_array_equal(reg.phi()[: na + nb], np.r_[-y[::-1][:na], u[::-1][:nb]])
    assert Phi.shape == (12 - max(na, nb), na + nb)


# -- validation --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_params": 0}, "n_params"),
        ({"n_params": 2.0}, "n_params"),
        ({"n_params": True}, "n_params"),
        ({"lam": 0.0}, "lam"),
        ({"lam": 1.0000001}, "lam"),
        ({"lam": math.nan}, "lam"),
        ({"lam": "0.9"}, "lam"),
        ({"rho": 0.0}, "rho"),
        ({"rho": -1.0}, "rho"),
        ({"rho": math.inf}, "rho"),
        ({"rho": math.nan}, "rho"),
        ({"theta0": [1.0, 2.0]}, "theta0"),
        ({"theta0": [1.0, math.nan, 0.0]}, "theta0"),
        ({"theta0": "abc"}, "theta0"),
        ({"trace_max": 1e6}, "trace_max"),  # < tr(P0) = 3e6
        ({"trace_max": math.nan}, "trace_max"),
    ],
)
def test_bad_constructor_input_names_the_field(kwargs, field):
    args = {"n_params": 3, **kwargs}
    with pytest.raises(ProblemError, match=field):
        RLS(**args)


def test_bad_phi_shape_names_phi():
    with pytest.raises(ProblemError, match="phi"):
        RLS(3).update([1.0, 2.0], 1.0)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: ARXRegressor(0, 0), "na"),
        (lambda: ARXRegressor(-1, 1), "na"),
        (lambda: ARXRegressor(1, 1.5), "nb"),
        (lambda: ARXRegressor(1, 1, y_init=math.nan), "y_init"),
        (lambda: arx_regressors([1.0, 2.0], [1.0, 2.0, 3.0], 1, 1), "u, y"),
        (lambda: arx_regressors([1.0, math.nan, 3.0], [1.0, 2.0, 3.0], 1, 1), "u"),
        (lambda: arx_regressors([1.0, 2.0, 3.0], [1.0, math.inf, 3.0], 1, 1), "y"),
        (lambda: arx_regressors([1.0, 2.0], [1.0, 2.0], 2, 1), "y"),
        (lambda: arx_regressors(np.ones((3, 2)), np.ones(3), 1, 1), "u"),
    ],
)
def test_bad_regressor_input_names_the_field(call, field):
    with pytest.raises(ProblemError, match=field):
        call()


def test_default_bound_exceeds_initial_trace():
    for n, lam, rho in [(3, 0.97, 1e6), (5, 0.5, 1e-2), (1, 1.0, 1e9)]:
        rls = RLS(n, lam, rho)
        assert rls.trace_max >= n * rho / lam
        assert rls.trace_P == n * rho
