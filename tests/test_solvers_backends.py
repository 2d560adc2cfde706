"""Every available backend against cvxpy + Clarabel and the KKT conditions, on random QPs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers
from tests.test_solvers_support import (
    ORACLE_F_TOL,
    ORACLE_X_TOL,
    QP_BACKENDS,
    feasible_qps,
    kkt,
    make_qp,
    oracle,
    primal_residual,
)


def check_against_oracle(name: str, qp: solvers.QP, sol: solvers.QPSolution) -> None:
    """The shared assertions: status, x and objective vs the oracle, KKT, reported metrics."""
    tol = solvers.tolerance(name)
    assert sol.status is solvers.Status.OPTIMAL, (sol.status, sol.extras)
    assert sol.found and sol.solver == name
    x_ref, f_ref, _ = oracle(qp)
    x = sol.x
    assert x is not None and x.shape == (qp.n,)
    x_tol = max(tol, ORACLE_X_TOL) * max(1.0, float(np.abs(x_ref).max()))
    np.testing.assert_allclose(x, x_ref, rtol=0, atol=x_tol)
    f = 0.5 * x @ qp.P @ x + qp.q @ x
    assert abs(f - f_ref) <= max(tol, ORACLE_F_TOL) * (1 + abs(f_ref))
    # the reported metrics are the formulas at the returned x
    assert sol.objective == pytest.approx(f, rel=1e-12, abs=1e-12)
    assert sol.primal_residual == pytest.approx(primal_residual(qp, x), rel=1e-9, abs=1e-14)
    bounds = np.r_[qp.l, qp.u]
    assert sol.primal_residual <= tol * (1 + np.abs(bounds[np.isfinite(bounds)]).max(initial=0))
    assert sol.setup_time > 0 and sol.solve_time > 0
    if sol.y is not None:
        assert sol.y.shape == (qp.m,)
        res = kkt(qp, x, sol.y)
        assert max(res.values()) <= 10 * tol, res


@pytest.mark.parametrize("name", QP_BACKENDS)
@settings(max_examples=50, deadline=None, derandomize=True)
@given(qp=feasible_qps())
def test_agrees_with_clarabel_and_kkt(name: str, qp: solvers.QP) -> None:
    solver = solvers.get_solver(name)
    solver.setup(qp)
    check_against_oracle(name, qp, solver.solve())


@pytest.mark.parametrize("name", QP_BACKENDS)
def test_constraint_free_qp(name: str) -> None:
    rng = np.random.default_rng(7)
    qp = make_qp(rng, 4, 0)
    solver = solvers.get_solver(name)
    solver.setup(qp)
    sol = solver.solve()
    np.testing.assert_allclose(
        sol.x, np.linalg.solve(qp.P, -qp.q), rtol=0, atol=max(solvers.tolerance(name), 1e-9) * 10
    )
    assert sol.primal_residual == 0.0


#: Documented limitation (casadi_.py): CasADi's DAQP has no automatic proximal term.
#: backends that need a positive definite P (DAQP in CasADi; ECOS through qpsolvers' SOCP form,
#: a Cholesky factor of P): an error status for a PSD-singular one
NEEDS_DEFINITE_P = {"casadi:daqp", "qpsolvers:ecos"}


@pytest.mark.parametrize("name", QP_BACKENDS)
def test_psd_singular_hessian(name: str) -> None:
    """P = diag(1, 0) with x2 boxed: PSD-singular (DAQP handles it through eps_prox)."""
    qp = solvers.QP(
        np.diag([1.0, 0.0]),
        np.array([-1.0, 1.0]),
        np.eye(2),
        np.array([-5.0, -2.0]),
        np.array([5.0, 2.0]),
    )
    solver = solvers.get_solver(name)
    solver.setup(qp)
    sol = solver.solve()
    if name in NEEDS_DEFINITE_P:  # an error status, never a wrong x
        assert sol.status is solvers.Status.ERROR and sol.x is None
        return
    assert sol.found, (sol.status, sol.extras)
    np.testing.assert_allclose(sol.x, [1.0, -2.0], rtol=0, atol=10 * solvers.tolerance(name))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(qp=feasible_qps(), data=st.data())
def test_unconstrained_is_linear_solve(qp: solvers.QP, data: st.DataObject) -> None:
    solver = solvers.get_solver("unconstrained")
    solver.setup(qp)
    sol = solver.solve()
    x = np.linalg.solve(qp.P, -qp.q)
    assert sol.status is solvers.Status.OPTIMAL
    np.testing.assert_allclose(sol.x, x, rtol=1e-9, atol=1e-9)
    # constraints are ignored but their violation is reported
    assert sol.primal_residual == pytest.approx(primal_residual(qp, sol.x), rel=1e-9, abs=1e-14)
    assert sol.y is None


def test_unconstrained_singular_hessian() -> None:
    P = np.diag([2.0, 0.0])
    solver = solvers.get_solver("unconstrained")
    solver.setup(solvers.QP(P, np.array([-2.0, 0.0]), np.zeros((0, 2)), [], []))
    sol = solver.solve()
    assert sol.status is solvers.Status.OPTIMAL  # q in range(P): minimum-norm minimiser
    np.testing.assert_allclose(sol.x, [1.0, 0.0], rtol=0, atol=1e-12)
    solver.update(q=np.array([-2.0, 1.0]))  # q has a component in null(P): unbounded below
    sol = solver.solve()
    assert sol.status is solvers.Status.DUAL_INFEASIBLE and sol.x is None
    solver.update(P=np.diag([2.0, 4.0]))  # refactorised on a P update
    np.testing.assert_allclose(solver.solve().x, [1.0, -0.25], rtol=0, atol=1e-12)


def test_experimental_backends_only_on_request() -> None:
    plain = solvers.available()
    everything = solvers.available(experimental=True)
    assert set(plain) <= set(everything)
    for name in ("casadi:proxqp", "casadi:qrqp", "casadi:highs", "qpsolvers:highs"):
        assert name not in plain
    for name in set(everything) - set(plain):
        solver = solvers.get_solver(name)  # accepted when asked for by name
        solver.setup(solvers.QP(np.eye(2), -np.ones(2), np.ones((1, 2)), [-np.inf], [1.0]))
        sol = solver.solve()
        assert sol.found
        np.testing.assert_allclose(sol.x, [0.5, 0.5], rtol=0, atol=10 * solvers.tolerance(name))


def test_available_is_cached_and_stable() -> None:
    first = solvers.available()
    assert solvers.available() == first
    assert {"osqp", "daqp", "unconstrained"} <= set(first)
    assert len(first) == len(set(first))
