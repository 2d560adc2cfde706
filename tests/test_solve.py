"""admc.solve against an independent formulation (cvxpy + Clarabel) and the closed form (eq. 20)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import admc
import solvers
from tests.conftest import arx_step_response, cvxpy_dmc, loop_dynamic_matrix

#: Backends compared with the reference, with the settings that make them exact enough.
QP_BACKENDS = {
    "osqp": {"eps_abs": 1e-8, "eps_rel": 1e-8},
    "daqp": {},
    "qpsolvers:osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True},
    "casadi:qpoases": {},
}
BACKENDS = [name for name in QP_BACKENDS if name in solvers.available()]


@st.composite
def dmc_problems(draw: st.DrawFn, bounded: bool = True) -> dict:
    """Random DMC instants with a stable 2nd-order plant and feasible bounds (u_prev inside)."""
    pole_r = draw(st.floats(0.1, 0.95))
    pole_angle = draw(st.floats(0.0, 1.0))
    a = [-2 * pole_r * math.cos(pole_angle), pole_r**2]
    b = [draw(st.floats(0.05, 2.0))]
    p = draw(st.integers(1, 20))
    c = draw(st.integers(1, p))
    n = p + draw(st.integers(0, 10))
    s = arx_step_response(a, b, n)
    y = draw(st.floats(-2, 2))
    f = y + np.asarray(draw(st.lists(st.floats(-1, 1), min_size=p, max_size=p)))
    u_prev = draw(st.floats(-1, 1))
    if bounded:
        span = draw(st.floats(0.05, 2.0))
        lo = u_prev - draw(st.floats(0.0, 1.0)) * span
        hi = lo + span
        slew = draw(st.floats(0.01, 1.0))
        cons = admc.Constraints(
            u_min=lo if draw(st.booleans()) else -math.inf,
            u_max=hi if draw(st.booleans()) else math.inf,
            du_min=-slew if draw(st.booleans()) else -math.inf,
            du_max=slew,
        )
    else:
        cons = admc.Constraints()
    return dict(
        step_response=s,
        p=p,
        c=c,
        r=draw(st.floats(1e-3, 10.0)),
        y=y,
        free_response=f,
        setpoint=draw(st.floats(-5, 5)),
        u_prev=u_prev,
        alpha=draw(st.floats(0.0, 0.9)),
        constraints=cons,
    )


def _reference(kw: dict) -> np.ndarray:
    return cvxpy_dmc(
        kw["step_response"],
        kw["p"],
        kw["c"],
        kw["r"],
        kw["y"],
        kw["free_response"],
        kw["setpoint"],
        kw["u_prev"],
        kw["alpha"],
        kw["constraints"],
    )


@pytest.mark.parametrize("backend", BACKENDS)
@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(kw=dmc_problems())
def test_qp_agrees_with_cvxpy_clarabel(backend: str, kw: dict) -> None:
    prob = admc.DMCProblem(**kw)
    sol = admc.solve(prob, solver=backend, fast_path=False, **QP_BACKENDS[backend])
    assert sol.status.value == "optimal", sol.status
    ref = _reference(kw)
    scale = 1.0 + float(np.max(np.abs(ref)))
    np.testing.assert_allclose(sol.du, ref, rtol=0, atol=1e-5 * scale)
    assert sol.violation <= 1e-7
    # the solution's bookkeeping against direct formulas
    np.testing.assert_allclose(sol.u, kw["u_prev"] + np.cumsum(sol.du), rtol=0, atol=1e-12)
    G = loop_dynamic_matrix(kw["step_response"], kw["p"], kw["c"])
    np.testing.assert_allclose(sol.y_pred, kw["free_response"] + G @ sol.du, rtol=0, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(kw=dmc_problems(bounded=False))
def test_unconstrained_qp_equals_closed_form_gain(kw: dict) -> None:
    prob = admc.DMCProblem(**kw)
    G = loop_dynamic_matrix(kw["step_response"], kw["p"], kw["c"])
    H = np.linalg.solve(G.T @ G + kw["r"] * np.eye(kw["c"]), G.T)  # eq. (20)
    he = H @ prob.error
    scale = 1.0 + float(np.max(np.abs(he)))
    for backend in BACKENDS:
        sol = admc.solve(prob, solver=backend, fast_path=False, **QP_BACKENDS[backend])
        np.testing.assert_allclose(sol.du, he, rtol=0, atol=1e-6 * scale, err_msg=backend)
    cf = admc.solve(prob, solver="closed-form")
    np.testing.assert_allclose(cf.du, he, rtol=1e-9, atol=1e-12)
    fast = admc.solve(prob, solver="osqp")
    assert fast.fast_path
    np.testing.assert_allclose(fast.du, he, rtol=1e-9, atol=1e-12)


def _paper_step_problem(**over) -> admc.DMCProblem:
    s = arx_step_response([-1.811, 0.8147], [0.0044], 60)
    kw = dict(
        step_response=s,
        p=5,
        c=5,
        r=1e-4,
        y=0.0,
        free_response=np.zeros(5),
        setpoint=1.0,
        u_prev=0.0,
        constraints=admc.Constraints(u_min=-3, u_max=3, du_min=-1, du_max=1),
    )
    kw.update(over)
    return admc.DMCProblem(**kw)


@pytest.mark.parametrize("backend", BACKENDS)
def test_active_constraints_hold_where_closed_form_breaks_them(backend: str) -> None:
    prob = _paper_step_problem()
    cf = admc.solve(prob, solver="closed-form")
    assert cf.violation > 1.0  # a 1 m step with a slow plant asks for huge moves
    qp = admc.solve(prob, solver=backend, **QP_BACKENDS[backend])
    assert not qp.fast_path
    assert qp.violation <= 1e-7
    assert qp.constraints_active.any()
    ref = cvxpy_dmc(
        prob.step_response, 5, 5, prob.r, 0.0, np.zeros(5), 1.0, 0.0, 0.0, prob.constraints
    )
    np.testing.assert_allclose(qp.du, ref, rtol=0, atol=1e-5)
    clipped = admc.solve(prob, solver="closed-form-clipped")
    assert clipped.violation == 0.0
    assert clipped.cost >= qp.cost - 1e-9  # the QP is optimal among feasible moves


def test_infeasible_is_a_status_not_an_exception() -> None:
    # u_prev far above u_max with a slew limit: no move sequence reaches the thrust box
    prob = _paper_step_problem(u_prev=10.0)
    sol = admc.solve(prob, solver="osqp")
    assert sol.status.value == "primal_infeasible"
    assert np.isnan(sol.du).all()
    assert math.isnan(sol.cost)


def test_cost_is_eq_15_and_matches_reference() -> None:
    prob = _paper_step_problem()
    sol = admc.solve(prob, solver=BACKENDS[0])
    G = loop_dynamic_matrix(prob.step_response, 5, 5)
    e = np.ones(5)
    assert sol.cost == pytest.approx(
        np.sum((e - G @ sol.du) ** 2) + prob.r * np.sum(sol.du**2), rel=1e-12
    )
    df = sol.to_pandas()
    assert list(df.columns) == ["du", "u", "y_pred", "y_ref"]
    assert len(df) == 5


def test_unknown_solver_lists_available() -> None:
    with pytest.raises(admc.SolverNotFound, match="osqp") as info:
        admc.solve(_paper_step_problem(), solver="no-such-solver")
    assert "closed-form, closed-form-clipped" in str(info.value)
    assert "closed-form" in admc.available_solvers()


def _hand_problem(du_max: float) -> admc.DMCProblem:
    # p = 2, c = 1, s = (1, 2), r = 0, alpha = 0, e = (1, 1): G = [1 2]', G'G = 5, G'e = 3,
    # so H e = 3/5 = 0.6 by hand.
    return admc.DMCProblem(
        np.array([1.0, 2.0]),
        p=2,
        c=1,
        r=0.0,
        y=0.0,
        free_response=np.zeros(2),
        setpoint=1.0,
        u_prev=0.0,
        constraints=admc.Constraints(du_min=-du_max, du_max=du_max),
    )


def test_closed_forms_say_when_they_break_a_bound() -> None:
    prob = _hand_problem(du_max=0.25)
    cf = admc.solve(prob, solver="closed-form")
    assert cf.status.value == "unconstrained_violates" and not cf.status.is_optimal
    np.testing.assert_allclose(cf.du, [0.6], rtol=0, atol=1e-12)
    assert cf.violation == pytest.approx(0.6 - 0.25, abs=1e-12)  # by hand: 0.35 over du_max
    clipped = admc.solve(prob, solver="closed-form-clipped")
    assert clipped.status.value == "infeasible_clipped" and not clipped.status.is_optimal
    np.testing.assert_allclose(clipped.du, [0.25], rtol=0, atol=0)
    assert clipped.violation == 0.0
    # by hand: (1 - 0.25)^2 + (1 - 2 * 0.25)^2 = 0.8125
    assert clipped.cost == pytest.approx(0.8125, abs=1e-12)


def test_closed_forms_are_optimal_when_the_bounds_hold() -> None:
    prob = _hand_problem(du_max=1.0)
    for name in ("closed-form", "closed-form-clipped"):
        sol = admc.solve(prob, solver=name)
        assert sol.status.value == "optimal", name
        np.testing.assert_allclose(sol.du, [0.6], rtol=0, atol=1e-12)


def test_clipped_cost_is_above_the_qp_optimum_on_the_paper_step() -> None:
    prob = _paper_step_problem()
    clipped = admc.solve(prob, solver="closed-form-clipped")
    qp = admc.solve(prob, solver="daqp")
    assert clipped.status.value == "infeasible_clipped"
    assert qp.status.value == "optimal"
    assert clipped.cost > qp.cost + 1e-6
    assert admc.solve(prob, solver="closed-form").status.value == "unconstrained_violates"


def test_bad_setting_is_a_problem_error() -> None:
    with pytest.raises(admc.ProblemError):
        admc.solve(_paper_step_problem(), solver="osqp", no_such_setting=1)
