"""``DMC.set_output_scale`` (the thrust rows after a refresh, issue 15 item 2).

Against independent references: a DMC scaled by ``k`` flies as a DMC *constructed* with the
auxiliary step response times ``k`` (its own Toeplitz rows, its own backend set-up), on the
Python backends and the C engine; after the default ADMC refreshes its PID's gains, its DMC's
thrust rows are python-control's command-to-thrust step response of the scaled PID on the
plant of the refreshed mass; bad scales change nothing and raise nothing."""

from __future__ import annotations

import dataclasses
import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc.codegen.build import compiler
from admc.models.pid import command_to_thrust
from tests.conftest import arx_step_response

A, B = [-1.5, 0.56], [0.05]
CONS = admc.Constraints(u_min=-2.0, u_max=2.0, du_min=-0.3, du_max=0.3)
G = 2.0 * 0.8 ** np.arange(30) + 0.5


def _dmc(scale_in_rows: float, solver: str, engine: str = "python") -> admc.DMC:
    oc = admc.OutputConstraint(
        G * scale_in_rows, lower=4.0, upper=5.8, rate_lower=-0.6, rate_upper=0.6, horizon=6
    )
    return admc.DMC(
        arx_step_response(A, B, 60),
        8,
        4,
        0.1,
        alpha=0.5,
        constraints=CONS,
        solver=solver,
        output_constraint=oc,
        z0=5.0,
        engine=engine,
    )


def _fly(dmc: admc.DMC, ys: list[float]) -> list[float]:
    out = []
    for k, y in enumerate(ys):
        out.append(dmc.step(y, 1.0))
        dmc.record_output(5.0 + 0.4 * math.sin(k))  # the thrust limits bind on some samples
    return out


@pytest.mark.parametrize(
    ("solver", "engine"), [("daqp", "python"), ("osqp", "python"), ("daqp", "c")]
)
@settings(max_examples=15, deadline=None)
@given(scale=st.floats(0.4, 3.0), ys=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=12))
def test_a_scaled_dmc_flies_as_one_built_with_the_scaled_rows(
    solver: str, engine: str, scale: float, ys: list[float]
) -> None:
    if engine == "c" and compiler() is None:
        pytest.skip("no C compiler on this machine: the C engine cannot be built")
    scaled = _dmc(1.0, solver, engine)
    scaled.set_output_scale(scale)
    built = _dmc(scale, solver, engine)
    assert scaled.output_scale == scale and scaled.n_output_scale_rejected == 0
    # OSQP stops at its tolerances (the DMC's settings), DAQP solves to rounding
    tol = 1e-9 if solver == "daqp" else 1e-5
    np.testing.assert_allclose(_fly(scaled, ys), _fly(built, ys), rtol=0, atol=tol)


def test_the_limits_bind_so_the_rows_matter() -> None:
    """The comparison above can fail: unscaled, the same flight differs (the thrust rows bind)."""
    ys = [0.2, -0.5, 0.9, 0.1, -0.3, 0.6]
    assert not np.allclose(_fly(_dmc(1.0, "daqp"), ys), _fly(_dmc(2.0, "daqp"), ys), atol=1e-6)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, 1e200])
def test_a_bad_scale_changes_nothing_and_raises_nothing(bad: float) -> None:
    dmc = _dmc(1.0, "daqp")
    rows = dmc._aux.A.copy()
    dmc.set_output_scale(bad)
    assert dmc.output_scale == 1.0 and np.array_equal(dmc._aux.A, rows)


@pytest.mark.parametrize("engine", ["python", "c"])
def test_after_a_refresh_the_thrust_rows_are_the_scaled_pids(engine: str) -> None:
    """Payload +80 % at 2 cm: the ADMC refreshes its model mass M and scales its PID by
    M/m0; its DMC's thrust rows are then python-control's step response of command to thrust
    of that PID on the plant of mass M (`command_to_thrust`, C_r / (1 + C_y G))."""
    if engine == "c" and compiler() is None:
        pytest.skip("no C compiler on this machine: the C engine cannot be built")
    cascade = admc.admc_loop(sigma_y=0.02, engine=engine)
    scenario = admc.SCENARIOS["payload80"].with_(noise_std=0.02, t_end=8.0)
    admc.simulate(admc.Quadrotor(), cascade, scenario, seed=1)
    pid, dmc = cascade.inner, cascade.outer
    s = pid.gain_scale
    assert cascade.adaptation.n_refresh >= 1 and s > 1.5
    assert dmc.output_scale == s
    g = pid.gains
    scaled = dataclasses.replace(g, kp=g.kp * s, ki=g.ki * s, kd=g.kd * s)
    params = admc.QuadrotorParams()
    plant = dataclasses.replace(params, mass=cascade.adaptation.model_mass)
    n = dmc._aux.g.size
    _, ref = control.step_response(command_to_thrust(scaled, plant), T=np.arange(n) * g.dt)
    ref = np.ravel(ref)
    np.testing.assert_allclose(dmc._aux.g, ref, rtol=1e-10, atol=1e-9 * np.abs(ref).max())


def test_a_refused_rescale_keeps_the_rows_and_is_not_retried_every_sample() -> None:
    """A backend that refuses the new rows: the old ones stay (and the QP keeps solving on
    them), the refusal counts once, and the same scale is not tried again on every sample —
    another scale is."""
    import solvers

    dmc = _dmc(1.0, "daqp")
    rows = dmc._aux.A.copy()
    calls = []

    def refuse(**kw: object) -> None:
        calls.append(kw)
        raise solvers.SolverError("refused (test)")

    dmc._backend.update = refuse  # type: ignore[method-assign]
    for _ in range(3):
        dmc.set_output_scale(1.5)
    assert dmc.n_output_scale_rejected == 1 and len(calls) == 1
    assert dmc.output_scale == 1.0 and np.array_equal(dmc._aux.A, rows)
    assert np.array_equal(dmc._A[2 * dmc.c :], rows)
    assert math.isfinite(dmc.step(0.0, 1.0))  # the rebuilt backend solves on the old rows
    dmc.set_output_scale(1.6)
    assert dmc.n_output_scale_rejected == 2 and len(calls) == 2


def test_a_scaled_dmc_compiled_to_c_starts_from_its_built_rows() -> None:
    """The scale is state, like the PID's gain scale: a cascade compiled to C after its DMC
    was scaled gets the rows as built (and rescales them when its PID says so), so it flies
    as the Python cascade does after a reset — not on the scaled rows taken as nominal."""
    if compiler() is None:
        pytest.skip("no C compiler on this machine: the C engine cannot be built")
    scenario = admc.SCENARIOS["step"].with_(t_end=4.0)
    scaled = admc.admc_loop(sigma_y=0.02)
    scaled.outer.set_output_scale(1.75)
    in_c = admc.simulate(admc.Quadrotor(), scaled, scenario, seed=1, engine="c")
    fresh = admc.simulate(admc.Quadrotor(), admc.admc_loop(sigma_y=0.02), scenario, seed=1)
    np.testing.assert_allclose(in_c.thrust, fresh.thrust, rtol=0, atol=1e-9)
