"""update(): validated before the native solver is touched, and equal to a fresh setup."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import solvers
from tests.test_solvers_support import make_qp

ALL = solvers.available()


def base_qp() -> solvers.QP:
    return make_qp(np.random.default_rng(21), 4, 6)


def bad_updates(qp: solvers.QP) -> dict[str, tuple[dict[str, Any], str]]:
    """Invalid update arguments -> (kwargs, text the error message must contain)."""
    n, m = qp.n, qp.m
    l_gt_u = qp.u.copy()
    l_gt_u[np.isinf(l_gt_u)] = 5.0
    nan_q = qp.q.copy()
    nan_q[1] = np.nan
    inf_q = qp.q.copy()
    inf_q[0] = np.inf
    nan_l = np.where(np.isfinite(qp.l), qp.l, -1.0)
    nan_l[2] = np.nan
    pos_inf_l = np.full(m, -1.0)
    pos_inf_l[0] = np.inf
    neg_inf_u = np.full(m, 1.0)
    neg_inf_u[3] = -np.inf
    asym = qp.P.copy()
    asym[0, 1] += 1.0
    nan_A = qp.A.copy()
    nan_A[0, 0] = np.nan
    return {
        "l>u": ({"l": l_gt_u + 1.0, "u": l_gt_u}, "l > u"),
        "l>u one-sided": ({"l": np.where(np.isfinite(qp.u), qp.u + 1.0, 0.0)}, "l > u"),
        "q shape": ({"q": np.zeros(n + 1)}, "q: expected shape"),
        "q list shape": ({"q": [1.0] * (n - 1)}, "q: expected shape"),
        "q 2-d": ({"q": np.zeros((n, 1))}, "q: expected shape"),
        "q NaN": ({"q": nan_q}, "q: contains non-finite"),
        "q inf": ({"q": inf_q}, "q: contains non-finite"),
        "q complex": ({"q": np.ones(n) * 1j}, "q"),
        "q text": ({"q": ["a"] * n}, "q"),
        "l shape": ({"l": np.zeros(m - 1)}, "l: expected shape"),
        "u shape": ({"u": np.zeros(m + 2)}, "u: expected shape"),
        "l NaN": ({"l": nan_l}, "l: contains NaN"),
        "l +inf": ({"l": pos_inf_l, "u": np.full(m, np.inf)}, "l: +inf"),
        "u -inf": ({"l": np.full(m, -np.inf), "u": neg_inf_u}, "u: -inf"),
        "P shape": ({"P": np.eye(n + 1)}, "P: expected shape"),
        "P asymmetric": ({"P": asym}, "P: not symmetric"),
        "P not PSD": ({"P": -np.eye(n)}, "P: not positive semidefinite"),
        "P NaN": ({"P": np.full((n, n), np.nan)}, "P: contains non-finite"),
        "A shape": ({"A": np.zeros((m, n + 1))}, "A: expected shape"),
        "A NaN": ({"A": nan_A}, "A: contains non-finite"),
    }


CASES = list(bad_updates(base_qp()))


@pytest.mark.filterwarnings("ignore:invalid value encountered in subtract:RuntimeWarning")
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("name", ALL)
def test_bad_update_raises_before_the_native_solver(name: str, case: str) -> None:
    qp = base_qp()
    solver = solvers.get_solver(name)
    solver.setup(qp)
    before = solver.solve()
    kwargs, text = bad_updates(qp)[case]

    def untouchable(*args: object, **kw: object) -> None:
        raise AssertionError("the native solver was touched")

    native: Callable[..., None] = solver._update_native  # type: ignore[attr-defined]
    solver._update_native = untouchable  # type: ignore[attr-defined,method-assign]
    with pytest.raises(solvers.ProblemError, match=text.replace("+", r"\+")) as info:
        solver.update(**kwargs)
    assert isinstance(info.value, ValueError) and name in str(info.value)
    solver._update_native = native  # type: ignore[attr-defined,method-assign]
    after = solver.solve()  # still the old problem
    assert after.status is before.status
    np.testing.assert_allclose(after.x, before.x, rtol=0, atol=10 * solvers.tolerance(name))
    np.testing.assert_array_equal(solver.current_qp().q, qp.q)


def pattern_pair(rng: np.random.Generator) -> tuple[solvers.QP, solvers.QP]:
    """Two QPs of the same shape whose P (upper triangle) and A swap zero and non-zero entries."""
    n, m = 5, 7
    B = rng.uniform(-1, 1, (n, n))
    P1 = B @ B.T + n * np.eye(n)
    P2 = P1 + rng.uniform(-0.5, 0.5, (n, n))
    P2 = 0.5 * (P2 + P2.T)
    P1[0, 3] = P1[3, 0] = 0.0  # zero at setup, non-zero after
    P2[1, 2] = P2[2, 1] = 0.0  # non-zero at setup, zero after
    A1 = rng.uniform(-1, 1, (m, n))
    A2 = rng.uniform(-1, 1, (m, n))
    A1[0, :2] = 0.0
    A2[4, 3:] = 0.0
    A2[6] = 0.0  # a whole row becomes empty
    q1, q2 = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    lo = np.full(m, -0.5)
    up = np.full(m, 0.5)
    lo[1] = -np.inf
    up[2] = np.inf
    return solvers.QP(P1, q1, A1, lo, up), solvers.QP(P2, q2, A2, lo - 0.1, up + 0.2)


@pytest.mark.parametrize(
    "fields", [("P",), ("A",), ("P", "A"), ("q", "l", "u"), ("q", "l", "u", "P", "A")]
)
@pytest.mark.parametrize("name", ALL)
def test_update_equals_fresh_setup(name: str, fields: tuple[str, ...]) -> None:
    for seed in range(3):
        qp1, qp2 = pattern_pair(np.random.default_rng(seed))
        target = solvers.QP(*(getattr(qp2 if f in fields else qp1, f) for f in "PqAlu"))
        solver = solvers.get_solver(name)
        solver.setup(qp1)
        solver.solve()
        solver.update(**{f: getattr(qp2, f) for f in fields})
        got = solver.solve()
        fresh = solvers.get_solver(name)
        fresh.setup(target)
        ref = fresh.solve()
        assert got.status is ref.status is solvers.Status.OPTIMAL, (got.status, ref.status)
        tol = 10 * max(solvers.tolerance(name), 1e-9)
        np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=tol)
        assert got.objective == pytest.approx(target.objective(got.x), rel=1e-12, abs=1e-12)
        assert got.primal_residual == pytest.approx(target.primal_residual(got.x), abs=1e-12)
        held = solver.current_qp()
        for f in "PqA":
            np.testing.assert_array_equal(getattr(held, f), getattr(target, f))


@pytest.mark.parametrize("name", ["osqp", "daqp"])
def test_rejection_survives_warnings_as_errors(name: str) -> None:
    solver = solvers.get_solver(name)
    qp = base_qp()
    solver.setup(qp)
    with warnings.catch_warnings(), np.errstate(invalid="raise"):
        warnings.simplefilter("error")
        with pytest.raises(solvers.ProblemError):
            solver.update(l=np.full(qp.m, np.inf), u=np.full(qp.m, np.inf))


@pytest.mark.parametrize("name", ALL)
def test_calls_before_setup(name: str) -> None:
    solver = solvers.get_solver(name)
    for call in (solver.solve, lambda: solver.update(q=np.zeros(2)), solver.current_qp):
        with pytest.raises(solvers.SolverError, match="before setup"):
            call()
    assert not solver.is_setup and "not set up" in repr(solver)


@pytest.mark.parametrize("name", ["osqp", "daqp"])
def test_update_does_not_keep_references(name: str) -> None:
    qp = base_qp()
    solver = solvers.get_solver(name)
    solver.setup(qp)
    q = qp.q + 1.0
    solver.update(q=q)
    x1 = solver.solve().x
    q[:] = 1e6  # mutating the caller's array afterwards changes nothing
    np.testing.assert_array_equal(solver.solve().x, x1)
    np.testing.assert_array_equal(solver.current_qp().q, qp.q + 1.0)


@pytest.mark.parametrize("name", ALL)
def test_updates_without_constraints(name: str) -> None:
    solver = solvers.get_solver(name)
    solver.setup(solvers.QP(np.eye(2), np.ones(2), np.zeros((0, 2)), [], []))
    solver.update(q=np.array([2.0, -2.0]), l=np.zeros(0), u=np.zeros(0))
    solver.update(P=2 * np.eye(2), A=np.zeros((0, 2)))
    sol = solver.solve()
    np.testing.assert_allclose(
        sol.x, [-1.0, 1.0], rtol=0, atol=10 * max(solvers.tolerance(name), 1e-9)
    )
    assert sol.primal_residual == 0.0


def test_daqp_box_only_problem_updates() -> None:
    """A = I exactly: every row is a DAQP simple bound and no general row is left."""
    solver = solvers.get_solver("daqp")
    solver.setup(solvers.QP(np.eye(2), np.ones(2), np.eye(2), -np.ones(2), np.ones(2)))
    assert solver.solve().extras["simple_bounds"] == "prefix"
    solver.update(A=np.eye(2), q=np.array([3.0, -3.0]), l=-2 * np.ones(2), u=0.5 * np.ones(2))
    np.testing.assert_allclose(solver.solve().x, [-2.0, 0.5], rtol=0, atol=1e-12)
