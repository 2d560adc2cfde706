"""solve_trusted: the unvalidated hot path returns what update() + solve() returns."""

from __future__ import annotations

import numpy as np
import pytest

import solvers

NAMES = ["osqp", "daqp", "unconstrained", "casadi:qpoases"]


def _qp(rng: np.random.Generator, n: int = 5) -> solvers.QP:
    M = rng.normal(size=(n, n))
    A = np.vstack([np.tril(np.ones((n, n))), np.eye(n)])
    lo = np.r_[np.full(n, -1.0), np.full(n, -0.3)]
    lo[1] = -np.inf  # an infinite bound on the hot path (OSQP needs it clipped)
    return solvers.QP(M.T @ M + 0.1 * np.eye(n), rng.normal(size=n), A, lo, -lo)


@pytest.mark.parametrize("name", [n for n in NAMES if n in solvers.available()])
def test_trusted_path_equals_validated_path(name: str) -> None:
    rng = np.random.default_rng(3)
    qp = _qp(rng)
    fast, slow = solvers.get_solver(name), solvers.get_solver(name)
    fast.setup(qp)
    slow.setup(qp)
    for _ in range(30):
        q = 3 * rng.normal(size=qp.n)
        shift = rng.uniform(-0.5, 0.5)
        lo, hi = qp.l.copy(), qp.u.copy()
        lo[: qp.n] -= shift
        hi[: qp.n] -= shift
        x, status, _ = fast.solve_trusted(q, lo, hi)
        slow.update(q=q, l=lo, u=hi)
        ref = slow.solve()
        assert status == ref.status
        tol = solvers.tolerance(name)
        np.testing.assert_allclose(x, ref.x, rtol=0, atol=10 * tol)
    # the stored QP follows the trusted updates
    np.testing.assert_array_equal(fast.current_qp().q, q)


def test_trusted_infeasible_gives_no_x() -> None:
    rng = np.random.default_rng(4)
    qp = _qp(rng)
    for name in ("osqp", "daqp"):
        s = solvers.get_solver(name)
        s.setup(qp)
        lo, hi = qp.l.copy(), qp.u.copy()
        lo[:5], hi[:5] = 10.0, 11.0  # thrust box unreachable within the slew box
        x, status, _ = s.solve_trusted(qp.q, lo, hi)
        assert x is None and status.value == "primal_infeasible", name
