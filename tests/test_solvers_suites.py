"""The QP layer against other projects' test problems, and the defects they found (issue 11).

The problems are vendored in ``tests/data`` (qpsolvers' 62, osqp-python's 25, 26 small
Maros-Meszaros problems; sources, licences
and the conversion rule in ``tests/data/README.md``). Every case runs through every backend of
:func:`solvers.available`, with one documented expectation per (backend, case): the status, and
for solvable problems ``x`` and the objective against a reference that is not the code under
test (the source's known solution, checked against cvxpy + Clarabel refined by an exact KKT
solve). A case a backend cannot handle is an entry of :data:`LIMITS`, with its reason.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers
from solvers.base import LIMIT_ITERATE_CAP
from solvers.native import OSQP_NO_SOLUTION
from tests.test_solvers_support import ORACLE_X_TOL, kkt, primal_residual

DATA = Path(__file__).parent / "data"
SUITES = ("qpsolvers_suite.npz", "osqp_python_suite.npz", "maros_meszaros_suite.npz")
BACKENDS = solvers.available()
INF = np.inf
INFEASIBLE = {"primal_infeasible", "dual_infeasible", "infeasible"}


def load(name: str) -> list[dict[str, Any]]:
    with np.load(DATA / name) as z:
        index = json.loads(str(z["index"]))
        for case in index:
            prefix = case["name"] + "/"
            for k in ("P", "q", "A", "l", "u", "x", "x_ref", "y_ref"):
                if prefix + k in z.files:
                    case[k] = z[prefix + k]
            case["suite"] = name.split("_suite")[0]
    return index


ALL_CASES = [case for suite in SUITES for case in load(suite)]
#: Cases the QP layer accepts (the rest are expected to be rejected on construction).
CASES = [case for case in ALL_CASES if case["expect"] != "rejected"]
SOLVABLE = [c for c in CASES if c["expect"] == "optimal"]


def case_id(case: dict[str, Any]) -> str:
    return f"{case['suite']}:{case['name']}"


@functools.cache
def qp_of(key: str) -> solvers.QP:
    case = next(c for c in CASES if case_id(c) == key)
    return solvers.QP(case["P"], case["q"], case["A"], case["l"], case["u"])


def lambda_min(qp: solvers.QP) -> float:
    return _lambda_min(qp.P.tobytes(), qp.n)


@functools.cache
def _lambda_min(data: bytes, n: int) -> float:
    return float(np.linalg.eigvalsh(np.frombuffer(data).reshape(n, n)).min())


@functools.cache
def reference(key: str) -> tuple[np.ndarray, float, float]:
    """``(x, objective, accuracy of x)`` from the stored reference, certified here.

    The generator stored cvxpy + Clarabel's answer refined by an exact KKT solve. It is not
    trusted: its scaled KKT residuals (stationarity, feasibility, multiplier signs,
    complementarity, written out in ``tests/test_solvers_support.kkt``) are checked here,
    below 1e-10 for a certified point (accuracy 1e-9), below 1e-6 for Clarabel's own point
    where no active set could be certified (degenerate problems: duplicated active rows;
    accuracy :data:`ORACLE_X_TOL`).
    """
    case = next(c for c in CASES if case_id(c) == key)
    qp = qp_of(key)
    x, y = case["x_ref"], case["y_ref"]
    certified = case["certified"]
    residual = max(kkt(qp, x, y).values())
    assert residual < (1e-10 if certified else 1e-6), (key, residual)
    return x, qp.objective(x), 1e-9 if certified else ORACLE_X_TOL


def x_tolerance(name: str, qp: solvers.QP, x_ref: np.ndarray, accuracy: float) -> float:
    """How far a backend's ``x`` may be from the reference (``inf``: P singular, not compared).

    :data:`solvers.TOLERANCES` holds for data of order 1 and eigenvalues of P >= 0.1. A
    first-order method stops on residuals of order ``tol · scale`` (``scale = max(1, |P|, |q|)``),
    which leave an error in x of order that over the smallest eigenvalue ``λ``: the tolerance
    is multiplied by ``max(1, 0.1 · scale / λ)``. With ``λ = 0`` the minimiser need not be
    unique and only the objective and the residual are compared.
    """
    lam = lambda_min(qp)
    if lam <= 1e-12 * max(1.0, float(np.abs(qp.P).max())):
        return INF
    scale = max(1.0, float(np.abs(qp.P).max()), float(np.abs(qp.q).max()))
    amplification = max(1.0, 0.1 * scale / lam)
    return (
        max(solvers.tolerance(name), accuracy)
        * max(1.0, float(np.abs(x_ref).max()))
        * (amplification)
    )


def unconstrained_expectation(qp: solvers.QP) -> tuple[str, np.ndarray | None]:
    """The "unconstrained" backend's own definition: a minimiser of ½x'Px + q'x, if any."""
    x = np.linalg.lstsq(qp.P, -qp.q, rcond=None)[0]
    if np.abs(qp.P @ x + qp.q).max() <= 1e-9 * max(1.0, float(np.abs(qp.q).max())):
        return "optimal", x
    return "dual_infeasible", None


#: (backend, case) -> (statuses allowed, reason). Measured here; each one is documented in
#: docs/qp_layer.md. Not a skip: the backend still runs and its answer is checked.
LIMITS: dict[tuple[str, str], tuple[frozenset[str], str]] = {}


def _limit(name: str, keys: list[str], statuses: set[str], reason: str) -> None:
    for key in keys:
        LIMITS[(name, key)] = (frozenset(statuses), reason)


_SINGULAR = [case_id(c) for c in CASES if lambda_min(qp_of(case_id(c))) <= 1e-12]
_NO_CERTIFICATE = [case_id(c) for c in CASES if c["expect"] in INFEASIBLE]
_limit(
    "casadi:daqp",
    _SINGULAR,
    {"error", "optimal"},
    "CasADi's DAQP has no automatic proximal term: a singular P is mostly an error "
    "(casadi_.py); where it does say optimal (TAME), the answer is checked as usual",
)
_limit(
    "qpsolvers:daqp",
    _NO_CERTIFICATE,
    {"error"},
    "qpsolvers keeps no native status for DAQP: a failure is 'error' (qpsolvers_.py)",
)
_limit(
    "casadi:piqp",
    ["qpsolvers:sparse_unfeasible", "qpsolvers:unbounded_below"],
    {"max_iter"},
    "PIQP through CasADi gives no infeasibility certificate on these: iteration limit",
)
_limit(
    "casadi:qpoases",
    ["qpsolvers:unbounded_below"],
    {"max_iter"},
    "qpOASES drifts along the unbounded direction to its working-set limit (x withheld)",
)


_limit(
    "casadi:daqp",
    ["osqp_python:primal_infeasible"],
    {"error"},
    "CasADi's DAQP says 'success' with a residual of 4.7: withheld by the residual check",
)

for _name in ("osqp", "qpsolvers:osqp", "casadi:osqp"):
    _limit(
        _name,
        ["maros_meszaros:QSHARE2B"],
        {"max_iter"},
        "OSQP does not converge on QSHARE2B in 10 000 iterations (qpbenchmark's results "
        "record osqp failing on it at every accuracy too)",
    )

#: (backend, case) -> (x tolerance, reason): measured looser than the tolerance rule.
LOOSER: dict[tuple[str, str], tuple[float, str]] = {
    ("casadi:piqp", "qpsolvers:sparse"): (
        2e-4,
        "PIQP (eps 1e-10) 'optimal' 1e-4 off with 149 of 150 bounds active",
    ),
    ("qpsolvers:clarabel", "maros_meszaros:HS35MOD"): (
        1e-4,
        "interior point on a degenerate vertex: x 6.6e-5 off, the objective right to 2e-9",
    ),
    ("casadi:piqp", "maros_meszaros:HS35MOD"): (
        1e-4,
        "interior point on a degenerate vertex: x 3.5e-5 off, the objective right to 7e-10",
    ),
    ("casadi:piqp", "qpsolvers:sparse_least_squares_20"): (
        2e-4,
        "PIQP 'optimal' 9e-5 off: degenerate (weakly active bounds, dependent rows)",
    ),
}


#: (backend, case) -> settings: only to keep the module fast, never to make a case pass.
SETTINGS: dict[tuple[str, str], dict[str, Any]] = {
    # PIQP finds no certificate here and runs to its limit at ~30 ms an iteration (n = 150)
    ("casadi:piqp", "qpsolvers:sparse_unfeasible"): {"piqp": {"max_iter": 25}},
}


def expected_statuses(name: str, case: dict[str, Any]) -> frozenset[str]:
    if (name, case_id(case)) in LIMITS:
        return LIMITS[(name, case_id(case))][0]
    if case["expect"] == "infeasible":
        return frozenset(("primal_infeasible", "dual_infeasible"))
    return frozenset((case["expect"],))


def check_common(name: str, qp: solvers.QP, sol: solvers.QPSolution) -> None:
    """What holds for every answer: a found x is finite, feasible and its metrics are right."""
    assert sol.solver == name
    if sol.x is not None:
        assert np.isfinite(sol.x).all() and not (sol.x == OSQP_NO_SOLUTION).any()
        assert np.isfinite(sol.objective) and np.isfinite(sol.primal_residual)
        bounds = np.r_[qp.l, qp.u]
        size = 1.0 + (np.abs(qp.A) @ np.abs(sol.x)).max(initial=0.0)
        size += np.abs(bounds[np.isfinite(bounds)]).max(initial=0.0)
        # the same formula; A x and a difference of large numbers may round differently
        assert abs(sol.primal_residual - primal_residual(qp, sol.x)) <= 1e-12 * size
    if sol.status.is_optimal and name != "unconstrained":
        assert sol.x is not None
        bounds = np.r_[qp.l, qp.u]
        scale = 1.0 + np.abs(bounds[np.isfinite(bounds)]).max(initial=0.0)
        assert sol.primal_residual <= 10 * solvers.tolerance(name) * scale, sol.primal_residual
    if sol.status.value in ("max_iter", "time_limit") and sol.x is not None:
        data = np.r_[qp.q, qp.l[np.isfinite(qp.l)], qp.u[np.isfinite(qp.u)]]
        assert np.abs(sol.x).max() <= LIMIT_ITERATE_CAP * (1 + np.abs(data).max())


@pytest.mark.parametrize("case", ALL_CASES, ids=case_id)
def test_vendored_data_reproduces_its_source(case: dict[str, Any]) -> None:
    """The data is the source's: its known solution (to the digits given) or its status."""
    if case["expect"] == "rejected":
        with pytest.raises(solvers.ProblemError, match="P: not positive semidefinite"):
            solvers.QP(case["P"], case["q"], case["A"], case["l"], case["u"])
        return
    qp = qp_of(case_id(case))
    if case["suite"] == "maros_meszaros":
        # the report's objective (constant r included) against the certified reference
        if "obj" in case:
            _x, f_ref, accuracy = reference(case_id(case))
            f = f_ref + case["r"]
            if case["name"] in ("HS268", "S268"):  # optimum 0; the report gives 5.7e-7
                assert abs(f - case["obj"]) <= 1e-6
            else:
                assert abs(f - case["obj"]) <= 1e-7 * max(1.0, abs(case["obj"])), (f, case["obj"])
        return
    if "x" not in case:
        return
    x_ref, f_ref, accuracy = reference(case_id(case))
    assert accuracy <= 1e-6
    given = 10.0 ** -case["digits"]  # osqp-python compares with rtol 1e-4; we store 4 digits
    if case["suite"] == "osqp_python" and lambda_min(qp) <= 1e-12:
        assert abs(f_ref - case["obj"]) <= given * (1 + abs(f_ref))  # x may not be unique
        return
    np.testing.assert_allclose(case["x"], x_ref, rtol=0, atol=given * max(1.0, np.abs(x_ref).max()))


@pytest.mark.parametrize("name", BACKENDS)
def test_every_backend_on_every_suite_problem(name: str) -> None:
    """One test per backend over all cases (one setup each): failures are listed together."""
    failures = []
    for case in CASES:
        key = case_id(case)
        qp = qp_of(key)
        solver = solvers.get_solver(name, **SETTINGS.get((name, key), {}))
        solver.setup(qp)
        sol = solver.solve()
        try:
            check_common(name, qp, sol)
            if name == "unconstrained":
                status, x_free = unconstrained_expectation(qp)
                assert sol.status.value == status, sol.status
                if x_free is not None and lambda_min(qp) > 1e-12:
                    np.testing.assert_allclose(
                        sol.x, x_free, rtol=0, atol=1e-9 * max(1, np.abs(x_free).max())
                    )
                continue
            allowed = expected_statuses(name, case)
            assert sol.status.value in allowed, (sol.status, sol.extras)
            if case["expect"] != "optimal" or not sol.status.is_optimal:  # allowed, not found
                assert not sol.found
                continue
            x_ref, f_ref, accuracy = reference(key)
            assert sol.x is not None
            atol = x_tolerance(name, qp, x_ref, accuracy)
            atol = LOOSER.get((name, key), (atol, ""))[0]
            if np.isfinite(atol):
                err = float(np.abs(sol.x - x_ref).max())
                assert err <= atol, f"|x - x_ref| = {err:.3g} > {atol:.3g}"
            f_tol = 10 * max(solvers.tolerance(name), accuracy) * (1 + abs(f_ref))
            assert abs(sol.objective - f_ref) <= f_tol, (sol.objective, f_ref)
        except AssertionError as err:
            failures.append(f"{key}: {err}")
    assert not failures, "\n".join(failures)


def test_limits_name_real_cases_and_backends() -> None:
    keys = {case_id(c) for c in CASES}
    for name, key in [*LIMITS, *LOOSER]:
        assert key in keys and name in solvers.available(experimental=True), (name, key)


# ------------------------------------------------------------------ the defects, as regressions

#: Primal infeasible through an all-zero row of A whose bounds exclude 0 (issue 11).
ZERO_ROW = {"P": np.eye(2), "q": -np.ones(2), "A": np.array([[0.0, 0.0], [1.0, 0.0]])}


def test_daqp_infeasible_at_setup_is_a_status_then_recovers() -> None:
    solver = solvers.get_solver("daqp")
    solver.setup(solvers.QP(**ZERO_ROW, l=[1.0, -INF], u=[2.0, INF]))
    sol = solver.solve()
    assert sol.status is solvers.Status.PRIMAL_INFEASIBLE and sol.x is None
    assert solver.is_setup
    # feasible again by update: min ½|x|² - x1 - x2 with -1 <= 0 <= 2 is x = (1, 1)
    solver.update(l=np.array([-1.0, -INF]))
    sol = solver.solve()
    assert sol.status is solvers.Status.OPTIMAL
    np.testing.assert_allclose(sol.x, [1.0, 1.0], rtol=0, atol=1e-12)


def test_daqp_infeasible_by_update_is_a_status_then_recovers() -> None:
    solver = solvers.get_solver("daqp")
    solver.setup(solvers.QP(**ZERO_ROW, l=[-1.0, -INF], u=[2.0, INF]))
    assert solver.solve().status is solvers.Status.OPTIMAL
    solver.update(l=np.array([1.0, -INF]))  # the same data as above, by update
    assert solver.is_setup
    assert solver.solve().status is solvers.Status.PRIMAL_INFEASIBLE
    solver.update(q=np.array([-2.0, -1.0]))  # still infeasible: q alone changes nothing
    assert solver.solve().status is solvers.Status.PRIMAL_INFEASIBLE
    solver.update(l=np.array([-1.0, -INF]))
    np.testing.assert_allclose(solver.solve().x, [2.0, 1.0], rtol=0, atol=1e-12)
    # the trusted hot path: refused by DAQP, then accepted again
    q, u = -np.ones(2), np.array([2.0, INF])
    x, status, _ = solver.solve_trusted(q, np.array([1.0, -INF]), u)
    assert x is None and status is solvers.Status.PRIMAL_INFEASIBLE
    x, status, _ = solver.solve_trusted(q, np.array([-1.0, -INF]), u)
    assert status is solvers.Status.OPTIMAL
    np.testing.assert_allclose(x, [1.0, 1.0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", BACKENDS)
def test_zero_row_infeasible_is_never_optimal(name: str) -> None:
    solver = solvers.get_solver(name)
    solver.setup(solvers.QP(**ZERO_ROW, l=[1.0, -INF], u=[2.0, INF]))
    sol = solver.solve()
    if name == "unconstrained":  # constraints ignored by definition: the free minimiser
        np.testing.assert_allclose(sol.x, [1.0, 1.0], rtol=0, atol=1e-12)
        assert sol.primal_residual == pytest.approx(1.0)
        return
    assert not sol.found, (sol.status, sol.x)
    if name == "casadi:daqp":  # said "optimal" with x = (1, 1), residual 1.0: withheld
        assert sol.status is solvers.Status.ERROR
        assert sol.extras["rejected_residual"] == pytest.approx(1.0)


def test_daqp_infinite_active_bound_by_update() -> None:
    """PITFALLS: DAQP's update making an active bound infinite gave x = NaN, flag optimal."""
    qp = solvers.QP(np.eye(2), -np.ones(2), np.eye(2), [0.2, 0.2], [0.4, 0.4])
    for trusted in (False, True):
        solver = solvers.get_solver("daqp")
        solver.setup(qp)
        np.testing.assert_allclose(solver.solve().x, [0.4, 0.4], rtol=0, atol=1e-12)
        lo, u = np.array([0.2, 0.2]), np.array([INF, 0.4])  # x1's active bound lifted
        if trusted:
            x, status, _ = solver.solve_trusted(-np.ones(2), lo, u)
        else:
            solver.update(u=u)
            sol = solver.solve()
            x, status = sol.x, sol.status
        assert status is solvers.Status.OPTIMAL
        np.testing.assert_allclose(x, [1.0, 0.4], rtol=0, atol=1e-12)  # by hand


def test_osqp_error_on_qpsut03_within_the_honest_bound() -> None:
    """qpsut03: no active constraint, so no polish; OSQP's x is off by ~3e-4 (λmin = 0.07).

    For a point with no active bound, ``x - x* = P⁻¹(P x + q)``, so
    ``|x - x*|₂ <= |P x + q|₂ / λmin``, and OSQP stops when ``|P x + q|∞ <= eps_abs + eps_rel
    max(|P x|∞, |q|∞)`` (``y ≈ 0``): that bound, not the 1e-5 table entry, is the promise.
    """
    qp = qp_of("qpsolvers:qpsut03")
    x_ref = np.linalg.solve(qp.P, -qp.q)  # no bound is active at the minimiser
    assert primal_residual(qp, x_ref) == 0.0 and (np.abs(qp.A @ x_ref - qp.u) > 1e-3).all()
    for name in ("osqp", "casadi:osqp"):
        if name not in BACKENDS:
            continue
        solver = solvers.get_solver(name)
        solver.setup(qp)
        x = solver.solve().x
        assert x is not None
        lam = lambda_min(qp)
        eps = 1e-6  # both routes' default eps_abs = eps_rel
        stop = eps + eps * max(np.abs(qp.P @ x).max(), np.abs(qp.q).max())
        assert np.abs(qp.P @ x + qp.q).max() <= stop * 1.01
        err = np.linalg.norm(x - x_ref)
        assert err <= np.sqrt(qp.n) * stop / lam
        assert err <= x_tolerance(name, qp, x_ref, 1e-12)  # the suite's scaled rule holds too


def test_qpoases_unbounded_does_not_look_like_a_solution() -> None:
    """``min ½(v'x)² + q'x`` with ``q ⟂ v``: unbounded below (qpsolvers' test)."""
    v = np.array([5.4, -1.2, -1e-2, 1e4])
    q = np.array([-1.0, -2, 0, 3e-4])
    assert abs(v @ q) < 1e-12
    qp = solvers.QP(np.outer(v, v), q, np.zeros((0, 4)), [], [])
    for name in BACKENDS:
        solver = solvers.get_solver(name)
        solver.setup(qp)
        sol = solver.solve()
        assert not sol.found, name
        if name == "casadi:qpoases":  # max_iter, x withheld (it was ~6e15)
            assert sol.status is solvers.Status.MAX_ITER and sol.x is None
            assert np.abs(sol.extras["rejected_x"]).max() > LIMIT_ITERATE_CAP


def test_qpsolvers_osqp_bad_setting_is_a_problem_error_like_osqp() -> None:
    qp = solvers.QP(np.eye(2), np.ones(2), np.eye(2), -np.ones(2), np.ones(2))
    with pytest.raises(solvers.ProblemError, match="rho"):
        solvers.get_solver("osqp", rho=-1.0)
    solver = solvers.get_solver("qpsolvers:osqp", rho=-1.0)  # OSQP itself checks this one
    solver.setup(qp)
    with pytest.raises(solvers.ProblemError, match="OSQP_SETTINGS_VALIDATION_ERROR") as info:
        solver.solve()
    assert type(info.value.__cause__).__name__ == "OSQPException"


@pytest.mark.parametrize(
    ("name", "settings"),
    [
        ("qpsolvers:scs", {"eps_abs": -1.0}),
        ("qpsolvers:clarabel", {"max_iter": -1}),
        ("casadi:osqp", {"osqp": {"rho": -1.0}}),
    ],
)
def test_native_setting_errors_are_problem_errors(name: str, settings: dict[str, Any]) -> None:
    if name not in BACKENDS:
        pytest.skip(f"{name} is not installed here")
    qp = solvers.QP(np.eye(2), np.ones(2), np.eye(2), -np.ones(2), np.ones(2))
    solver = solvers.get_solver(name, **settings)
    with pytest.raises(solvers.ProblemError) as info:
        solver.setup(qp)
        solver.solve()
    assert isinstance(info.value, ValueError) and info.value.__cause__ is not None


def test_upper_triangle_p_is_rejected_with_the_rule() -> None:
    full = np.array([[4.0, 1.0], [1.0, 2.0]])
    triu = np.triu(full)
    with pytest.raises(solvers.ProblemError, match="give the full symmetric P"):
        solvers.QP(triu, np.ones(2), np.eye(2), -np.ones(2), np.ones(2))
    rebuilt = triu + triu.T - np.diag(np.diag(triu))  # the rule the message gives
    np.testing.assert_array_equal(rebuilt, full)
    solvers.QP(rebuilt, np.ones(2), np.eye(2), -np.ones(2), np.ones(2))
    with pytest.raises(solvers.ProblemError, match="not symmetric") as info:  # not triangular
        solvers.QP(
            np.array([[1.0, 0.5], [0.2, 1.0]]), np.ones(2), np.eye(2), -np.ones(2), np.ones(2)
        )
    assert "upper triangle" not in str(info.value)
    solver = solvers.get_solver("daqp")
    solver.setup(solvers.QP(full, np.ones(2), np.eye(2), -np.ones(2), np.ones(2)))
    with pytest.raises(solvers.ProblemError, match="give the full symmetric P"):
        solver.update(P=triu)


@pytest.mark.parametrize("scale", [1e10, 1e200])
def test_unconstrained_tiny_regulariser_is_never_an_absurd_optimum(scale: float) -> None:
    """r = 1e-300 (issue 11): x = -q / r overflows or is not resolved: error, not optimal."""
    qp = solvers.QP(np.diag([1e-300, 1e-300]), -scale * np.ones(2), np.zeros((0, 2)), [], [])
    solver = solvers.get_solver("unconstrained")
    solver.setup(qp)
    sol = solver.solve()
    assert not sol.found and sol.x is None
    assert sol.status is solvers.Status.ERROR


def test_unconstrained_exact_tiny_curvature_is_honest() -> None:
    """P = diag(1, 1e-300), q = -1: x = (1, 1e300) is exact and finite, cost finite."""
    qp = solvers.QP(np.diag([1.0, 1e-300]), -np.ones(2), np.zeros((0, 2)), [], [])
    solver = solvers.get_solver("unconstrained")
    solver.setup(qp)
    sol = solver.solve()
    assert sol.status is solvers.Status.OPTIMAL
    np.testing.assert_allclose(sol.x, [1.0, 1e300], rtol=1e-15, atol=0)
    assert sol.objective == pytest.approx(-0.5 * (1.0 + 1e300), rel=1e-15)


@st.composite
def hostile_qps(draw: st.DrawFn) -> solvers.QP:
    """Random convex QPs whose P, curvature, q and bounds each have a scale in 1e-12..1e12."""
    n, m = draw(st.integers(1, 4)), draw(st.integers(0, 5))
    e = [draw(st.floats(-12, 12)) for _ in range(4)]
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    M = rng.uniform(-1, 1, (n, n)) * 10 ** e[0]
    P = M @ M.T + 10 ** e[1] * np.eye(n)
    c = rng.uniform(-1, 1, m) * 10 ** e[3]
    w = rng.uniform(0, 1, m) * 10 ** e[3]
    q = rng.uniform(-1, 1, n) * 10 ** e[2]
    return solvers.QP(0.5 * (P + P.T), q, rng.uniform(-1, 1, (m, n)), c - w, c + w)


@pytest.mark.parametrize("name", BACKENDS)
@settings(max_examples=25, deadline=None, derandomize=True)
@given(qp=hostile_qps())
def test_a_found_answer_is_finite_and_feasible_on_hostile_scales(name: str, qp: solvers.QP) -> None:
    """Whatever the status, nothing raises and a found answer is finite and within tolerance.

    A longer profile (300 QPs x 11 backends, clean here): raise ``max_examples``.
    """
    solver = solvers.get_solver(name)
    solver.setup(qp)
    check_common(name, qp, solver.solve())


@pytest.mark.parametrize(
    ("name", "settings"),
    [
        ("osqp", {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False}),
        ("qpsolvers:osqp", {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False}),
        ("casadi:osqp", {"osqp": {"eps_abs": 1e-3, "eps_rel": 1e-3, "polishing": False}}),
    ],
)
def test_a_loosened_tolerance_loosens_the_residual_check(
    name: str, settings: dict[str, Any]
) -> None:
    """OSQP at eps 1e-3 violates box bounds by ~1e-3 (PITFALLS): still optimal, not error."""
    if name not in BACKENDS:
        pytest.skip(f"{name} is not installed here")
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(40):
        M = rng.uniform(-1, 1, (4, 4))
        qp = solvers.QP(
            M @ M.T + 0.1 * np.eye(4), rng.uniform(-5, 5, 4), np.eye(4), -np.ones(4), np.ones(4)
        )
        solver = solvers.get_solver(name, **settings)
        solver.setup(qp)
        sol = solver.solve()
        assert sol.found, (sol.status, sol.extras.get("rejected"))
        worst = max(worst, primal_residual(qp, sol.x) / 2.0)  # 1 + max |A x| <= 2 here
    # the case matters: the default check (10 x 1e-5) would have rejected some of these
    assert worst > 10 * solvers.tolerance(name)
