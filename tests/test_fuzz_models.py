"""Fuzz: models, plant, scenarios and simulation (ARXModel, identify_arx, excitation, Scenario,
simulate, PIDGains, QuadrotorParams, Quadrotor, ForceObserver).

Property: a valid object/result or admc's own ValueError naming a field. The examples of
issue 11 are explicit regression tests at the end.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc._validate import MAX_MAGNITUDE
from admc.estimation.kalman import ForceObserver
from admc.models.identification import excitation
from tests.conftest import arx_step_response
from tests.fuzz_strategies import (
    bool_field,
    check_contract,
    choice_field,
    examples,
    integer_field,
    number,
    vector_field,
)

STABLE_A = st.lists(st.floats(-0.5, 0.5), min_size=0, max_size=3)
COEF_B = st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=3)


@settings(max_examples=examples(120))
@given(
    a=vector_field(STABLE_A, max_len=4),
    b=vector_field(COEF_B, max_len=4),
    dt=number(st.floats(1e-3, 1.0)),
)
def test_arx_model_fuzz(a: object, b: object, dt: object) -> None:
    model = check_contract(("a", "b", "dt"), lambda: admc.ARXModel(a, b, dt))  # type: ignore[arg-type]
    if model is not None:
        assert all(type(v) is float and math.isfinite(v) for v in model.a + model.b)
        assert model.nb >= 1 and type(model.dt) is float and model.dt > 0


@settings(max_examples=examples(100))
@given(
    theta=vector_field(st.lists(st.floats(-0.5, 0.5), min_size=1, max_size=4)),
    na=integer_field(st.integers(0, 2)),
    nb=integer_field(st.integers(1, 2)),
)
def test_from_theta_fuzz(theta: object, na: object, nb: object) -> None:
    model = check_contract(
        ("theta", "na", "nb", "dt"),
        lambda: admc.ARXModel.from_theta(theta, na, nb, 0.025),  # type: ignore[arg-type]
    )
    if model is not None:
        assert model.na == na and model.nb == nb
        np.testing.assert_array_equal(model.theta, np.asarray(theta, dtype=float))


@st.composite
def any_model(draw: st.DrawFn) -> admc.ARXModel:
    """Stable, unstable, integrating, oscillating and FIR models."""
    a = draw(
        st.one_of(
            st.lists(st.floats(-3.0, 3.0), min_size=0, max_size=3),
            st.sampled_from([[-1.0], [-2.0, 1.0], [-1.811, 0.8147], [-1.99, 1.0], [1.2], []]),
        )
    )
    return admc.ARXModel(a, draw(COEF_B), draw(st.sampled_from([0.025, 0.1, 1.0])))


@settings(max_examples=examples(80))
@given(model=any_model(), n=integer_field(st.integers(1, 2000)))
def test_step_response_fuzz(model: admc.ARXModel, n: object) -> None:
    s = check_contract(("n",), lambda: model.step_response(n))  # type: ignore[arg-type]
    if s is not None:
        assert s.shape == (n,) and np.isfinite(s).all() and np.abs(s).max() < MAX_MAGNITUDE
        # independent: scipy's lfilter on a unit step
        ref = arx_step_response(list(model.a), list(model.b), int(n))  # type: ignore[call-overload]
        np.testing.assert_allclose(s, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


@settings(max_examples=examples(60))
@given(model=any_model(), dt=number(st.floats(1e-3, 10.0)))
def test_resample_fuzz(model: admc.ARXModel, dt: object) -> None:
    out = check_contract(("dt",), lambda: model.resample(dt))  # type: ignore[arg-type]
    if out is not None:
        assert isinstance(out, admc.ARXModel) and out.dt == float(dt)  # type: ignore[arg-type]


@settings(max_examples=examples(80))
@given(
    u=vector_field(st.lists(st.floats(-1.0, 1.0), min_size=30, max_size=40), max_len=40),
    y=vector_field(st.lists(st.floats(-1.0, 1.0), min_size=30, max_size=40), max_len=40),
    na=integer_field(st.integers(0, 2)),
    nb=integer_field(st.integers(1, 2)),
    dt=number(st.just(0.025)),
)
def test_identify_arx_fuzz(u: object, y: object, na: object, nb: object, dt: object) -> None:
    model = check_contract(
        ("u", "y", "na", "nb", "dt", "theta"),
        lambda: admc.identify_arx(u, y, na, nb, dt),  # type: ignore[arg-type]
    )
    if model is not None:
        assert model.na == na and model.nb == nb and np.isfinite(model.theta).all()


@settings(max_examples=examples(60))
@given(
    kind=choice_field(["step", "prbs"]),
    n=integer_field(st.integers(0, 500)),
    amplitude=number(st.floats(-1.0, 1.0)),
    hold=integer_field(st.integers(1, 20)),
    seed=integer_field(st.integers(0, 100)),
)
def test_excitation_fuzz(
    kind: object, n: object, amplitude: object, hold: object, seed: object
) -> None:
    u = check_contract(
        ("kind", "n", "amplitude", "hold", "seed"),
        lambda: excitation(kind, n, amplitude, hold, seed),  # type: ignore[arg-type]
    )
    if u is not None:
        assert u.shape == (n,) and np.isfinite(u).all()
        assert np.abs(u).max(initial=0.0) <= abs(float(amplitude))  # type: ignore[arg-type]


SCENARIO_FLOATS = ("amplitude", "t_ref", "frequency", "ramp_duration", "disturbance", "t_dist",
                   "dist_duration", "noise_std", "t_mass", "t_thrust", "gust_std", "gust_tau",
                   "t_gust", "gust_duration", "h0", "t_end")  # fmt: skip
SCENARIO_FIELDS = ("name", "reference", "mass_change", "thrust_efficiency", *SCENARIO_FLOATS)


@st.composite
def scenario_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    kw: dict[str, Any] = {"reference": draw(st.sampled_from(["hold", "step", "ramp", "sinusoid"]))}
    for _ in range(draw(st.integers(0, 3))):
        name = draw(st.sampled_from(SCENARIO_FIELDS[1:]))
        if name == "reference":
            kw[name] = draw(choice_field(["step"]))
        else:
            kw[name] = draw(number(st.floats(0.1, 2.0)))
    return kw


@settings(max_examples=examples(120))
@given(name=st.one_of(st.just("case"), st.sampled_from([3, None])), kw=scenario_kwargs())
def test_scenario_fuzz(name: object, kw: dict[str, Any]) -> None:
    sc = check_contract(SCENARIO_FIELDS, lambda: admc.Scenario(name, **kw))  # type: ignore[arg-type]
    if sc is not None:
        for field in SCENARIO_FLOATS:
            v = getattr(sc, field)
            assert type(v) is float and not math.isnan(v)
        assert sc.t_end > 0 and math.isfinite(sc.setpoint(0.5))


BAD_DT = [0, -1, math.nan, math.inf, 1e-300, 1e300, "x", "0.025", True, 10**400, 1j, None]
BAD_T_END = [0.0, -1.0, math.nan, math.inf, 1e300, 10**400, "x", 1j, False]


@settings(max_examples=examples(40))
@given(
    dt=st.one_of(st.sampled_from([0.025, 0.05, 0.1]), st.sampled_from(BAD_DT)),
    t_end=st.one_of(st.sampled_from([None, 0.1, 0.3]), st.sampled_from(BAD_T_END)),
    seed=st.one_of(st.sampled_from([None, 0, 7]), st.sampled_from([-1, 1.5, "1", True, 2**70])),
    deadline=choice_field(["flag", "hold"]),
    preview=bool_field(),
)
def test_simulate_fuzz(dt: Any, t_end: Any, seed: Any, deadline: Any, preview: Any) -> None:
    scenario = admc.Scenario("short", reference="step", amplitude=0.5, t_ref=0.05, t_end=0.2)
    pid = admc.models.pid.altitude_pid()
    trace = check_contract(
        ("dt", "t_end", "seed", "deadline", "preview"),
        lambda: admc.simulate(
            admc.Quadrotor(), pid, scenario, dt, t_end, seed, deadline=deadline, preview=preview
        ),
    )
    if trace is not None:
        assert np.isfinite(trace.altitude).all() and np.isfinite(trace.thrust).all()
        assert trace.t.size == round((t_end or 0.2) / dt)


@settings(max_examples=examples(80))
@given(
    kp=number(st.floats(0.0, 10.0)),
    ki=number(st.floats(0.0, 10.0)),
    u_min=number(st.just(0.0)),
    u_max=number(st.just(10.0)),
    dt=number(st.just(0.025)),
    tt=st.one_of(st.none(), number(st.just(0.1))),
    anti_windup=bool_field(),
    setpoint_weight=number(st.floats(0.0, 1.0)),
)
def test_pid_gains_fuzz(**kw: Any) -> None:
    gains = check_contract(tuple(kw), lambda: admc.PIDGains(**kw))
    if gains is not None:
        pid = admc.PID(gains)
        for y in (0.0, math.nan, 1e308, -math.inf, 0.5):  # the loop: nothing raises
            u = pid.step(y, 1.0)
            assert gains.u_min <= u <= gains.u_max


@settings(max_examples=examples(80))
@given(
    name=st.sampled_from(
        [
            "mass",
            "arm_length",
            "drag_factor",
            "thrust_factor",
            "gravity",
            "inertia",
            "thrust_to_weight",
            "thrust_slew_rate",
        ]
    ),
    data=st.data(),
)
def test_quadrotor_params_fuzz(name: str, data: st.DataObject) -> None:
    value = data.draw(vector_field() if name == "inertia" else number(st.floats(0.1, 3.0)))
    params = check_contract((name,), lambda: admc.QuadrotorParams(**{name: value}))
    if params is not None:
        assert math.isfinite(params.hover_thrust) and params.max_thrust > params.hover_thrust


@settings(max_examples=examples(30))
@given(
    params=st.sampled_from([None, admc.QuadrotorParams(), "p", 3]),
    integrator=choice_field(["rk4", "cvodes"]),
    substeps=integer_field(st.integers(1, 3)),
)
def test_quadrotor_constructor_fuzz(params: Any, integrator: Any, substeps: Any) -> None:
    plant = check_contract(
        ("params", "integrator", "substeps"),
        lambda: admc.Quadrotor(params, integrator=integrator, substeps=substeps),
    )
    if plant is not None:
        assert math.isfinite(plant.altitude())


@settings(max_examples=examples(40))
@given(
    dt=number(st.just(0.025)),
    noise_std=number(st.floats(0.001, 0.1)),
    force_rate=number(st.floats(0.01, 0.5)),
)
def test_force_observer_fuzz(dt: Any, noise_std: Any, force_rate: Any) -> None:
    obs = check_contract(
        ("dt", "noise_std", "force_rate", "mass"),
        lambda: ForceObserver(dt=dt, noise_std=noise_std, force_rate=force_rate),
    )
    if obs is not None:
        assert math.isfinite(obs.force_std) and obs.force_std > 0
        for y in (0.0, math.nan, 1e308, 1.0):
            assert math.isfinite(obs.update(y))


# -- the examples of issue 11 (admc side) -----------------------------------------------------


@pytest.mark.parametrize("model", [admc.ARXModel((-1.0,), (0.1,), 0.025),
                                   admc.ARXModel((-2.0, 1.0), (0.1,), 0.025)])  # fmt: skip
def test_issue11_resample_integrator_is_a_problem_error(model: admc.ARXModel) -> None:
    # was: LinAlgError (A_d - I singular)
    with pytest.raises(admc.ProblemError, match=r"^dt: .*integrator"):
        model.resample(0.01)


def test_issue11_resample_huge_dt_is_a_problem_error() -> None:
    with pytest.raises(admc.ProblemError, match=r"^dt: "):
        admc.ARXModel.paper().resample(1e300)


@pytest.mark.parametrize("n", [math.nan, math.inf, 5.0, "5", True, 10**400])
def test_issue11_step_response_of_non_integers(n: object) -> None:
    # was: ValueError/OverflowError from int(nan)/int(inf)
    with pytest.raises(admc.ProblemError, match=r"^n: "):
        admc.ARXModel.paper().step_response(n)  # type: ignore[arg-type]


def test_issue11_from_theta_length_must_match() -> None:
    with pytest.raises(admc.ProblemError, match=r"^theta: expected 3 values"):
        admc.ARXModel.from_theta([0.1, 0.2], 2, 1, 0.025)
    # na < 0 made a wrong length look right (na + nb = 3 with na = -1, nb = 4)
    with pytest.raises(admc.ProblemError, match=r"^na: "):
        admc.ARXModel.from_theta([0.1, 0.2, 0.3], -1, 4, 0.025)
    with pytest.raises(admc.ProblemError, match=r"^theta: "):
        admc.ARXModel.from_theta(np.ones((3, 1)), 2, 1, 0.025)


def test_issue11_unstable_step_response_overflow_is_an_error() -> None:
    # was: inf entries returned silently; |s(k)| grows as 2^k, lfilter as the reference
    model = admc.ARXModel((-2.0,), (1.0,), 0.025)
    ref = arx_step_response([-2.0], [1.0], 400)
    k = int(np.argmax(~(np.abs(ref) < MAX_MAGNITUDE)))
    with pytest.raises(admc.ProblemError, match=rf"^n: .* at sample {k + 1} of 400"):
        model.step_response(400)
    np.testing.assert_allclose(model.step_response(100), ref[:100], rtol=1e-12)


@pytest.mark.parametrize(
    ("kw", "field"),
    [({"dt": 1e-300}, "dt"), ({"t_end": 1e300}, "dt"), ({"dt": "x"}, "dt"),
     ({"seed": -1}, "seed"), ({"t_end": 10**400}, "t_end")],
)  # fmt: skip
def test_issue11_simulate_bad_dt_t_end_seed(kw: dict[str, Any], field: str) -> None:
    scenario = admc.Scenario("short", t_end=0.2)
    with pytest.raises(admc.ProblemError, match=rf"^{field}: "):
        admc.simulate(admc.Quadrotor(), admc.models.pid.altitude_pid(), scenario, **kw)


def test_issue11_scenario_big_int() -> None:
    # was: OverflowError
    with pytest.raises(admc.ProblemError, match=r"^amplitude: "):
        admc.Scenario("x", amplitude=10**400)


@pytest.mark.parametrize("name", ["gravity", "mass", "thrust_factor"])
def test_subnormal_physical_parameters_are_rejected(name: str) -> None:
    # found by the long fuzz profile: gravity = 5e-324 made max_thrust == hover_thrust
    with pytest.raises(admc.ProblemError, match=rf"^{name}: .*>= 1e-100"):
        admc.QuadrotorParams(**{name: 5e-324})


def test_excitation_huge_hold_is_a_problem_error() -> None:
    # found by the long fuzz profile: OverflowError from np.repeat
    with pytest.raises(admc.ProblemError, match=r"^hold: "):
        excitation("prbs", 10, 0.1, 10**400)


def test_pid_huge_measurement_is_held_not_nan() -> None:
    # found by the long fuzz profile: y = 1e308 made v = -inf and the integral NaN, so
    # every later output was NaN
    gains = admc.PIDGains(kp=2.0, ki=72.0, u_min=0.0, u_max=10.0, setpoint_weight=0.0)
    pid = admc.PID(gains)
    ref = admc.PID(gains)
    for y in (0.0, 1e308, -1e200, 0.5):
        u = pid.step(y, 1.0)
        assert 0.0 <= u <= 10.0
    # the huge samples were held: the state is that of a PID that saw 0.0 then 0.5
    ref.step(0.0, 1.0)
    assert pid.last_output == ref.step(0.5, 1.0) and pid.integral == ref.integral
