"""Status mapping of every backend on infeasible and unbounded QPs, and of native strings."""

from __future__ import annotations

import numpy as np
import pytest

import solvers
from solvers._status import classify
from solvers.casadi_ import map_stats
from tests.test_solvers_osqp import infeasible_qp, unbounded_qp
from tests.test_solvers_support import make_qp

S = solvers.Status
PI, DI, ERR, MAXIT = S.PRIMAL_INFEASIBLE, S.DUAL_INFEASIBLE, S.ERROR, S.MAX_ITER

#: (infeasible QP, unbounded QP) statuses measured here, with the reason when not a certificate.
EXPECTED = {
    "osqp": (PI, DI),
    "daqp": (PI, DI),
    "qpsolvers:clarabel": (PI, DI),
    "qpsolvers:osqp": (PI, DI),
    "qpsolvers:scs": (PI, DI),
    "qpsolvers:daqp": (ERR, ERR),  # qpsolvers keeps no native status for DAQP
    "qpsolvers:highs": (ERR, ERR),  # nor for HiGHS
    "casadi:qpoases": (PI, DI),
    "casadi:osqp": (PI, DI),
    "casadi:daqp": (PI, ERR),  # CasADi's DAQP returns exit flag 0 on the unbounded QP
    "casadi:piqp": (MAXIT, MAXIT),  # PIQP through CasADi reports no certificate
}


@pytest.mark.parametrize("name", [n for n in solvers.available() if n != "unconstrained"])
@pytest.mark.parametrize("which", [0, 1])
def test_infeasible_and_unbounded(name: str, which: int) -> None:
    qp = (infeasible_qp(), unbounded_qp())[which]
    solver = solvers.get_solver(name)
    solver.setup(qp)
    sol = solver.solve()
    assert not sol.found and not sol.status.is_optimal
    if sol.status not in (S.MAX_ITER, S.TIME_LIMIT):
        assert sol.x is None and sol.y is None
    if sol.x is not None:  # a limit's last iterate: finite, never the 2.14e9 sentinel
        assert np.isfinite(sol.x).all() and not np.any(sol.x == 2.143289344e9)
    if name in EXPECTED:
        assert sol.status is EXPECTED[name][which], (sol.status, sol.extras)


def test_qpsolvers_never_returns_an_unfound_iterate() -> None:
    solver = solvers.get_solver("qpsolvers:osqp", max_iter=1, polishing=False)
    solver.setup(make_qp(np.random.default_rng(0), 5, 8))
    sol = solver.solve()
    assert sol.status is S.MAX_ITER and sol.x is None and not sol.extras["found"]
    assert sol.extras["native_status"] == "maximum iterations reached"


def test_qpsolvers_duals_follow_osqp_convention() -> None:
    # min ½|x|² - x1 - x2  s.t.  x1 + x2 <= 1 (upper active: y > 0), x1 - x2 >= 0.5 (lower)
    qp = solvers.QP(
        np.eye(2), -np.ones(2), np.array([[1.0, 1.0], [1.0, -1.0]]), [-np.inf, 0.5], [1.0, np.inf]
    )
    ref = solvers.get_solver("daqp")
    ref.setup(qp)
    expected = ref.solve()
    for name in solvers.available():
        if name == "unconstrained":
            continue
        solver = solvers.get_solver(name)
        solver.setup(qp)
        sol = solver.solve()
        assert sol.y is not None, name
        np.testing.assert_allclose(sol.y, expected.y, rtol=0, atol=1e-4, err_msg=name)


@pytest.mark.parametrize(
    ("text", "status"),
    [
        ("solved", S.OPTIMAL),
        ("Solved", S.OPTIMAL),
        ("Successful return.", S.OPTIMAL),
        ("success", S.OPTIMAL),
        ("solved inaccurate", S.OPTIMAL_INACCURATE),
        ("AlmostSolved", S.OPTIMAL_INACCURATE),
        ("primal infeasible", PI),
        ("primal infeasible inaccurate", PI),
        ("PrimalInfeasible", PI),
        ("AlmostPrimalInfeasible", PI),
        ("Initial QP could not be solved due to infeasibility!", PI),
        ("Infeasible", PI),
        ("dual infeasible", DI),
        ("DualInfeasible", DI),
        ("Unbounded", DI),
        ("unbounded", DI),
        ("Initial QP could not be solved due to unboundedness!", DI),
        ("Primal infeasible or unbounded", ERR),
        ("maximum iterations reached", MAXIT),
        ("MaxIterations", MAXIT),
        ("PROXQP_MAX_ITER_REACHED", MAXIT),
        ("Maximum number of working set recalculations performed.", MAXIT),
        ("run time limit reached", S.TIME_LIMIT),
        ("MaxTime", S.TIME_LIMIT),
        ("Time limit reached", S.TIME_LIMIT),
    ],
)
def test_classify_native_strings(text: str, status: S) -> None:
    assert classify(text) is status


@pytest.mark.parametrize("text", ["NumericalError", "InsufficientProgress", "Failed", "", None])
def test_unknown_strings_are_not_guessed(text: str | None) -> None:
    assert classify(text) is None


def test_casadi_stats_mapping() -> None:
    ok = {"success": True, "return_status": "Successful return."}
    assert map_stats("qpoases", ok) is S.OPTIMAL
    inaccurate = {"success": False, "return_status": "solved inaccurate"}
    assert map_stats("osqp", inaccurate) is S.OPTIMAL_INACCURATE
    assert map_stats("daqp", {"success": False, "return_status": -1}) is PI
    assert map_stats("daqp", {"success": False, "return_status": 0}) is ERR
    assert (
        map_stats(
            "superscs",
            {
                "success": False,
                "return_status": None,
                "unified_return_status": "SOLVER_RET_LIMITED",
            },
        )
        is MAXIT
    )
    infeasible = {"success": False, "unified_return_status": "SOLVER_RET_INFEASIBLE"}
    assert map_stats("x", infeasible) is PI
    assert (
        map_stats(
            "qrqp", {"success": False, "return_status": "Failed to calculate search direction"}
        )
        is ERR
    )
