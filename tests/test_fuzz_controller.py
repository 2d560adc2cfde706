"""Fuzz: the controllers and estimator (DMC, AdaptiveDMC, ForceAdaptiveDMC, the supervisors'
configs, RLS): constructors get awkward values; ``step``/``update`` get any float sequence.

Property: a constructor returns a valid object or raises admc's own ValueError naming a field;
inside ``step``/``update`` nothing raises, every input is finite, inside the thrust box and
within the slew limit of the previous one, and the RLS estimate stays finite and bounded.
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
from admc.adaptive import ForceAdaptiveDMC, ForceSupervisorConfig
from admc.estimation.kalman import ForceObserver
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

S30 = arx_step_response([-1.811, 0.8147], [0.0044], 30)
BOX = admc.Constraints(u_min=-1.0, u_max=1.5, du_min=-0.25, du_max=0.25)

#: Measurements and set-points inside a loop: anything a float can be, and numpy scalars.
LOOP_VALUE = st.one_of(
    st.floats(-3.0, 3.0),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e150, 1e99, 1e100, -1e-300]),
    st.builds(np.float64, st.floats(-3.0, 3.0)),
    st.builds(np.float32, st.floats(-3.0, 3.0)),
    st.integers(-3, 3),
)

DMC_FIELDS = ("step_response", "p", "c", "r", "alpha", "constraints", "solver", "n_model", "u0",
              "fast_path", "solver_settings", "output_constraint", "z0", "disturbance_response",
              "disturbance_output_response")  # fmt: skip


@st.composite
def dmc_kwargs(draw: st.DrawFn, awkward: bool = True) -> dict[str, Any]:
    p = draw(st.integers(1, 12))
    kw: dict[str, Any] = {
        "step_response": S30,
        "p": p,
        "c": draw(st.integers(1, p)),
        "r": draw(st.floats(1e-3, 1.0)),
        "alpha": draw(st.floats(0.0, 0.9)),
        "constraints": BOX,
        "solver": draw(st.sampled_from(["daqp", "osqp", "closed-form", "closed-form-clipped"])),
    }
    if awkward and draw(st.booleans()):
        name = draw(st.sampled_from(DMC_FIELDS))
        if name in ("p", "c", "n_model"):
            kw[name] = draw(integer_field())
        elif name in ("step_response", "disturbance_response"):
            kw[name] = draw(vector_field())
        elif name == "disturbance_output_response":
            kw["output_constraint"] = admc.OutputConstraint(S30[:5], -10.0, 10.0)
            kw[name] = draw(vector_field())
        elif name == "solver":
            kw[name] = draw(choice_field(["daqp", "closed-form"]))
        elif name == "fast_path":
            kw[name] = draw(bool_field())
        elif name == "constraints":
            kw[name] = draw(st.sampled_from([(0, 1), "box", 1.0, {"u_min": 0.0}]))
        elif name == "output_constraint":
            kw[name] = draw(st.sampled_from([(0, 1), "z", S30]))
        elif name == "solver_settings":
            kw[name] = draw(
                st.sampled_from([[1], "eps", 3, {"eps_abs": "x"}, {1: 2}, {"nonsense": 1}])
            )
        else:
            kw[name] = draw(number())
    return kw


@settings(max_examples=examples(120))
@given(kw=dmc_kwargs())
def test_dmc_constructor_fuzz(kw: dict[str, Any]) -> None:
    ctl = check_contract(DMC_FIELDS, lambda: admc.DMC(**kw))
    if ctl is not None:
        assert np.isfinite(ctl.H).all() and ctl.u_prev == float(kw.get("u0", 0.0))


def _check_inputs(us: list[float], cons: admc.Constraints, u0: float) -> None:
    prev = u0
    for u in us:
        assert type(u) is float and math.isfinite(u)
        assert cons.u_min - 1e-9 <= u <= cons.u_max + 1e-9
        assert cons.du_min - 1e-9 <= u - prev <= cons.du_max + 1e-9
        prev = u


@settings(max_examples=examples(60))
@given(
    kw=dmc_kwargs(awkward=False),
    u0=st.floats(-1.0, 1.5),
    samples=st.lists(st.tuples(LOOP_VALUE, LOOP_VALUE), min_size=1, max_size=25),
)
def test_dmc_step_never_raises(kw: dict[str, Any], u0: float, samples: list) -> None:
    ctl = admc.DMC(**kw, u0=u0)
    us = [ctl.step(y, sp) for y, sp in samples]  # nothing may raise here
    if kw["solver"] != "closed-form":  # the plain closed form ignores the bounds by definition
        _check_inputs(us, BOX, u0)
    else:
        assert all(math.isfinite(u) for u in us)


@settings(max_examples=examples(80))
@given(
    on=number(st.floats(0.01, 1.0)),
    off=number(st.floats(0.001, 0.5)),
    confirm=integer_field(st.integers(1, 10)),
    dwell=integer_field(st.integers(0, 50)),
    warmup=integer_field(st.integers(0, 50)),
    gain_on=number(st.just(math.inf)),
    gain_off=number(st.floats(0.01, 1.0)),
)
def test_supervisor_config_fuzz(**kw: Any) -> None:
    fields = ("on_threshold", "off_threshold", "confirm", "dwell", "warmup", "gain_on", "gain_off")
    args = {"on_threshold": kw.pop("on"), "off_threshold": kw.pop("off"), **kw}
    cfg = check_contract(fields, lambda: admc.SupervisorConfig(**args))
    if cfg is not None:
        assert 0 < cfg.off_threshold < cfg.on_threshold and type(cfg.confirm) is int


@settings(max_examples=examples(60))
@given(
    z_on=number(st.floats(1.0, 6.0)),
    z_off=number(st.floats(0.0, 1.0)),
    min_force=number(st.floats(0.0, 1.0)),
    confirm=integer_field(st.integers(1, 10)),
    dwell=integer_field(st.integers(0, 50)),
    warmup=integer_field(st.integers(0, 50)),
)
def test_force_supervisor_config_fuzz(**kw: Any) -> None:
    cfg = check_contract(tuple(kw), lambda: ForceSupervisorConfig(**kw))
    if cfg is not None:
        assert cfg.z_off < cfg.z_on and math.isfinite(cfg.min_force)


RLS_FIELDS = ("n_params", "lam", "rho", "theta0", "trace_max")


@settings(max_examples=examples(120))
@given(
    n=integer_field(st.integers(1, 4)),
    lam=number(st.floats(0.5, 1.0)),
    rho=number(st.floats(1e-3, 1e8)),
    theta0=st.one_of(st.none(), vector_field(max_len=4)),
    trace_max=st.one_of(st.none(), number(st.just(math.inf))),
)
def test_rls_constructor_fuzz(**kw: Any) -> None:
    est = check_contract(
        RLS_FIELDS,
        lambda: admc.RLS(kw["n"], kw["lam"], kw["rho"], kw["theta0"], trace_max=kw["trace_max"]),
    )
    if est is not None:
        assert np.isfinite(est.theta).all() and np.abs(est.theta).max(initial=0) < MAX_MAGNITUDE


@settings(max_examples=examples(60))
@given(
    theta0=st.lists(
        st.sampled_from([0.0, 1.0, -1.0, 1e99, -1e99, 1e50, 1e-300]), min_size=3, max_size=3
    ),
    samples=st.lists(
        st.tuples(st.lists(LOOP_VALUE, min_size=3, max_size=3), LOOP_VALUE), max_size=40
    ),
)
def test_rls_update_never_raises(theta0: list[float], samples: list) -> None:
    est = admc.RLS(3, theta0=theta0)
    for phi, y in samples:
        theta = est.update(np.array(phi, dtype=float), y)
        assert np.isfinite(theta).all() and np.abs(theta).max() < MAX_MAGNITUDE
    assert math.isfinite(est.trace_P) and est.trace_P > 0
    assert est.n_updates + est.n_rejected == len(samples)
    P = est.P
    np.testing.assert_array_equal(P, P.T)
    eig = np.linalg.eigvalsh(P)  # P = U D U' is PD by construction; dense P is within rounding
    assert eig.max() > 0 and eig.min() >= -1e-12 * eig.max()


ADMC_FIELDS = ("nominal", "p", "c", "r", "alpha", "constraints", "solver", "n_model", "u0",
               "rls", "supervisor", "adapt", "refresh", "reference", "dither", "dither_hold",
               "dither_seed", "gain_bound", "min_excitation", "disturbance_model",
               "theta0")  # fmt: skip


@st.composite
def admc_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    kw: dict[str, Any] = {"p": 10, "c": 3, "r": 0.01, "constraints": BOX, "solver": "daqp",
                          "n_model": 40}  # fmt: skip
    name = draw(st.sampled_from([*ADMC_FIELDS, "none", "none"]))
    if name in ("p", "c", "n_model", "refresh", "dither_hold", "dither_seed"):
        kw[name] = draw(integer_field())
    elif name in ("nominal", "reference", "disturbance_model"):
        kw[name] = draw(
            st.sampled_from(
                ["paper", 3, S30, admc.ARXModel((-1.9, 0.95), (0.01,), 0.025),
                 admc.ARXModel((-2.5, 1.2), (0.01,), 0.025)]  # the last is unstable
            )
        )  # fmt: skip
    elif name == "rls":
        kw[name] = draw(st.sampled_from(["x", 3, admc.RLS(2), admc.RLS(3)]))
    elif name == "supervisor":
        kw[name] = draw(st.sampled_from(["x", admc.SupervisorConfig(), ForceSupervisorConfig()]))
    elif name == "solver":
        kw[name] = draw(choice_field(["daqp", "closed-form-clipped"]))
    elif name == "adapt":
        kw[name] = draw(bool_field())
    elif name == "constraints":
        kw[name] = draw(st.sampled_from([None, "box", (0, 1)]))
    elif name == "theta0":
        theta0 = draw(vector_field(max_len=4))
        kw["rls"] = check_contract(("theta0",), lambda: admc.RLS(3, theta0=theta0))
    elif name != "none":
        kw[name] = draw(number())
    return kw


@settings(max_examples=examples(60))
@given(kw=admc_kwargs())
def test_adaptive_constructor_fuzz(kw: dict[str, Any]) -> None:
    ctl = check_contract(ADMC_FIELDS, lambda: admc.AdaptiveDMC(**kw))
    if ctl is not None:
        assert ctl.mode == "nominal" and np.isfinite(ctl.dmc.H).all()


@settings(max_examples=examples(25))
@given(
    theta0=st.lists(
        st.sampled_from([1.0, -1.0, 0.0, 1e99, -1e99, 5e98, 1e-300]), min_size=3, max_size=3
    ),
    dither=st.sampled_from([0.0, 0.02]),
    samples=st.lists(st.tuples(LOOP_VALUE, LOOP_VALUE), min_size=1, max_size=40),
)
def test_adaptive_step_never_raises(theta0: list[float], dither: float, samples: list) -> None:
    # issue 11: theta0 near +-1e308 raised OverflowError from math.fsum inside step; the
    # constructor now bounds theta0 (below 1e100) and RLS never leaves that bound
    ctl = admc.AdaptiveDMC(
        p=10, c=3, r=0.01, constraints=BOX, solver="daqp", n_model=40, dither=dither,
        rls=admc.RLS(3, theta0=theta0), supervisor=admc.SupervisorConfig(warmup=0, dwell=0,
        confirm=1),
    )  # fmt: skip
    us = [ctl.step(y, sp) for y, sp in samples]
    _check_inputs(us, BOX, 0.0)
    assert np.isfinite(ctl.rls.theta).all()


@settings(max_examples=examples(40))
@given(
    name=st.sampled_from(
        [
            "observer",
            "alpha_disturbance",
            "deadband",
            "adapt",
            "always",
            "supervisor",
            "disturbance_response",
            "none",
        ]
    ),
    data=st.data(),
)
def test_force_adaptive_constructor_fuzz(name: str, data: st.DataObject) -> None:
    kw: dict[str, Any] = {"disturbance_response": S30, "observer": ForceObserver()}
    if name == "observer":
        kw[name] = data.draw(st.sampled_from([None, "obs", 3.0]))
    elif name in ("alpha_disturbance", "deadband"):
        kw[name] = data.draw(number())
    elif name in ("adapt", "always"):
        kw[name] = data.draw(bool_field())
    elif name == "supervisor":
        kw[name] = data.draw(st.sampled_from(["x", admc.SupervisorConfig(), 3]))
    elif name == "disturbance_response":
        kw[name] = data.draw(vector_field())
    fields = ("observer", "alpha_disturbance", "alpha", "deadband", "adapt", "always",
              "supervisor", "disturbance_response")  # fmt: skip
    ctl = check_contract(
        fields, lambda: ForceAdaptiveDMC(S30, 10, 3, 0.01, constraints=BOX, solver="daqp", **kw)
    )
    if ctl is not None:
        u = ctl.step(0.0, 1.0)
        assert math.isfinite(u)


# -- the examples of issue 11 (admc side) -----------------------------------------------------


def test_issue11_dmc_negative_p_is_a_problem_error() -> None:
    # was: ValueError from np.zeros before validation
    with pytest.raises(admc.ProblemError, match=r"^p, c: "):
        admc.DMC(S30, p=-1, c=1, r=0.1)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"r": 10**400}, "r"),
        ({"u0": 10**400}, "u0"),
        ({"alpha": 10**400}, "alpha"),
        ({"solver_settings": [1]}, "solver_settings"),  # was: TypeError
        ({"r": "0.1"}, "r"),
    ],
)
def test_issue11_dmc_conversions(kw: dict[str, Any], field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}: "):
        admc.DMC(S30, 5, 2, **{"r": 0.1, **kw})


def test_issue11_adaptive_rls_x_is_a_type_error() -> None:
    # was: AttributeError
    with pytest.raises(admc.InputTypeError, match=r"^rls: ") as info:
        admc.AdaptiveDMC(rls="x")  # type: ignore[arg-type]
    assert isinstance(info.value, TypeError)


def test_issue11_supervisor_config_big_int() -> None:
    # was: OverflowError
    with pytest.raises(admc.ProblemError, match=r"^on_threshold: "):
        admc.SupervisorConfig(on_threshold=10**400)


@pytest.mark.parametrize("value", [1e308, -1e308, 1e100])
def test_issue11_rls_theta0_near_1e308_is_rejected_up_front(value: float) -> None:
    with pytest.raises(admc.ProblemError, match=r"^theta0: .*magnitude"):
        admc.RLS(3, theta0=[value, value, 0.0])


def test_issue11_adaptive_step_with_a_large_estimate_does_not_overflow() -> None:
    # the largest theta0 allowed, and a measurement that drives the estimate further
    ctl = admc.AdaptiveDMC(
        p=10, c=3, r=0.01, constraints=BOX, solver="daqp", n_model=40,
        rls=admc.RLS(3, theta0=[9e99, 9e99, -9e99]),
    )  # fmt: skip
    for y in (0.0, 1e99, -1e99, 1e308, 0.5, 0.0):
        u = ctl.step(y, 1.0)
        assert math.isfinite(u) and BOX.u_min <= u <= BOX.u_max
    assert np.abs(ctl.rls.theta).max() < MAX_MAGNITUDE


def test_rls_huge_n_params_is_a_problem_error() -> None:
    # found by the long fuzz profile: ValueError "Maximum allowed dimension exceeded"
    with pytest.raises(admc.ProblemError, match=r"^n_params: "):
        admc.RLS(10**400)


def test_dmc_backend_refusing_the_model_names_the_solver() -> None:
    # found by the long fuzz profile (AdaptiveDMC with r = 1e41 on daqp): the backend's
    # setup error reached the caller naming no field
    with pytest.raises(admc.ProblemError, match=r"^solver: 'daqp' refuses this model .*NONCONVEX"):
        admc.DMC(S30 * 1e48, 5, 2, 0.0, constraints=BOX, solver="daqp")
    # the same model is fine for another backend (the data is valid)
    ctl = admc.DMC(S30 * 1e48, 5, 2, 0.0, constraints=BOX, solver="closed-form-clipped")
    assert math.isfinite(ctl.step(0.0, 1.0))
