"""Fuzz: the loop builders and the entry points issue 18 found unreached (``dmc_loop``,
``admc_loop`` in every variant, ``pid_loop``, ``admc.linear``'s ``loop_model``,
``force_responses`` and ``cascade_margins``, ``reference_trajectory``, ``ARXModel.simulate``,
``fit_percent``) and ``DMC`` on DAQP with a zero-width box.

Property (tests/fuzz_strategies.py, ``check_contract``): each returns or raises admc's own
ValueError whose message starts with a field of that entry point. A built loop is checked
against what it was asked for (horizons, the outer controller present); valid builds are kept
cheap (horizons up to 40, the cached models' sampling time) so the suite stays fast; the sizes
near the declared limits are tests/test_limits.py's.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc.models import linear
from admc.models.pid import altitude_pid
from admc.sim import loop_args
from admc.sim.loops import admc_loop, dmc_loop, pid_loop
from tests.conftest import loop_reference
from tests.fuzz_strategies import (
    NOT_NUMBERS,
    bool_field,
    check_contract,
    choice_field,
    examples,
    integer_field,
    number,
    vector_field,
)

GAINS = altitude_pid(None, 0.025).gains
PID_KEYS = ("omega", "zeta", "real_pole", "n_filter")
#: Keywords no builder takes, and ones only some variants take.
STRAY = ("dither", "nope", "observer", "reference", "estimate_mass", "always", "u0", "nominal")
#: The fields the builders name (their parameters, the keys they pass on, the PID's tuning).
LOOP_FIELDS = (
    "model", "dt", "variant", "p", "c", "r", "alpha", "constraints", "solver", "n_model", "h0",
    "params", "thrust_limits", "pid_tuning", "sigma_y", "filter_pid", *PID_KEYS,
    *loop_args.dmc_keywords(), *{k for v in loop_args.VARIANTS
                                 for k in loop_args.variant_keywords(v)},
    "supervisor", "filter", "rls", "tolerance", "p, c", *STRAY,
)  # fmt: skip


def _small(draw: st.DrawFn) -> dict[str, Any]:
    p = draw(st.integers(1, 40))
    return {"p": p, "c": draw(st.integers(1, min(p, 8)))}


def _value(draw: st.DrawFn, name: str) -> Any:
    """An awkward value for the named argument of a loop builder."""
    if name in ("p", "c", "n_model"):
        return draw(integer_field(st.integers(1, 60)))
    if name == "model":
        return draw(
            st.sampled_from(
                [None, "loop", "paper", "nope", "", 3, np.array([1, 2]), [1.0, 2.0],
                 admc.ARXModel.paper(), b"loop"]
            )
        )  # fmt: skip
    if name == "dt":
        return draw(number(st.sampled_from([0.025, 0.05])))
    if name == "variant":
        return draw(choice_field(loop_args.VARIANTS))
    if name == "solver":
        return draw(choice_field(["daqp", "osqp", "closed-form-clipped"]))
    if name in ("thrust_limits", "filter_pid", "adapt", "always", "feed_forward"):
        return draw(bool_field())
    if name == "constraints":
        return draw(st.sampled_from([None, admc.Constraints(0, 5, -0.05, 0.05), "box", 0, {}]))
    if name == "params":
        return draw(st.sampled_from([None, admc.QuadrotorParams(), "x", 1.0, {}]))
    if name == "pid_tuning":
        return draw(
            st.one_of(
                st.sampled_from([None, {}, 3, "omega", [("omega", 3.0)], {"nope": 1}, {1: 2}]),
                st.dictionaries(st.sampled_from(PID_KEYS), number(st.floats(0.5, 5.0))),
            )
        )
    if name in ("supervisor", "filter", "rls"):
        return draw(st.sampled_from([None, {}, "x", 3, {"nope": 1}, []]))
    if name == "sigma_y":
        return draw(st.one_of(st.none(), number(st.floats(0.005, 0.05))))
    return draw(number(st.floats(0.0, 0.95)))  # r, alpha, h0, tolerance, stray keys


@st.composite
def loop_kwargs(draw: st.DrawFn, names: tuple[str, ...]) -> dict[str, Any]:
    """Small valid horizons and one to three other arguments awkward."""
    kw = _small(draw)
    for name in draw(st.lists(st.sampled_from(names), min_size=1, max_size=3, unique=True)):
        kw[name] = _value(draw, name)
    return kw


DMC_LOOP_ARGS = ("model", "dt", "p", "c", "r", "alpha", "constraints", "solver", "n_model",
                 "h0", "params", "thrust_limits", "pid_tuning", "sigma_y", "filter_pid",
                 *STRAY)  # fmt: skip


def _built(ctl: Any, kw: dict[str, Any]) -> None:
    """A built cascade has the horizons it was asked for and a finite first command."""
    assert isinstance(ctl, admc.Cascade)
    dmc = getattr(ctl.outer, "dmc", ctl.outer)
    assert (dmc.p, dmc.c) == (kw["p"], kw["c"])
    assert math.isfinite(ctl.step(1.0, 1.0))


@settings(max_examples=examples(40))
@given(kw=loop_kwargs(DMC_LOOP_ARGS))
def test_dmc_loop_fuzz(kw: dict[str, Any]) -> None:
    ctl = check_contract(LOOP_FIELDS, lambda: dmc_loop(**kw))
    if ctl is not None:
        _built(ctl, kw)


@settings(max_examples=examples(40))
@given(
    variant=st.sampled_from(["physical", "force", "rls", "paper"]),
    kw=loop_kwargs((*DMC_LOOP_ARGS, "supervisor", "filter", "rls", "adapt", "tolerance")),
)
def test_admc_loop_fuzz(variant: str, kw: dict[str, Any]) -> None:
    if variant in ("rls", "paper"):  # keep valid builds on the cached models (dt = 0.025)
        kw.pop("dt", None)
        kw.pop("model", None)
    ctl = check_contract(LOOP_FIELDS, lambda: admc_loop(variant=variant, **kw))
    if ctl is not None:
        _built(ctl, kw)


@settings(max_examples=examples(40))
@given(
    variant=st.one_of(choice_field(loop_args.VARIANTS)),
    key=st.sampled_from(STRAY),
    value=st.one_of(st.just(0.02), NOT_NUMBERS),
)
def test_admc_loop_keywords_checked_against_the_variant(variant: Any, key: str, value: Any):
    def build() -> Any:
        return admc_loop(variant=variant, p=6, c=2, **{key: value})

    ctl = check_contract(LOOP_FIELDS, build)
    if ctl is None:
        return
    # accepted: the key is one of that variant's own (listed) keywords
    assert key in loop_args.variant_keywords(variant), (variant, key)


@settings(max_examples=examples(30))
@given(
    dt=number(st.sampled_from([0.025, 0.01])),
    sigma_y=st.one_of(st.none(), number(st.floats(0.005, 0.05))),
    tuning=st.dictionaries(st.sampled_from([*PID_KEYS, "nope", "kp"]), number(st.floats(0.5, 5))),
    params=st.sampled_from([None, admc.QuadrotorParams(), "x"]),
)
def test_pid_loop_fuzz(dt: Any, sigma_y: Any, tuning: dict[str, Any], params: Any) -> None:
    fields = ("dt", "sigma_y", "params", "nope", "kp", *PID_KEYS)
    ctl = check_contract(fields, lambda: pid_loop(dt, params, sigma_y=sigma_y, **tuning))
    if ctl is not None:
        assert math.isfinite(ctl.step(1.0, 1.0))


OBJECTS = st.sampled_from(["x", 1.0, None, 3, GAINS, admc.QuadrotorParams(), [], object()])


@settings(max_examples=examples(40))
@given(gains=OBJECTS, params=OBJECTS, n=integer_field(st.integers(2, 600)))
def test_linear_models_fuzz(gains: Any, params: Any, n: Any) -> None:
    model = check_contract(("gains", "params"), lambda: linear.loop_model(gains, params))
    if model is not None:  # the loop's DC gain is 1 (integral action)
        assert model.na == 4 and model.dc_gain == pytest.approx(1.0, rel=1e-9)
    out = check_contract(("gains", "params", "n"), lambda: linear.force_responses(gains, params, n))
    if out is not None:
        sd, sdz = out
        assert sd.size == sdz.size == int(n) and sdz[0] == 0.0


CASCADE = dmc_loop()
#: A cascade cheap to linearise (30 model samples; the default's 288 take seconds).
SMALL_CASCADE = dmc_loop(p=10, c=3, n_model=30)


@settings(max_examples=examples(20))
@given(
    cascade=st.sampled_from(["x", None, 3, pid_loop(), SMALL_CASCADE, SMALL_CASCADE]),
    params=st.sampled_from([None, None, "x", 1.0, admc.QuadrotorParams()]),
    feed_forward=st.one_of(st.none(), bool_field()),
    n_freq=integer_field(st.integers(2, 60)),
)
def test_cascade_margins_fuzz(cascade: Any, params: Any, feed_forward: Any, n_freq: Any) -> None:
    fields = ("cascade", "params", "feed_forward", "n_freq")
    out = check_contract(
        fields, lambda: linear.cascade_margins(cascade, params, feed_forward=feed_forward,
                                               n_freq=n_freq)
    )  # fmt: skip
    if out is not None:  # a spectral radius is a non-negative number; margins are numbers
        assert out.spectral_radius >= 0.0 and not math.isnan(out.outer.gain_margin_db)


@settings(max_examples=examples(100))
@given(
    y=number(st.floats(-5, 5)),
    setpoint=vector_field(st.lists(st.floats(-5, 5), min_size=1, max_size=12)),
    alpha=number(st.floats(0.0, 0.99)),
)
def test_reference_trajectory_fuzz(y: Any, setpoint: Any, alpha: Any) -> None:
    out = check_contract(
        ("y", "setpoint", "alpha"), lambda: admc.reference_trajectory(y, setpoint, alpha)
    )
    if out is not None:  # against eq. (16) by an explicit loop (tests/conftest.py)
        ref = loop_reference(float(y), np.asarray(setpoint, dtype=float), float(alpha))
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)


@settings(max_examples=examples(100))
@given(u=vector_field(st.lists(st.floats(-5, 5), min_size=0, max_size=30)))
def test_arx_simulate_fuzz(u: Any) -> None:
    model = admc.ARXModel.paper()
    y = check_contract(("u",), lambda: model.simulate(u))
    if y is not None:  # from rest, y(k) = -a1 y(k-1) - a2 y(k-2) + b1 u(k-1), by hand
        uu = np.asarray(u, dtype=float).ravel()
        ref = np.zeros(uu.size)
        for k in range(1, uu.size):
            ref[k] = 1.811 * ref[k - 1] - 0.8147 * (ref[k - 2] if k >= 2 else 0.0)
            ref[k] += 0.0044 * uu[k - 1]
        np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-12)


@settings(max_examples=examples(100))
@given(
    model=st.sampled_from([admc.ARXModel.paper(), "x", None]),
    u=vector_field(st.lists(st.floats(-1, 1), min_size=2, max_size=20)),
    y=vector_field(st.lists(st.floats(-1, 1), min_size=2, max_size=20)),
)
def test_fit_percent_fuzz(model: Any, u: Any, y: Any) -> None:
    fit = check_contract(("model", "u", "y", "u, y"), lambda: admc.fit_percent(model, u, y))
    if fit is not None:
        assert fit <= 100.0 or math.isclose(fit, 100.0)


# ------------------------------------------------------------------- issue 18's cases


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda: dmc_loop(p="20"), "p"),
        (lambda: admc_loop(p=2**63), "p"),
        (lambda: admc_loop(n_model=2**63), "n_model"),
        (lambda: admc_loop(p=1e9), "p"),
        (lambda: admc_loop(p=math.nan), "p"),
        (lambda: admc_loop(variant="force", dither=0.02), "dither"),
        (lambda: admc_loop(variant="physical", dither=0.02), "dither"),
        (lambda: dmc_loop(pid_tuning=3), "pid_tuning"),
        (lambda: dmc_loop(pid_tuning={"kp": 1.0}), "pid_tuning"),
        (lambda: dmc_loop(model=np.array([1, 2])), "model"),
        (lambda: linear.loop_model("x"), "gains"),
        (lambda: linear.loop_model(GAINS, params=1.0), "params"),
        (lambda: linear.cascade_margins("x"), "cascade"),
        (lambda: linear.cascade_margins(CASCADE, params="x"), "params"),
        (lambda: linear.cascade_margins(CASCADE, n_freq=0), "n_freq"),
        (lambda: admc.fit_percent(admc.ARXModel.paper(), "abc", [1.0, 2.0]), "u"),
        (lambda: admc.reference_trajectory(0.0, 5, 0.5), "setpoint"),
        (lambda: admc.reference_trajectory(10**400, [1.0], 0.5), "y"),
        (lambda: admc.reference_trajectory(0.0, [1j, 2.0], 0.5), "setpoint"),
        (lambda: admc.reference_trajectory(0.0, [1.0], 0.5 + 0j), "alpha"),
        (lambda: pid_loop(kp=1.0), "kp"),
        # found by the long profile: an array compared with "identified"; dt = 1 s, where
        # the default PID is unstable, overflowed the thrust rows ("step_response: ...")
        (lambda: admc_loop(variant="rls", reference=np.array([1.0, 2.0])), "reference"),
        (lambda: dmc_loop(dt=1), "dt, pid_tuning"),
        (lambda: admc_loop(dt=0.2), "dt, pid_tuning"),
        (lambda: dmc_loop(dt=1.35e33), "dt"),
        (lambda: pid_loop(655612530.0, sigma_y=0.03125), "dt"),  # the filter had no solution
        # the long profile: a derived gain out of range ('tf: ...') or a native division
        (lambda: dmc_loop(pid_tuning={"omega": 1e-300}), "dt, pid_tuning"),
        (lambda: pid_loop(n_filter=1e-300), "dt, n_filter"),
        (lambda: dmc_loop(pid_tuning={"omega": 0.0}), r"pid_tuning\.omega"),
    ],
)
def test_issue18_entry_points_name_the_field(call: Any, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}: "):
        call()


def test_issue18_empty_input_simulates_to_an_empty_output() -> None:
    out = admc.ARXModel.paper().simulate([])
    assert out.shape == (0,)


@pytest.mark.parametrize("value", [False, 0, "", []])
def test_issue18_falsy_constraints_in_a_problem_mapping_are_refused(value: Any) -> None:
    from admc.apps.cli.solve import problem_from_json

    data = {"step_response": [1.0, 1.0], "p": 2, "c": 1, "r": 0.1, "y": 0.0,
            "free_response": [0.0, 0.0], "setpoint": 1.0, "u_prev": 0.0}  # fmt: skip
    with pytest.raises(admc.ProblemError, match=r"^constraints: "):
        problem_from_json({**data, "constraints": value})
    # null and {} are "no constraints" (docs/cli.md)
    assert problem_from_json({**data, "constraints": None}).constraints.is_unbounded
    assert problem_from_json({**data, "constraints": {}}).constraints.is_unbounded


@pytest.mark.parametrize("u0", [5.0, 0.0])
def test_issue18_daqp_zero_width_box_is_a_status_as_with_osqp(u0: float) -> None:
    # DAQP refused this model at setup (exit flag -6, OVERDETERMINED_INITIAL: every row has
    # l == u) with a SolverError naming no field, where OSQP accepts it; now both build, and
    # a step the backend cannot answer falls back (docs/reliability.md)
    s = np.full(10, 0.5)
    zero = admc.Constraints(0.0, 0.0, 0.0, 0.0)
    for solver in ("daqp", "osqp"):
        ctl = admc.DMC(s, 5, 2, 0.1, constraints=zero, solver=solver, u0=u0)
        commands = [ctl.step(0.0, 1.0) for _ in range(3)]
        # du = 0 is forced by the slew box: the input stays where it started
        assert commands == [u0, u0, u0], (solver, commands)
        if u0 != 0.0:  # outside the box with no slew allowed: no solution, a fallback each step
            assert ctl.n_fallbacks == 3 and ctl.last_status.value != "optimal", solver
