"""The OSQP backend: warm start, status mapping by name, the 2.14e9 sentinel, wrapping, printing."""

from __future__ import annotations

import warnings

import numpy as np
import osqp
import pytest

import solvers
from solvers.native import OSQP_NO_SOLUTION, without_sentinel
from solvers.osqp_ import STATUS_MAP, OSQPSolver, map_status
from tests.test_solvers_support import make_qp, oracle

S = solvers.Status


def infeasible_qp() -> solvers.QP:
    """x1 + x2 <= 0 and x1 + x2 >= 1."""
    A = np.array([[1.0, 1.0], [1.0, 1.0]])
    return solvers.QP(np.eye(2), np.zeros(2), A, [-np.inf, 1.0], [0.0, np.inf])


def unbounded_qp() -> solvers.QP:
    """P = 0, q = (-1, 0), only x2 bounded: the objective goes to -inf along x1."""
    return solvers.QP(
        np.zeros((2, 2)), np.array([-1.0, 0.0]), np.array([[0.0, 1.0]]), [-1.0], [1.0]
    )


def test_warm_start_cuts_iterations() -> None:
    rng = np.random.default_rng(11)
    qp = make_qp(rng, 6, 10)
    qs = [qp.q + 0.01 * k * rng.standard_normal(6) for k in range(1, 31)]
    warm = solvers.get_solver("osqp")
    warm.setup(qp)
    warm.solve()
    warm_iters = cold_iters = 0
    for q in qs:
        warm.update(q=q)
        sol = warm.solve()
        cold = solvers.get_solver("osqp")
        cold.setup(solvers.QP(qp.P, q, qp.A, qp.l, qp.u))
        ref = cold.solve()
        assert sol.status is S.OPTIMAL and ref.status is S.OPTIMAL
        np.testing.assert_allclose(sol.x, ref.x, rtol=0, atol=1e-5)
        warm_iters += sol.iterations
        cold_iters += ref.iterations
    assert warm_iters < cold_iters, (warm_iters, cold_iters)


def test_every_native_status_is_mapped_by_name() -> None:
    expected = {
        "OSQP_SOLVED": S.OPTIMAL,
        "OSQP_SOLVED_INACCURATE": S.OPTIMAL_INACCURATE,
        "OSQP_PRIMAL_INFEASIBLE": S.PRIMAL_INFEASIBLE,
        "OSQP_PRIMAL_INFEASIBLE_INACCURATE": S.PRIMAL_INFEASIBLE,
        "OSQP_DUAL_INFEASIBLE": S.DUAL_INFEASIBLE,
        "OSQP_DUAL_INFEASIBLE_INACCURATE": S.DUAL_INFEASIBLE,
        "OSQP_MAX_ITER_REACHED": S.MAX_ITER,
        "OSQP_TIME_LIMIT_REACHED": S.TIME_LIMIT,
    }
    for name, member in osqp.SolverStatus.__members__.items():
        assert map_status(member) is expected.get(name, S.ERROR), name
        assert map_status(int(member)) is STATUS_MAP[member]
    assert map_status(12345) is S.ERROR


def test_primal_infeasible_drops_the_sentinel() -> None:
    solver = OSQPSolver()
    solver.setup(infeasible_qp())
    sol = solver.solve()
    assert sol.status is S.PRIMAL_INFEASIBLE
    assert sol.x is None and sol.y is None and not sol.found
    assert np.isnan(sol.objective) and np.isnan(sol.primal_residual)
    # the pitfall itself: the native iterate is the 2.14e9 value, which isfinite lets through
    raw = solver._fast.solution.x
    assert np.isfinite(raw).all() and np.all(raw == OSQP_NO_SOLUTION)


def test_dual_infeasible() -> None:
    solver = OSQPSolver()
    solver.setup(unbounded_qp())
    sol = solver.solve()
    assert sol.status is S.DUAL_INFEASIBLE and sol.x is None


def test_max_iter_keeps_a_finite_iterate() -> None:
    solver = OSQPSolver(max_iter=1, polishing=False)
    solver.setup(make_qp(np.random.default_rng(2), 5, 8))
    sol = solver.solve()
    assert sol.status is S.MAX_ITER and sol.iterations == 1
    assert sol.x is not None and np.isfinite(sol.x).all()
    assert not np.any(sol.x == OSQP_NO_SOLUTION)
    assert not sol.found


def test_time_limit() -> None:
    rng = np.random.default_rng(0)
    qp = make_qp(rng, 8, 12)
    solver = OSQPSolver(time_limit=1e-9)
    solver.setup(qp)
    assert solver.solve().status is S.TIME_LIMIT
    with pytest.raises(solvers.ProblemError, match="time_limit"):
        OSQPSolver(time_limit=0)  # 0 is an error in osqp 1.x: rejected before OSQP sees it


def test_sentinel_helper() -> None:
    assert without_sentinel(np.full(3, OSQP_NO_SOLUTION)) is None
    assert without_sentinel(np.array([1.0, np.nan])) is None
    assert without_sentinel(np.array([1.0, np.inf])) is None
    x = np.array([1e200, -1e200])  # x·x overflows: rechecked exactly, kept
    with np.errstate(over="ignore"):
        assert without_sentinel(x) is x
    for n in (1, 2, 3, 7, 16, 33, 64):  # every position, several BLAS kernel lengths
        for bad in (np.nan, np.inf, -np.inf):
            for i in range(n):
                z = np.ones(n)
                z[i] = bad
                assert without_sentinel(z) is None
    assert without_sentinel(None) is None


@pytest.mark.parametrize("qp", [infeasible_qp(), unbounded_qp()])
def test_sentinel_never_returned_by_any_osqp_route(qp: solvers.QP) -> None:
    for name in ("osqp", "qpsolvers:osqp", "casadi:osqp"):
        if name not in solvers.available():
            continue
        solver = solvers.get_solver(name)
        solver.setup(qp)
        sol = solver.solve()
        assert sol.x is None, name
        assert sol.status in (S.PRIMAL_INFEASIBLE, S.DUAL_INFEASIBLE), (name, sol.status)


def test_fast_path_matches_public_api() -> None:
    rng = np.random.default_rng(5)
    qp = make_qp(rng, 5, 10)
    fast, public = OSQPSolver(), OSQPSolver(fast_path=False)
    fast.setup(qp)
    public.setup(qp)
    assert fast._fast is not None and public._fast is None
    for _ in range(5):
        q = qp.q + rng.standard_normal(5)
        for s in (fast, public):
            s.update(q=q, l=qp.l, u=qp.u)
        a, b = fast.solve(), public.solve()
        np.testing.assert_array_equal(a.x, b.x)
        assert a.iterations == b.iterations and a.status is b.status


def test_public_api_passes_raise_error(recwarn: pytest.WarningsRecorder) -> None:
    solver = OSQPSolver(fast_path=False)
    solver.setup(make_qp(np.random.default_rng(1), 3, 4))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # osqp warns when raise_error is left to its default
        assert solver.solve().status is S.OPTIMAL


def test_infinite_bounds_are_clipped_for_the_c_layer() -> None:
    """inf passed raw to the C update makes OSQP run to max_iter; the backend clips to 1e30."""
    qp = solvers.QP(np.eye(2), np.ones(2), np.eye(2), -np.ones(2), np.ones(2))
    solver = OSQPSolver()
    solver.setup(qp)
    solver.update(q=np.array([3.0, 3.0]), l=np.full(2, -np.inf), u=np.full(2, np.inf))
    sol = solver.solve()
    assert sol.status is S.OPTIMAL and sol.iterations < 200
    np.testing.assert_allclose(sol.x, [-3.0, -3.0], rtol=0, atol=1e-5)
    assert solver.current_qp().l[0] == -1e30  # documented: stored clipped


def test_bounds_beyond_osqp_infinity_are_rejected() -> None:
    qp = solvers.QP(np.eye(1), np.ones(1), np.eye(1), [2e30], [3e30])
    with pytest.raises(solvers.ProblemError, match="OSQP"):
        OSQPSolver().setup(qp)


def test_no_polishing_message(capfd: pytest.CaptureFixture[str]) -> None:
    """OSQP prints "Polishing not needed" whatever `verbose` says (osqp#785); not through us."""
    qp = solvers.QP(np.eye(2), np.ones(2), np.eye(2), -10 * np.ones(2), 10 * np.ones(2))
    for name in ("osqp", "qpsolvers:osqp", "casadi:osqp"):
        if name in solvers.available():
            solver = solvers.get_solver(name)
            solver.setup(qp)
            assert solver.solve().extras is not None
    out, err = capfd.readouterr()
    assert "Polishing" not in out + err


def test_warm_start_passthrough() -> None:
    rng = np.random.default_rng(8)
    qp = make_qp(rng, 5, 8)
    x_ref, _, y_ref = oracle(qp)
    solver = OSQPSolver(warm_starting=True)
    solver.setup(qp)
    solver.warm_start(x=x_ref, y=y_ref)
    sol = solver.solve()
    assert sol.status is S.OPTIMAL and sol.iterations <= 10
    with pytest.raises(solvers.ProblemError, match="warm_start: x"):
        solver.warm_start(x=np.zeros(4))
    with pytest.raises(solvers.SolverError, match="before setup"):
        OSQPSolver().warm_start(x=np.zeros(5))


def test_native_exceptions_are_wrapped(monkeypatch: pytest.MonkeyPatch) -> None:
    qp = make_qp(np.random.default_rng(4), 3, 3)

    def bad_setup(self: object, *args: object, **kwargs: object) -> None:
        raise osqp.OSQPException(osqp.SolverError.OSQP_LINSYS_SOLVER_INIT_ERROR)

    with monkeypatch.context() as mp:
        mp.setattr(osqp.OSQP, "setup", bad_setup)
        with pytest.raises(solvers.SolverError, match="LINSYS") as info:
            OSQPSolver().setup(qp)
    assert isinstance(info.value.__cause__, osqp.OSQPException)

    def bad_data(self: object, *args: object, **kwargs: object) -> None:
        raise osqp.OSQPException(osqp.SolverError.OSQP_NONCVX_ERROR)

    with monkeypatch.context() as mp:
        mp.setattr(osqp.OSQP, "setup", bad_data)
        with pytest.raises(solvers.ProblemError, match="NONCVX"):
            OSQPSolver().setup(qp)

    solver = OSQPSolver(fast_path=False)
    solver.setup(qp)

    def bad_solve(self: object, *args: object, **kwargs: object) -> None:
        raise ValueError("boom")

    monkeypatch.setattr(osqp.OSQP, "solve", bad_solve)
    with pytest.raises(solvers.SolverError) as info2:
        solver.solve()
    assert isinstance(info2.value, solvers.QPError)
    assert isinstance(info2.value.__cause__, ValueError)


def test_extras_carry_native_information() -> None:
    solver = OSQPSolver()
    solver.setup(make_qp(np.random.default_rng(9), 4, 6))
    sol = solver.solve()
    assert sol.extras["status"] == "solved"
    assert {"status_polish", "rho_estimate", "run_time"} <= set(sol.extras)
    assert sol.extras["run_time"] > 0
