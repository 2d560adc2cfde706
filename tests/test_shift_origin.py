"""Re-referencing the loop to a jump the filter re-synchronised to (``shift_origin``).

The references are symmetries, not numbers the code produced: a DMC on a step response with
unit DC gain and a PID with set-point weight 1 are translation invariant, so after
``shift_origin(δ)`` the shifted controller given ``y + δ`` and ``sp + δ`` must choose exactly
the moves the unshifted twin chooses on ``y`` and ``sp`` (the Python DMC, the C DMC and the
PID). At the cascade level: a 0.3 m bias step seen through 1 cm of noise moves the vehicle by
the bias, not beyond it (before the re-reference the DMC + filter overshot to 0.35-0.37 m: the
DMC corrected, as an output disturbance, a jump the PID was already correcting), and no
further than the PID alone moves it, within the noise, on every seed.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admc import DMC, SCENARIOS, Constraints, Quadrotor, simulate
from admc.codegen.build import compiler
from admc.models.pid import PID, tune_altitude_pid
from admc.sim.loops import admc_loop, dmc_loop, pid_loop

BOX = Constraints(u_min=-50.0, u_max=50.0, du_min=-0.1, du_max=0.1)


def _dmc(engine: str) -> DMC:
    s = 1.0 - 0.9 ** np.arange(1, 41)  # a unit-DC-gain loop, as the cascade's
    return DMC(s, 8, 3, 0.2, alpha=0.7, solver="daqp", u0=1.0, constraints=BOX, engine=engine)


def _twins(engine: str, ys: list[float], sp: float) -> tuple[DMC, DMC]:
    """Two controllers with the same past (DAQP's workspace does not deep-copy)."""
    pair = []
    for _ in range(2):
        c = _dmc(engine)
        for y in ys:
            c.step(y, sp)
        pair.append(c)
    return pair[0], pair[1]


_history = st.lists(st.floats(-0.5, 0.5), min_size=1, max_size=12)


@pytest.mark.parametrize("engine", ["python", "c"])
@settings(max_examples=40, deadline=None)
@given(
    history=_history,
    after=st.lists(st.floats(-0.5, 0.5), min_size=1, max_size=12),
    delta=st.floats(-3.0, 3.0),
    sp=st.floats(-1.0, 1.0),
    preview=st.booleans(),
)
def test_a_shifted_dmc_chooses_the_unshifted_moves(
    engine: str, history: list[float], after: list[float], delta: float, sp: float, preview: bool
) -> None:
    if engine == "c" and compiler() is None:
        pytest.skip("no C compiler on this machine: the C step cannot be built")
    a, b = _twins(engine, [1.0 + y for y in history], sp)
    b.shift_origin(delta)
    assert b.u_prev == pytest.approx(a.u_prev + delta, abs=1e-12)
    for k, y in enumerate(after):
        target: Any = sp
        if preview:  # a previewed trajectory moves with the origin too
            target = sp + 0.05 * np.sin(0.3 * (k + np.arange(1, 9)))
        ua = a.step(1.0 + y, target)
        ub = b.step(1.0 + y + delta, target + delta)
        assert ub - delta == pytest.approx(ua, abs=1e-9 * (1.0 + abs(delta)))
        np.testing.assert_allclose(b.plan, a.plan, rtol=0, atol=1e-9 * (1.0 + abs(delta)))


def test_a_shift_before_the_first_sample_or_not_finite_changes_nothing() -> None:
    a, b = _dmc("python"), _dmc("python")
    b.shift_origin(0.4)  # not started: the first measurement sets the origin anyway
    b.shift_origin(math.nan)
    assert b.step(1.2, 1.0) == a.step(1.2, 1.0)
    b.shift_origin(math.inf)
    assert b.step(1.1, 1.0) == a.step(1.1, 1.0)


@settings(max_examples=40, deadline=None)
@given(
    history=st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)), min_size=1),
    after=st.lists(st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5)), min_size=1),
    delta=st.floats(-3.0, 3.0),
)
def test_a_shifted_pid_gives_the_unshifted_thrust(history, after, delta: float) -> None:
    """Set-point weight 1, derivative on the measurement: the derivative must not see the
    shift, the proportional and integral terms see the same error."""
    gains = tune_altitude_pid(Quadrotor().params, 0.025)
    a = PID(gains)
    for y, r in history:
        a.step(1.0 + y, 1.0 + r)
        a.record_applied(a.last_output)
    b = copy.deepcopy(a)
    b.shift_origin(delta)
    for y, r in after:
        ua, ub = a.step(1.0 + y, 1.0 + r), b.step(1.0 + y + delta, 1.0 + r + delta)
        assert ub == pytest.approx(ua, rel=1e-9, abs=1e-9 * (1.0 + abs(delta)))
        a.record_applied(ua)
        b.record_applied(ub)


_FILTERED = {
    "DMC + filter": lambda: dmc_loop(solver="daqp", sigma_y=0.01, alpha=0.7),
    "ADMC": lambda: admc_loop(solver="daqp", variant="physical", sigma_y=0.01),
}


def test_a_bias_step_moves_the_vehicle_by_the_bias_not_beyond() -> None:
    """SCENARIOS["bias_step"] (0.3 m for 10 s) at 1 cm, seeds 0-7: the true altitude's peak
    excursion after the onset is within 4σ of the bias on every seed for the filtered DMC
    and the ADMC, and on average over the seeds no more than the PID alone's (a noisy run's
    peak moves by about σ from seed to seed; before the re-reference the DMC + filter's was
    1.6 cm above the PID's on average, 0.33-0.36 m)."""
    sc = SCENARIOS["bias_step"].with_(noise_std=0.01, t_end=17.0)

    def peak(ctl: Any, seed: int) -> float:
        tr = simulate(Quadrotor(), ctl, sc, seed=seed)
        after = tr.t >= sc.t_fault
        return float(np.abs(tr.altitude[after] - tr.setpoint[after]).max())

    seeds = range(8)
    reference = np.array([peak(pid_loop(), s) for s in seeds])
    for name, make in _FILTERED.items():
        got = np.array([peak(make(), s) for s in seeds])
        assert got.max() <= sc.fault_size + 4 * 0.01, name
        assert (got - reference).mean() <= 0.0, name
