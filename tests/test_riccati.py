"""The vertical filter's Riccati solver (:mod:`admc.estimation.riccati`) against SciPy's
``solve_discrete_are`` (a Schur-vector method: an independent algorithm) and against the
equation's residual; the C port (``admc_filter_riccati``) against the Python bitwise; the
filter's design (:class:`VerticalKalman`) against SciPy's gain."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_discrete_are

from admc.codegen.build import compiler
from admc.estimation.kalman import force_model
from admc.estimation.riccati import filter_riccati
from admc.estimation.vertical import VerticalKalman
from admc.models.quadrotor import QuadrotorParams

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")

#: the filter designs of the toolkit's range: mass, dt, q_v, q_F, sigma_y
designs = st.tuples(
    st.floats(0.2, 5.0),
    st.sampled_from([1e-4, 1e-3, 0.01, 0.025, 0.05]),
    st.sampled_from([0.0, 0.01, 0.1, 1.0]),
    st.floats(1e-3, 2.0),
    st.floats(1e-3, 0.2),
)


def _problem(mass: float, dt: float, qv: float, qf: float) -> tuple[np.ndarray, np.ndarray]:
    A, _, _ = force_model(mass, dt)
    return A, np.diag([0.0, qv * qv, qf * qf])


def _residual(A: np.ndarray, P: np.ndarray, Q: np.ndarray, r: float) -> float:
    c = P[:, 0]  # P C'
    rhs = A @ P @ A.T - np.outer(A @ c, A @ c) / (P[0, 0] + r) + Q
    return float(np.abs(rhs - P).max() / np.abs(P).max())


@settings(max_examples=150, deadline=None)
@given(designs)
def test_the_doubling_solves_the_filter_dare_as_scipy(design: tuple[float, ...]) -> None:
    mass, dt, qv, qf, sigma = design
    A, Q = _problem(mass, dt, qv, qf)
    r = sigma * sigma
    rows = filter_riccati(A.tolist(), (Q[0, 0], Q[1, 1], Q[2, 2]), r)
    assert rows is not None
    P = np.array(rows)
    reference = solve_discrete_are(A.T, np.array([[1.0], [0.0], [0.0]]), Q, np.array([[r]]))
    assert np.array_equal(P, P.T)  # kept exactly symmetric
    assert np.linalg.eigvalsh(P).min() > 0.0  # positive definite
    assert _residual(A, P, Q, r) < 1e-12
    # SciPy's own residual is up to ~1e-11 at dt = 1e-4 (its Schur vectors' rounding)
    assert np.abs(P - reference).max() <= 1e-9 * np.abs(reference).max()


def test_no_convergence_is_none() -> None:
    """An unobservable mode outside the unit circle (the force state growing, never measured
    through a zero coupling) has no stabilising solution: ``None``, not a number."""
    A = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.5]]
    assert filter_riccati(A, (0.0, 0.0, 1.0), 1e-4) is None
    assert filter_riccati([[float("nan")] * 3] * 3, (0.0, 0.0, 1.0), 1e-4) is None


@settings(max_examples=30, deadline=None)
@given(designs)
def test_the_filter_gain_is_scipys(design: tuple[float, ...]) -> None:
    """:class:`VerticalKalman`'s steady-state gain against the gain from SciPy's P."""
    mass, dt, qv, qf, sigma = design
    kf = VerticalKalman(
        QuadrotorParams(mass=mass),
        dt,
        sigma_y=sigma,
        force_rate=qf,
        force_rate_fast=max(qf, 0.4),
        rate_noise=qv,
    )
    A, Q = _problem(mass, dt, qv, qf)
    C = np.array([[1.0], [0.0], [0.0]])
    P = solve_discrete_are(A.T, C, Q, np.array([[sigma * sigma]]))
    K = P[:, 0] / (P[0, 0] + sigma * sigma)
    np.testing.assert_allclose(kf.K, K, rtol=1e-8, atol=0.0)
    assert kf.innovation_std == pytest.approx(np.sqrt(P[0, 0] + sigma * sigma), rel=1e-10)


@pytest.fixture(scope="module")
def c_riccati():
    """``admc_filter_riccati`` of the default ADMC's compiled library."""
    from admc.sim.c_cascade import compile_cascade
    from admc.sim.loops import admc_loop

    c = compile_cascade(admc_loop())
    if c is None:  # the build failed and said why (a warning line)
        pytest.skip("the C library did not build on this machine")
    return c._c.lib.admc_filter_riccati


@needs_cc
@settings(max_examples=150, deadline=None)
@given(designs)
def test_the_c_doubling_is_the_python_bitwise(c_riccati, design: tuple[float, ...]) -> None:
    mass, dt, qv, qf, sigma = design
    A, Q = _problem(mass, dt, qv, qf)
    q = (Q[0, 0], Q[1, 1], Q[2, 2])
    r = sigma * sigma
    expected = filter_riccati(A.tolist(), q, r)
    a_c = (ctypes.c_double * 9)(*A.ravel())
    q_c = (ctypes.c_double * 3)(*q)
    out = (ctypes.c_double * 9)()
    assert c_riccati(a_c, q_c, r, out) == 0
    assert expected is not None
    assert list(out) == [v for row in expected for v in row]


@needs_cc
def test_the_c_doubling_refuses_what_python_refuses(c_riccati) -> None:
    A = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.5]
    out = (ctypes.c_double * 9)()
    q = (ctypes.c_double * 3)(0.0, 0.0, 1.0)
    assert c_riccati((ctypes.c_double * 9)(*A), q, 1e-4, out) == -1
