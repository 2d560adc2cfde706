"""Independent references for the QP-layer tests, and tests that the references are sound.

The oracle is cvxpy + Clarabel, posed from the raw data (equality rows as ``==``, finite sides
as ``>=``/``<=``), not through :mod:`solvers`. KKT residuals are computed here from the
definitions, not with the code under test.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers

#: Accuracy of the oracle itself on ``x`` (relative to ``max(1, |x|)``): Clarabel is an
#: interior-point method, so tighter comparisons rest on the KKT conditions instead.
ORACLE_X_TOL = 1e-6
#: And on the objective (relative to ``1 + |f|``).
ORACLE_F_TOL = 1e-8
#: Backends compared with the oracle (everything that works here except the constraint-free one).
QP_BACKENDS = [name for name in solvers.available() if name != "unconstrained"]

_ORACLE_CACHE: dict[bytes, tuple[np.ndarray, float, np.ndarray]] = {}


def make_qp(
    rng: np.random.Generator, n: int, m: int, eps: float = 0.5, unit_rows: bool = False
) -> solvers.QP:
    """A feasible QP: ``P = M'M + eps I``, bounds around a known point ``x0``.

    Each row is two-sided, lower-only, upper-only, an equality (at most ``n`` of them, so
    that they are independent) or free (both sides infinite). With ``unit_rows`` some rows of
    ``A`` are unit vectors (DAQP's simple bounds).
    """
    M = rng.uniform(-2, 2, (n, n))
    P = M.T @ M + eps * np.eye(n)
    P = 0.5 * (P + P.T)
    q = rng.uniform(-5, 5, n)
    A = rng.uniform(-2, 2, (m, n))
    if unit_rows and m:
        for i in rng.choice(m, size=min(m, n), replace=False):
            A[i] = 0.0
            A[i, rng.integers(n)] = 1.0
    x0 = rng.uniform(-2, 2, n)
    ax = A @ x0
    lo = ax - rng.uniform(0.01, 2, m)
    up = ax + rng.uniform(0.01, 2, m)
    kind = rng.integers(0, 5, m)
    kind[np.flatnonzero(kind == 3)[n:]] = 0
    lo[kind == 1] = -np.inf
    up[kind == 2] = np.inf
    lo[kind == 3] = up[kind == 3] = ax[kind == 3]
    lo[kind == 4], up[kind == 4] = -np.inf, np.inf
    return solvers.QP(P, q, A, lo, up)


@st.composite
def feasible_qps(draw: st.DrawFn, unit_rows: bool = False) -> solvers.QP:
    """Hypothesis strategy: n in 1..8, m in 0..12, eps in [0.1, 1], some rows infinite."""
    n = draw(st.integers(1, 8))
    m = draw(st.integers(0, 12))
    eps = draw(st.floats(0.1, 1.0))
    seed = draw(st.integers(0, 2**32 - 1))
    return make_qp(np.random.default_rng(seed), n, m, eps, unit_rows)


def oracle(qp: solvers.QP) -> tuple[np.ndarray, float, np.ndarray]:
    """``(x, objective, y)`` by cvxpy + Clarabel; ``y`` in OSQP's sign convention."""
    key = b"".join(np.ascontiguousarray(a).tobytes() for a in (qp.P, qp.q, qp.A, qp.l, qp.u))
    key += repr((qp.n, qp.m)).encode()
    if key in _ORACLE_CACHE:
        return _ORACLE_CACHE[key]
    import cvxpy as cp

    x = cp.Variable(qp.n)
    eq = qp.l == qp.u
    lo = np.isfinite(qp.l) & ~eq
    up = np.isfinite(qp.u) & ~eq
    cons = []
    if eq.any():
        cons.append(qp.A[eq] @ x == qp.l[eq])
    if lo.any():
        cons.append(qp.A[lo] @ x >= qp.l[lo])
    if up.any():
        cons.append(qp.A[up] @ x <= qp.u[up])
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(qp.P)) + qp.q @ x), cons)
    for tol in (1e-10, 1e-9, 1e-8):
        try:
            prob.solve(solver=cp.CLARABEL, tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol)
        except cp.error.SolverError:
            continue
        if prob.status == cp.OPTIMAL:
            break
    assert prob.status == cp.OPTIMAL, prob.status
    y = np.zeros(qp.m)
    k = 0
    if eq.any():
        y[eq] = np.asarray(cons[k].dual_value).ravel()
        k += 1
    if lo.any():
        y[lo] -= np.asarray(cons[k].dual_value).ravel()
        k += 1
    if up.any():
        y[up] += np.asarray(cons[k].dual_value).ravel()
    out = (np.asarray(x.value, dtype=np.float64), float(prob.value), y)
    _ORACLE_CACHE[key] = out
    return out


def kkt(qp: solvers.QP, x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Scaled KKT residuals of ``(x, y)`` for ``l <= Ax <= u`` (OSQP's sign convention).

    stationarity ``|Px + q + A'y|``, primal ``max(l - Ax, Ax - u, 0)``, dual sign (a positive
    ``y_i`` needs a finite ``u_i``, a negative one a finite ``l_i``), complementarity
    ``y⁺(u - Ax)`` and ``y⁻(Ax - l)``; each divided by a natural scale.
    """
    ax = qp.A @ x
    aty = qp.A.T @ y
    px = qp.P @ x
    scale = 1.0 + max(np.abs(px).max(), np.abs(qp.q).max(), np.abs(aty).max(initial=0.0))
    bound = 1.0 + max(
        np.abs(qp.l[np.isfinite(qp.l)]).max(initial=0.0),
        np.abs(qp.u[np.isfinite(qp.u)]).max(initial=0.0),
    )
    ypos, yneg = np.maximum(y, 0.0), np.maximum(-y, 0.0)
    with np.errstate(invalid="ignore"):
        sign = max(
            ypos[~np.isfinite(qp.u)].max(initial=0.0), yneg[~np.isfinite(qp.l)].max(initial=0.0)
        )
        up = np.isfinite(qp.u)
        lo = np.isfinite(qp.l)
        comp = max(
            np.abs(ypos[up] * (qp.u[up] - ax[up])).max(initial=0.0),
            np.abs(yneg[lo] * (ax[lo] - qp.l[lo])).max(initial=0.0),
        )
    primal = max(0.0, (qp.l - ax).max(initial=0.0), (ax - qp.u).max(initial=0.0))
    ymax = 1.0 + np.abs(y).max(initial=0.0)
    return {
        "stationarity": float(np.abs(px + qp.q + aty).max() / scale),
        "primal": float(primal / bound),
        "dual_sign": float(sign / ymax),
        "complementarity": float(comp / (ymax * bound)),
    }


def primal_residual(qp: solvers.QP, x: np.ndarray) -> float:
    """``max(0, l - Ax, Ax - u)`` written out independently."""
    if qp.m == 0:
        return 0.0
    ax = qp.A @ x
    return float(max(0.0, np.max(qp.l - ax), np.max(ax - qp.u)))


# ---------------------------------------------------------------------------- the references


@settings(max_examples=25, deadline=None, derandomize=True)
@given(qp=feasible_qps())
def test_oracle_satisfies_kkt(qp: solvers.QP) -> None:
    x, f, y = oracle(qp)
    res = kkt(qp, x, y)
    assert max(res.values()) < 1e-6, res
    assert abs(f - (0.5 * x @ qp.P @ x + qp.q @ x)) <= 1e-9 * (1 + abs(f))


def test_oracle_on_a_hand_solved_qp() -> None:
    # min ½|x|² - x1 - x2  s.t. x1 + x2 <= 1: x = (½, ½), y = ½ (upper bound active)
    qp = solvers.QP(np.eye(2), -np.ones(2), np.ones((1, 2)), [-np.inf], [1.0])
    x, f, y = oracle(qp)
    np.testing.assert_allclose(x, [0.5, 0.5], rtol=0, atol=1e-8)
    np.testing.assert_allclose(y, [0.5], rtol=0, atol=1e-8)
    assert abs(f - (-0.75)) < 1e-8


def test_make_qp_is_feasible_and_convex() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        qp = make_qp(rng, int(rng.integers(1, 9)), int(rng.integers(0, 13)), unit_rows=True)
        assert np.linalg.eigvalsh(qp.P).min() > 0
        assert np.all(qp.l <= qp.u)
        assert int((qp.l == qp.u).sum()) <= qp.n
