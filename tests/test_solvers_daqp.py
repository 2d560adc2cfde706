"""The DAQP backend: exit flags, simple bounds, warm start, singular P, recovery after failure."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers
from solvers._status import DAQP_EXITFLAGS
from solvers.daqp_ import DAQPSolver, _layout, map_exitflag
from tests.test_solvers_backends import check_against_oracle
from tests.test_solvers_osqp import infeasible_qp, unbounded_qp
from tests.test_solvers_support import feasible_qps, make_qp, oracle

S = solvers.Status


def test_exit_flags_follow_daqp_h() -> None:
    expected = {
        2: S.OPTIMAL_INACCURATE,
        1: S.OPTIMAL,
        -1: S.PRIMAL_INFEASIBLE,
        -2: S.ERROR,
        -3: S.DUAL_INFEASIBLE,
        -4: S.MAX_ITER,
        -5: S.ERROR,
        -6: S.ERROR,
        -7: S.TIME_LIMIT,
        -8: S.ERROR,
    }
    assert {flag: st for flag, (_name, st) in DAQP_EXITFLAGS.items()} == expected
    for flag, status in expected.items():
        assert map_exitflag(flag) is status
    assert map_exitflag(0) is S.ERROR and map_exitflag(-99) is S.ERROR


def test_primal_infeasible() -> None:
    solver = DAQPSolver()
    solver.setup(infeasible_qp())
    sol = solver.solve()
    assert sol.status is S.PRIMAL_INFEASIBLE and sol.x is None and sol.y is None
    assert sol.extras["exitflag_name"] == "INFEASIBLE"


def test_unbounded() -> None:
    solver = DAQPSolver()
    solver.setup(unbounded_qp())
    sol = solver.solve()
    assert sol.status is S.DUAL_INFEASIBLE and sol.x is None


def test_iteration_limit() -> None:
    solver = DAQPSolver(iter_limit=1)
    qp = solvers.QP(np.eye(4), 10 * np.ones(4), np.eye(4), -np.ones(4), np.ones(4))
    solver.setup(qp)
    sol = solver.solve()
    assert sol.status is S.MAX_ITER and sol.y is None  # lam is garbage unless optimal


def test_recovers_after_an_infeasible_solve() -> None:
    solver = DAQPSolver()
    qp = infeasible_qp()
    solver.setup(qp)
    assert solver.solve().status is S.PRIMAL_INFEASIBLE
    solver.update(l=np.array([-np.inf, -1.0]), u=np.array([0.0, np.inf]))
    sol = solver.solve()
    assert sol.status is S.OPTIMAL
    np.testing.assert_allclose(sol.x, [0.0, 0.0], rtol=0, atol=1e-12)


def test_singular_hessian_needs_eps_prox() -> None:
    qp = solvers.QP(
        np.diag([1.0, 0.0]),
        np.array([-1.0, 1.0]),
        np.eye(2),
        np.array([-5.0, -2.0]),
        np.array([5.0, 2.0]),
    )
    solver = DAQPSolver()  # eps_prox < 0: automatic
    solver.setup(qp)
    np.testing.assert_allclose(solver.solve().x, [1.0, -2.0], rtol=0, atol=1e-9)
    with pytest.raises(solvers.ProblemError, match="NONCONVEX"):
        DAQPSolver(eps_prox=0.0).setup(qp)  # no regularisation: DAQP rejects the setup


def test_layouts() -> None:
    eye = np.eye(3)
    assert _layout(np.vstack([eye, np.ones((2, 3))]), "auto")[0] == "prefix"
    assert _layout(np.vstack([np.ones((2, 3)), eye]), "auto")[0] == "plain"
    kind, src, inv = _layout(np.vstack([np.ones((2, 3)), eye[[2, 0]], 2 * eye[[1]]]), True)
    assert kind == "gather"
    assert src is not None and inv is not None
    np.testing.assert_array_equal(src, [3, 5, 2, 0, 1, 4])  # x1 <- row 3, x2 free, x3 <- row 2
    np.testing.assert_array_equal(src[inv], np.arange(5))
    assert _layout(np.vstack([eye, np.ones((2, 3))]), False)[0] == "plain"


@pytest.mark.parametrize("mode", ["auto", True, False])
@settings(max_examples=30, deadline=None, derandomize=True)
@given(qp=feasible_qps(unit_rows=True), prefix=st.booleans())
def test_simple_bounds_modes_agree_with_clarabel(
    mode: bool | str, qp: solvers.QP, prefix: bool
) -> None:
    if prefix and qp.m:  # put an identity block first, so "auto" uses DAQP's simple bounds
        n = qp.n
        A = np.vstack([np.eye(n), qp.A])
        x = oracle(qp)[0]  # feasible, so the boxed QP stays feasible
        qp = solvers.QP(qp.P, qp.q, A, np.r_[x - 1.0, qp.l], np.r_[x + 1.0, qp.u])
    solver = DAQPSolver(simple_bounds=mode)
    solver.setup(qp)
    sol = solver.solve()
    check_against_oracle("daqp", qp, sol)
    kind = sol.extras["simple_bounds"]
    if mode is False or qp.m == 0:
        assert kind == "plain"
    elif prefix:
        assert kind == "prefix"
    elif mode is True:
        assert kind in ("gather", "prefix")  # a unit-row A may happen to start with I


def test_layout_change_on_a_update_rebuilds() -> None:
    rng = np.random.default_rng(1)
    qp = make_qp(rng, 3, 0)
    A1 = np.vstack([np.eye(3), np.ones((1, 3))])
    lo, up = -0.1 * np.ones(4), 0.1 * np.ones(4)
    solver = DAQPSolver()
    solver.setup(solvers.QP(qp.P, qp.q, A1, lo, up))
    assert solver.solve().extras["simple_bounds"] == "prefix"
    A2 = np.vstack([np.ones((1, 3)), np.eye(3)])
    solver.update(A=A2)
    sol = solver.solve()
    assert sol.extras["simple_bounds"] == "plain"
    fresh = DAQPSolver()
    fresh.setup(solvers.QP(qp.P, qp.q, A2, lo, up))
    np.testing.assert_allclose(sol.x, fresh.solve().x, rtol=0, atol=1e-12)


def test_reused_model_warm_starts() -> None:
    rng = np.random.default_rng(3)
    c = 6
    A = np.vstack([np.tril(np.ones((c, c))), np.eye(c)])
    qp = solvers.QP(np.eye(c) + 0.5, -3 * np.ones(c), A, -np.ones(2 * c), 0.3 * np.ones(2 * c))
    warm = DAQPSolver()
    warm.setup(qp)
    warm.solve()
    total_warm = total_cold = 0
    q = qp.q.copy()
    for _ in range(20):
        q = q + 0.01 * rng.standard_normal(c)
        warm.update(q=q)
        a = warm.solve()
        cold = DAQPSolver()
        cold.setup(solvers.QP(qp.P, q, A, qp.l, qp.u))
        b = cold.solve()
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-10)
        total_warm += a.iterations
        total_cold += b.iterations
    assert total_warm < total_cold
