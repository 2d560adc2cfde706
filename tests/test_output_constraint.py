"""Auxiliary-output (thrust) constraints in DMC: free response, QP rows against cvxpy, and the
motors' limits honoured in closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

import admc
from tests.conftest import arx_step_response, loop_dynamic_matrix, loop_reference

A, B = [-1.811, 0.8147], [0.0044]
G_Z = 2.0 * 0.8 ** np.arange(40) + 0.5  # a same-sample kick decaying to a DC gain of 0.5


def _dmc(oc: admc.OutputConstraint, solver: str = "daqp", **kw) -> admc.DMC:
    cons = admc.Constraints(u_min=-5, u_max=5, du_min=-1, du_max=1)
    return admc.DMC(
        arx_step_response(A, B, 80),
        6,
        3,
        1e-3,
        constraints=cons,
        solver=solver,
        output_constraint=oc,
        z0=5.0,
        **kw,
    )


def test_output_free_response_is_the_convolution_of_applied_moves() -> None:
    oc = admc.OutputConstraint(G_Z, horizon=6)
    dmc = _dmc(oc, solver="closed-form-clipped")
    rng = np.random.default_rng(0)
    moves, z_meas = [], None
    for k in range(30):
        u_prev = dmc.u_prev
        dmc.step(float(rng.normal()), float(rng.normal()))
        moves.append(dmc.u_prev - u_prev)
        if k % 3 == 0:  # measured only some samples
            z_meas = 5.0 + 0.1 * k
            dmc.record_output(z_meas)

    # model prediction of z(k-1+j) from the moves, by explicit sums
    def model(t: int) -> float:
        return 5.0 + sum(G_Z[min(t - j, G_Z.size - 1)] * m for j, m in enumerate(moves) if t >= j)

    n = len(moves)  # next step is sample n; z(n-1) last predicted with all moves
    last_meas_k = 27  # k % 3 == 0 up to 29
    corr = (5.0 + 0.1 * last_meas_k) - model(last_meas_k)  # folded in at the next step
    zf, z_prev = dmc._z_free()
    # corrections persist as a constant offset (eq. 19's model of an output disturbance)
    np.testing.assert_allclose(z_prev, model(n - 1) + corr, rtol=0, atol=1e-9)
    np.testing.assert_allclose(zf, [model(n + i) + corr for i in range(6)], rtol=0, atol=1e-9)


def _cvxpy_with_output(s, p, c, r, y, sp, cons, g, z_init, lo, hi, rlo, rhi, h):
    import cvxpy as cp

    G = loop_dynamic_matrix(s, p, c)
    Gz = np.zeros((h, c))
    for i in range(h):
        for j in range(c):
            if i >= j:
                Gz[i, j] = g[i - j]
    du = cp.Variable(c)
    u = cp.cumsum(du)
    z = z_init + Gz @ du
    dz = cp.hstack([z[0] - z_init, z[1:] - z[:-1]])
    con = [
        u >= cons.u_min,
        u <= cons.u_max,
        du >= cons.du_min,
        du <= cons.du_max,
        z >= lo,
        z <= hi,
        dz >= rlo,
        dz <= rhi,
    ]
    y_ref = loop_reference(y, np.full(p, sp), 0.0)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(y_ref - y - G @ du) + r * cp.sum_squares(du)), con)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == cp.OPTIMAL
    return np.asarray(du.value)


@pytest.mark.parametrize("solver", ["daqp", "osqp", "casadi:qpoases"])
def test_first_move_with_output_rows_matches_cvxpy(solver: str) -> None:
    oc = admc.OutputConstraint(
        G_Z, lower=4.0, upper=6.0, rate_lower=-0.8, rate_upper=0.8, horizon=6
    )
    settings = {"eps_abs": 1e-9, "eps_rel": 1e-9} if solver == "osqp" else {}
    dmc = _dmc(oc, solver=solver, solver_settings=settings)
    u = dmc.step(0.0, 1.0)
    assert not dmc.last_fast_path  # the unconstrained move breaks the thrust-rate bound
    cons = dmc.constraints
    ref = _cvxpy_with_output(
        arx_step_response(A, B, 80), 6, 3, 1e-3, 0.0, 1.0, cons, G_Z, 5.0, 4.0, 6.0, -0.8, 0.8, 6
    )
    assert u == pytest.approx(ref[0], abs=1e-6)
    # the unconstrained gain would have moved the output by more than the rate allows
    he = (dmc.H @ np.ones(6))[0]
    assert abs(G_Z[0] * he) > 0.8


def test_output_constraint_validation() -> None:
    with pytest.raises(admc.ProblemError, match=r"^lower, upper"):
        admc.OutputConstraint(G_Z, lower=2.0, upper=1.0)
    with pytest.raises(admc.ProblemError, match=r"^rate_lower, rate_upper"):
        admc.OutputConstraint(G_Z, rate_lower=0.5)
    with pytest.raises(admc.ProblemError, match=r"^step_response"):
        admc.OutputConstraint([1.0, math.nan])
    with pytest.raises(admc.ProblemError, match=r"^output_constraint"):
        admc.DMC(arx_step_response(A, B, 80), 6, 3, 0.1, output_constraint=(0, 1))


def test_thrust_limits_are_honoured_by_the_plan_on_the_quadrotor() -> None:
    """A 2 m step with a 4 m/s command rate: without the thrust rows the PID is driven into
    saturation and the cascade limit-cycles; with them the DMC plans commands whose predicted
    thrust stays inside the motors' range, and the loop settles."""
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import dmc_loop
    from admc.sim.scenarios import SCENARIOS
    from admc.sim.simulate import simulate

    fast = admc.Constraints(u_min=0.0, u_max=20.0, du_min=-0.1, du_max=0.1)
    sc = SCENARIOS["step"].with_(amplitude=2.0, t_end=20.0)
    t_max = 2 * 0.55 * 9.81
    sat, iae = {}, {}
    for limits in (False, True):
        # the paper's model (eqs 6-7) and α = 0 drive the PID hard: the case the rows exist for
        ctl = dmc_loop("paper", solver="daqp", alpha=0.0, constraints=fast, thrust_limits=limits)
        tr = simulate(Quadrotor(), ctl, sc)
        sat[limits] = int(
            np.count_nonzero((tr.thrust_cmd >= t_max - 1e-9) | (tr.thrust_cmd <= 1e-9))
        )
        iae[limits] = tr.metrics()["iae"]
    assert tr.altitude[-1] == pytest.approx(3.0, abs=0.05)  # with limits: settled
    assert sat[False] > 300 and sat[True] < sat[False] / 10
    assert iae[True] < iae[False] / 5


def test_record_applied_corrects_the_auxiliary_free_response_too() -> None:
    """If the actuator applied 0 instead of the planned move, the thrust prediction must forget
    the move just as the output prediction does."""
    oc = admc.OutputConstraint(G_Z, horizon=3)
    dmc = _dmc(oc, solver="closed-form")
    dmc.step(0.0, 1.0)
    dmc.record_applied(0.0)
    zf, z_prev = dmc._z_free()
    np.testing.assert_allclose(zf, 5.0, rtol=0, atol=1e-12)
    assert z_prev == pytest.approx(5.0, abs=1e-12)
    np.testing.assert_allclose(dmc.free_response, 0.0, rtol=0, atol=1e-12)


def test_closed_loop_replay_with_measured_thrust_matches_cvxpy() -> None:
    """60 closed-loop steps, thrust measured on every other sample with an offset: every first
    move equals cvxpy + Clarabel on data rebuilt by explicit sums over the applied moves."""
    import cvxpy as cp

    s = arx_step_response(A, B, 80)
    p, c, r, h = 6, 3, 1e-3, 6
    cons = admc.Constraints(-5, 5, -1, 1)
    oc = admc.OutputConstraint(
        G_Z, lower=4.0, upper=6.0, rate_lower=-0.8, rate_upper=0.8, horizon=h
    )
    dmc = admc.DMC(s, p, c, r, constraints=cons, solver="daqp", output_constraint=oc, z0=5.0)
    rng = np.random.default_rng(3)
    moves: list[float] = []

    def zmodel(t: int) -> float:
        return 5.0 + sum(G_Z[min(t - j, G_Z.size - 1)] * m for j, m in enumerate(moves) if t >= j)

    def ymodel(t: int) -> float:
        return sum(s[min(t - j - 1, s.size - 1)] * m for j, m in enumerate(moves) if t > j)

    G = loop_dynamic_matrix(s, p, c)
    Gz = np.array([[G_Z[i - j] if i >= j else 0.0 for j in range(c)] for i in range(h)])
    corr, z_last, y_init, yplant, n_qp = 0.0, None, None, 0.0, 0
    for k in range(60):
        y = yplant + 0.05 * rng.normal()
        sp = 1.5 if (k // 15) % 2 == 0 else -1.0
        y_init = y if y_init is None else y_init
        f = np.array([y_init + ymodel(k + i) for i in range(1, p + 1)]) + (y - y_init - ymodel(k))
        zf = np.array([zmodel(k + i) + corr for i in range(h)])
        zprev = z_last if z_last is not None else zmodel(k - 1) + corr
        du = cp.Variable(c)
        u = dmc.u_prev + cp.cumsum(du)
        z = zf + Gz @ du
        dz = cp.hstack([z[0] - zprev, z[1:] - z[:-1]])
        con = [u >= -5, u <= 5, du >= -1, du <= 1, z >= 4, z <= 6, dz >= -0.8, dz <= 0.8]
        prob = cp.Problem(
            cp.Minimize(cp.sum_squares(sp - f - G @ du) + r * cp.sum_squares(du)), con
        )
        prob.solve(solver=cp.CLARABEL)
        u_prev = dmc.u_prev
        u_now = dmc.step(y, sp)
        moves.append(u_now - u_prev)
        assert prob.status == "optimal"
        assert moves[-1] == pytest.approx(du.value[0], abs=1e-5), k
        n_qp += not dmc.last_fast_path
        yplant = 0.9 * yplant + 0.1 * u_now
        if k % 2 == 0:
            z_meas = zmodel(k) + 0.3 * math.sin(k)
            dmc.record_output(z_meas)
            corr, z_last = z_meas - zmodel(k), z_meas
        else:
            z_last = None
    assert n_qp > 5 and dmc.n_fallbacks == 0
