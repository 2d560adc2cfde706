"""Shared fixtures and independent reference implementations for the tests.

The references here are written from the paper's equations with explicit loops, not with the
code under test, so that a test compares two independent derivations.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from scipy.signal import lfilter

# Hypothesis profiles (docs/reliability.md, "Fuzz suite"): "ci", the default, is derandomized so
# that a run is reproducible; "long" (HYPOTHESIS_PROFILE=long) is random and runs the fuzz
# suite's tests with 20 times their examples (tests/fuzz_strategies.py: ``examples``).
settings.register_profile("ci", derandomize=True, deadline=None)
settings.register_profile(
    "long",
    derandomize=False,
    deadline=None,
    max_examples=2000,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def arx_step_response(a: list[float], b: list[float], n: int) -> np.ndarray:
    """s(1)..s(n) by scipy's lfilter on a unit step (independent of CasADi)."""
    y = lfilter(np.r_[0.0, b], np.r_[1.0, a], np.ones(n + 1))
    return np.asarray(y[1:], dtype=np.float64)


def loop_dynamic_matrix(s: np.ndarray, p: int, c: int) -> np.ndarray:
    """Eq. (19)'s G by explicit loops."""
    G = np.zeros((p, c))
    for i in range(p):
        for j in range(c):
            if i >= j:
                G[i, j] = s[i - j]
    return G


def loop_reference(y: float, sp: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. (16) by an explicit loop."""
    out = np.empty(sp.size)
    prev = y
    for i, v in enumerate(sp):
        prev = alpha * prev + (1 - alpha) * v
        out[i] = prev
    return out


def cvxpy_dmc(s, p, c, r, y, f, sp, u_prev, alpha, cons) -> np.ndarray:
    """Eq. (15) under the thrust and slew bounds, posed in cvxpy and solved by Clarabel."""
    import cvxpy as cp

    G = loop_dynamic_matrix(np.asarray(s), p, c)
    y_ref = loop_reference(y, np.broadcast_to(np.asarray(sp, dtype=float), (p,)), alpha)
    du = cp.Variable(c)
    u = u_prev + cp.cumsum(du)
    constraints = []
    if np.isfinite(cons.u_min):
        constraints.append(u >= cons.u_min)
    if np.isfinite(cons.u_max):
        constraints.append(u <= cons.u_max)
    if np.isfinite(cons.du_min):
        constraints.append(du >= cons.du_min)
    if np.isfinite(cons.du_max):
        constraints.append(du <= cons.du_max)
    cost = cp.sum_squares(y_ref - np.asarray(f) - G @ du) + r * cp.sum_squares(du)
    prob = cp.Problem(cp.Minimize(cost), constraints)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == cp.OPTIMAL, prob.status
    return np.asarray(du.value, dtype=np.float64)


@pytest.fixture
def paper_step() -> np.ndarray:
    """The paper's ARX, eqs (6)-(7), step response by lfilter (200 samples)."""
    return arx_step_response([-1.811, 0.8147], [0.0044], 200)
