"""admc.DMC: free response (eq. 19), receding horizon, constraints, fallbacks, model swaps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

import admc
import admc.dmc.qp
import solvers
from admc.codegen.build import compiler
from tests.conftest import arx_step_response, cvxpy_dmc

A, B = [-1.811, 0.8147], [0.0044]
CONS = admc.Constraints(u_min=-2.0, u_max=2.0, du_min=-0.2, du_max=0.2)
BACKENDS = [
    b for b in ("osqp", "daqp", "qpsolvers:osqp", "casadi:qpoases") if b in solvers.available()
]


class ARXPlant:
    """The plant as a difference equation (scipy-free loop), input applied at k, output at k+1."""

    def __init__(self, a, b, y0=0.0):
        self.a, self.b = list(a), list(b)
        self.y = [y0] * (len(a) + 1)
        self.u = [0.0] * (len(b) + 1)
        self.y_offset = y0

    def output(self) -> float:
        return self.y[-1]

    def apply(self, u: float) -> float:
        self.u.append(u)
        yk = -sum(ai * (self.y[-1 - i] - self.y_offset) for i, ai in enumerate(self.a))
        yk += sum(bj * self.u[-1 - j] for j, bj in enumerate(self.b))
        self.y.append(yk + self.y_offset)
        return self.y[-1]


def test_free_response_is_the_model_prediction_of_applied_inputs() -> None:
    """Eq. (19)'s past term: after arbitrary applied moves, the internal free response equals the
    ARX model simulated on the applied input history and then held."""
    s = arx_step_response(A, B, 400)  # long enough to be settled (poles 0.978, 0.833)
    dmc = admc.DMC(s, p=10, c=3, r=0.1, solver="closed-form-clipped", constraints=CONS)
    rng = np.random.default_rng(1)
    us = []
    for _ in range(50):
        us.append(dmc.step(0.0, float(rng.normal())))
    hold = np.r_[us, np.full(400, us[-1])]
    pred = lfilter(np.r_[0.0, B], np.r_[1.0, A], hold)
    # free_response[j] is the model output at sample 50 + j
    np.testing.assert_allclose(dmc.free_response[:300], pred[50:350], rtol=0, atol=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_each_closed_loop_move_is_the_instant_qp_optimum(backend: str) -> None:
    """Replay a closed loop; at every step rebuild the instant's data from the controller's
    free response and check the first move against cvxpy + Clarabel."""
    s = arx_step_response(A, B, 120)
    p, c, r, alpha = 8, 4, 0.05, 0.3
    settings = {"eps_abs": 1e-8, "eps_rel": 1e-8} if backend == "osqp" else {}
    dmc = admc.DMC(
        s, p, c, r, alpha=alpha, constraints=CONS, solver=backend, solver_settings=settings
    )
    plant = ARXPlant([-1.75, 0.76], [0.006])  # model mismatch on purpose
    n_active = 0
    for k in range(80):
        y = plant.output()
        sp = 1.0 if k < 40 else -0.5
        y0 = dmc.free_response
        if k == 0:
            y0[:] = y
        f = y0[1 : p + 1] + (y - y0[0])
        ref = cvxpy_dmc(s, p, c, r, y, f, sp, dmc.u_prev, alpha, CONS)
        u_prev = dmc.u_prev
        u = dmc.step(y, sp)
        assert u - u_prev == pytest.approx(ref[0], abs=1e-5), k
        assert CONS.u_min - 1e-12 <= u <= CONS.u_max + 1e-12
        assert CONS.du_min - 1e-12 <= u - u_prev <= CONS.du_max + 1e-12  # float rounding only
        n_active += not dmc.last_fast_path
        plant.apply(u)
    assert n_active > 10  # the bounds really were active on a good share of steps
    assert dmc.n_fallbacks == 0


def test_offset_free_tracking_under_model_mismatch() -> None:
    s = arx_step_response(A, B, 200)
    dmc = admc.DMC(s, p=10, c=5, r=0.1, constraints=admc.Constraints(du_min=-0.5, du_max=0.5))
    plant = ARXPlant([-1.7, 0.72], [0.01])  # different gain and poles
    for _ in range(1500):
        plant.apply(dmc.step(plant.output(), 1.0))
    assert plant.output() == pytest.approx(1.0, abs=1e-6)


def test_infeasible_step_falls_back_and_never_raises() -> None:
    s = arx_step_response(A, B, 60)
    cons = admc.Constraints(u_min=0.0, u_max=1.0, du_min=-0.1, du_max=0.1)
    dmc = admc.DMC(s, 5, 3, 0.1, constraints=cons, u0=5.0)  # starts far above u_max
    u = dmc.step(0.0, 0.5)
    assert dmc.last_status.value == "primal_infeasible"
    assert dmc.last_fallback == "clipped-closed-form"
    assert dmc.n_fallbacks == 1
    assert u == pytest.approx(4.9, abs=1e-12)  # heads for the thrust box at the slew limit
    for _ in range(100):
        u = dmc.step(0.0, 0.5)
    assert 0.0 <= u <= 1.0


def test_non_finite_measurement_holds_and_counts() -> None:
    s = arx_step_response(A, B, 60)
    dmc = admc.DMC(s, 5, 3, 0.1, constraints=CONS, u0=0.3)
    for bad in (math.nan, math.inf):
        assert dmc.step(bad, 1.0) == 0.3
    assert dmc.step(0.0, math.nan) == 0.3
    assert dmc.n_invalid == 3
    assert math.isfinite(dmc.step(0.0, 1.0))


def test_wrong_setpoint_shape_is_a_problem_error() -> None:
    dmc = admc.DMC(arx_step_response(A, B, 60), 5, 3, 0.1)
    for bad in (np.ones(0), np.ones((5, 1)), np.ones((2, 5))):  # empty, or not one row
        with pytest.raises(admc.ProblemError, match=r"^setpoint: expected a scalar or 1 to 5"):
            dmc.step(0.0, bad)
    assert isinstance(admc.ProblemError("x"), ValueError)
    for bad in ("x", [1.0, [2.0]], object()):  # not numbers: admc's type error, not numpy's
        with pytest.raises(admc.InputTypeError, match=r"^setpoint: expected a number or 5"):
            dmc.step(0.0, bad)


def test_setpoint_preview_array_matches_reference() -> None:
    s = arx_step_response(A, B, 60)
    sp = np.linspace(0.1, 0.5, 6)
    dmc = admc.DMC(
        s, 6, 2, 0.2, alpha=0.5, constraints=CONS, solver="daqp" if "daqp" in BACKENDS else "osqp"
    )
    du = dmc.step(0.0, sp)
    ref = cvxpy_dmc(s, 6, 2, 0.2, 0.0, np.zeros(6), sp, 0.0, 0.5, CONS)
    assert du == pytest.approx(ref[0], abs=1e-5)


@pytest.mark.parametrize("engine", ["python", "c"])
@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(1, 12),
    values=st.lists(st.floats(-2.0, 2.0), min_size=12, max_size=12),
    y=st.floats(-1.0, 1.0),
)
def test_a_short_or_long_preview_is_the_horizon_padded_or_cut(
    engine: str, n: int, values: list[float], y: float
) -> None:
    """A user's trajectory of n values, 1 <= n <= 12, at p = 6: fewer than p hold their last
    value to the horizon's end, more are cut at p (MATLAB mpcmove's convention); the move is
    that of the length-p array written out here, on a controller in the same state."""
    if engine == "c" and compiler() is None:
        pytest.skip("no C compiler on this machine: the C engine cannot be built")
    s = arx_step_response(A, B, 60)
    p = 6
    given_values = np.array(values[:n])
    written_out = np.array([values[min(i, n - 1)] for i in range(p)])
    moves = []
    for sp in (given_values, written_out):
        dmc = admc.DMC(s, p, 2, 0.2, alpha=0.5, constraints=CONS, solver="daqp", engine=engine)
        dmc.step(0.0, 0.3)  # the same state for both
        moves.append(dmc.step(y, sp))
    assert moves[0] == moves[1]


def test_a_preview_with_nan_holds_the_input_and_is_counted() -> None:
    dmc = admc.DMC(arx_step_response(A, B, 60), 5, 3, 0.1)
    u = dmc.step(0.0, 0.5)
    assert dmc.step(0.0, [0.5, 0.6, math.nan]) == u  # nothing raises in the loop
    assert dmc.n_invalid == 1 and dmc.last_status == "invalid_input"


def test_swap_step_response_keeps_solver_and_matches_new_model() -> None:
    s1 = arx_step_response(A, B, 60)
    s2 = arx_step_response([-1.6, 0.65], [0.02], 60)
    dmc = admc.DMC(
        s1,
        5,
        5,
        0.01,
        constraints=CONS,
        fast_path=False,
        solver_settings={"eps_abs": 1e-8, "eps_rel": 1e-8},
    )
    backend = dmc._backend
    dmc.step(0.0, 1.0)
    dmc.set_step_response(s2)
    assert dmc._backend is backend
    y0 = dmc.free_response
    f = y0[1:6] + (0.1 - y0[0])
    ref = cvxpy_dmc(s2, 5, 5, 0.01, 0.1, f, 1.0, dmc.u_prev, 0.0, CONS)
    u_prev = dmc.u_prev
    assert dmc.step(0.1, 1.0) - u_prev == pytest.approx(ref[0], abs=1e-5)
    np.testing.assert_allclose(dmc.G[:, 0], s2[:5], rtol=0, atol=0)


def test_swap_rejects_bad_models() -> None:
    dmc = admc.DMC(arx_step_response(A, B, 60), 5, 5, 0.0)
    with pytest.raises(admc.ProblemError, match=r"^step_response"):
        dmc.set_step_response(np.ones(10))
    with pytest.raises(admc.ProblemError, match=r"^step_response"):
        dmc.set_step_response(np.r_[np.ones(59), np.nan])
    with pytest.raises(admc.ProblemError, match=r"^step_response"):
        dmc.set_step_response(np.zeros(60))  # r = 0 and G = 0: Hessian singular


def test_record_applied_corrects_the_history() -> None:
    s = arx_step_response(A, B, 300)
    dmc = admc.DMC(s, 5, 2, 0.1, solver="closed-form")
    u = dmc.step(0.0, 1.0)
    dmc.record_applied(0.5 * u)  # the actuator saturated
    hold = np.r_[0.5 * u, np.full(300, 0.5 * u)]
    pred = lfilter(np.r_[0.0, B], np.r_[1.0, A], hold)
    np.testing.assert_allclose(dmc.free_response[:200], pred[1:201], rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"p": 0}, "p, c"),
        ({"c": 9}, "p, c"),
        ({"r": -1}, "r"),
        ({"alpha": 1.5}, "alpha"),
        ({"n_model": 3}, "n_model"),
        ({"n_model": 61}, "n_model"),
        ({"solver": "nope"}, "solver"),
        ({"u0": math.nan}, "u0"),
    ],
)
def test_bad_controller_raises_naming_field(kwargs: dict, field: str) -> None:
    base = dict(step_response=arx_step_response(A, B, 60), p=5, c=3, r=0.1)
    base.update(kwargs)
    with pytest.raises((admc.ProblemError, admc.SolverNotFound), match=rf"^{field}"):
        admc.DMC(**base)


@pytest.mark.parametrize("backend", ["osqp", "daqp", "closed-form-clipped"])
@pytest.mark.parametrize("with_thrust", [False, True])
@settings(max_examples=40, deadline=None)
@given(
    ys=st.lists(
        st.one_of(
            st.floats(-1e6, 1e6),
            st.floats(allow_nan=True, allow_infinity=True),
            st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308]),
        ),
        min_size=1,
        max_size=40,
    ),
    sps=st.lists(
        st.one_of(st.floats(-1e3, 1e3), st.sampled_from([1e308, -1e308])), min_size=1, max_size=40
    ),
    slew=st.floats(1e-3, 1.0),
    span=st.floats(1e-2, 5.0),
    alpha=st.floats(0.0, 0.95),
)
def test_step_never_raises_and_applies_feasible_inputs(
    backend, with_thrust, ys, sps, slew, span, alpha
) -> None:
    """Whatever the measurements do (NaN, inf, 1e308, 1e6 jumps), step returns a finite input
    inside the input and move boxes, never raises, and its state stays finite."""
    cons = admc.Constraints(u_min=-span, u_max=span, du_min=-slew, du_max=slew)
    extra = {}
    if with_thrust:
        extra = {
            "output_constraint": admc.OutputConstraint(
                2.0 * 0.8 ** np.arange(30) + 0.5,
                lower=0.0,
                upper=10.0,
                rate_lower=-1.0,
                rate_upper=1.0,
            ),
            "z0": 5.0,
        }
    dmc = admc.DMC(
        arx_step_response(A, B, 60),
        5,
        3,
        0.1,
        alpha=alpha,
        constraints=cons,
        solver=backend,
        **extra,
    )
    u_prev = 0.0
    for k, y in enumerate(ys):
        u = dmc.step(y, sps[k % len(sps)])
        if with_thrust:
            dmc.record_output(5.0 + 0.1 * k)
        assert math.isfinite(u)
        assert -span - 1e-9 <= u <= span + 1e-9
        assert abs(u - u_prev) <= slew + 1e-9
        u_prev = u
    assert np.isfinite(dmc.free_response).all()
    assert dmc.n_steps == len(ys)


@pytest.mark.parametrize("backend", ["osqp", "daqp", "closed-form-clipped"])
@pytest.mark.parametrize("c", [3, 20])
def test_overflowing_data_never_reaches_the_plant(backend: str, c: int) -> None:
    """y and set-point near ±1e308 make e overflow; no NaN/inf move may be applied or stick."""
    cons = admc.Constraints(u_min=-2.0, u_max=2.0, du_min=-0.5, du_max=0.5)
    dmc = admc.DMC(
        arx_step_response(A, B, 60), 25, c, 0.1, alpha=0.5, constraints=cons, solver=backend
    )
    u = dmc.step(-1e308, 1e308)
    assert math.isfinite(u) and -2.0 <= u <= 2.0
    assert np.isfinite(dmc.free_response).all()
    u2 = dmc.step(0.0, 1.0)
    assert math.isfinite(u2) and abs(u2 - u) <= 0.5 + 1e-12
    assert dmc._violation(np.full(c, math.nan)) == math.inf
    assert admc.dmc.qp.violation(np.full(c, math.nan), cons, 0.0) == math.inf


def test_rejected_swap_restores_every_model_array() -> None:
    s = arx_step_response(A, B, 60)
    dmc = admc.DMC(s, 5, 3, 0.0, constraints=CONS, solver="daqp")
    neg_gt = dmc._neg_Gt.copy()
    with pytest.raises(admc.ProblemError):
        dmc.set_step_response(np.zeros(60))  # r = 0: G'G singular
    np.testing.assert_array_equal(dmc._neg_Gt, neg_gt)
    np.testing.assert_array_equal(dmc._neg_Gt, -dmc.G.T)


def test_reset_validates() -> None:
    dmc = admc.DMC(arx_step_response(A, B, 60), 5, 3, 0.1, constraints=CONS)
    with pytest.raises(admc.ProblemError, match=r"^y:"):
        dmc.reset(y=math.nan)
    with pytest.raises(admc.ProblemError, match=r"^u:"):
        dmc.reset(u=math.inf)


def test_closed_form_statuses_in_the_loop_say_when_a_bound_is_broken() -> None:
    """A 1 m set-point with a 0.05 move box: H e's first move is far above 0.05 (checked here
    from H and e by hand), so the closed form reports it breaks a bound, the clipped one that
    it clipped; with no bounds active both are the QP optimum."""
    from admc.dmc.solve import ClosedFormStatus
    from solvers import Status

    s = admc.ARXModel.paper().step_response(60)
    cons = admc.Constraints(u_min=-10.0, u_max=10.0, du_min=-0.05, du_max=0.05)
    for solver, status in (
        ("closed-form", ClosedFormStatus.UNCONSTRAINED_VIOLATES),
        ("closed-form-clipped", ClosedFormStatus.INFEASIBLE_CLIPPED),
    ):
        dmc = admc.DMC(s, 5, 5, 0.01, constraints=cons, solver=solver)
        first = float(dmc.H[0] @ np.full(5, 1.0))  # e = 1 on every step of the horizon
        assert first > 0.05
        dmc.step(0.0, 1.0)
        assert dmc.last_status == status and not dmc.last_status.is_optimal
        calm = admc.DMC(s, 5, 5, 0.01, constraints=cons, solver=solver)
        calm.step(0.0, 0.0)  # nothing to do: e = 0, H e = 0 inside every bound
        assert calm.last_status == Status.OPTIMAL
