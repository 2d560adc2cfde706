"""The outer controller conditioned on the PID's saturation (``Cascade.condition``).

References: the PID's own arithmetic (a copy of the PID taken before the sample, stepped at the
effective command, must give exactly the applied thrust as its unclamped output: the
definition of Hanus' realisable reference), the oscillation flag of :mod:`admc.sim.metrics`
(known by hand in tests/test_bench_cases.py), and the same cascade with ``condition=False``.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from admc import SCENARIOS, Quadrotor, simulate
from admc.apps.bench.cases import run_metrics
from admc.sim.cascade import CONDITION_SAMPLES
from admc.sim.loops import dmc_loop
from admc.sim.presets import ROBUST_TUNING_FIRST


def _payload80() -> tuple[Any, Quadrotor, float, np.ndarray, np.ndarray]:
    """Payload +80 % noise free, 6 s at 25 ms, for a loop stepped by hand: the scenario, the
    plant at its start, dt, the sample times and the plant's mass at each."""
    sc = SCENARIOS["payload80"]
    plant = Quadrotor()
    plant.reset(sc.h0)
    dt = 0.025
    t = np.arange(round(6.0 / dt)) * dt
    _, masses, _ = sc.profiles(t, plant.params.mass)
    return sc, plant, dt, t, masses


def test_the_effective_command_makes_the_pid_ask_for_the_applied_thrust() -> None:
    """Payload +80 % noise free: the thrust sits on T_max for seconds. On every sample where
    the DMC's command was replaced, the PID as it was before the sample, stepped at the new
    command, asks for the applied thrust exactly; it is replaced only after CONDITION_SAMPLES
    clamped samples in a row."""
    ctl = dmc_loop(solver="daqp", sigma_y=0.005)
    sc, plant, dt, t, masses = _payload80()
    replaced = clamped_in_a_row = 0
    for k in range(t.size):
        plant.set_mass(masses[k])
        before = copy.deepcopy(ctl.inner)
        thrust = ctl.step(plant.altitude(), sc.setpoint(t[k]))
        plant.step(thrust, dt, 0.0)
        applied = plant.last_thrust
        command = ctl.last_command
        ctl.record_applied(applied)
        clamped = ctl.inner.last_unsaturated - applied > 1e-6  # the upper limit, here
        clamped_in_a_row = clamped_in_a_row + 1 if clamped else 0
        if ctl.outer.u_prev != command:
            replaced += 1
            assert clamped_in_a_row >= CONDITION_SAMPLES
            before.step(ctl.estimator.altitude, ctl.outer.u_prev)
            assert before.last_unsaturated == pytest.approx(applied, rel=1e-12, abs=1e-9)
        elif clamped_in_a_row >= CONDITION_SAMPLES:
            raise AssertionError(f"sample {k}: clamped {clamped_in_a_row} in a row, not told")
    assert replaced > 10


@pytest.mark.parametrize("seed", [15, 20, 23])
def test_the_filtered_dmc_no_longer_winds_up_into_a_limit_cycle(seed: int) -> None:
    """Payload +80 % at 2 cm, the seeds on which the filtered DMC oscillated (thrust on T_max
    for seconds, the command wound up 3-4 m above the vehicle, peaks of 2-3 m): conditioned,
    no sustained oscillation and a peak below 1 m (the sag itself is about 0.5 m);
    unconditioned, the oscillation and a peak above 2 m."""
    sc = SCENARIOS["payload80"].with_(noise_std=0.02)
    out = {}
    for condition in (True, False):
        ctl = dmc_loop(solver="daqp", sigma_y=0.02, alpha=0.7)
        ctl.condition = condition
        out[condition] = run_metrics(simulate(Quadrotor(), ctl, sc, seed=seed), sc, 0.02)
    assert out[False]["oscillating"] == 1.0 and out[False]["peak"] > 2.0
    assert out[True]["oscillating"] == 0.0 and out[True]["peak"] < 1.0


def test_nothing_changes_where_the_thrust_is_never_held_on_a_limit() -> None:
    """Hover at 2 cm: the noise clamps the PID for a sample or two at most, never for
    CONDITION_SAMPLES in a row; the conditioned cascade flies the unconditioned one's trace."""
    sc = SCENARIOS["hover"].with_(noise_std=0.02, t_end=10.0)
    traces = []
    for condition in (True, False):
        ctl = dmc_loop(solver="daqp", sigma_y=0.02, alpha=0.7)
        ctl.condition = condition
        traces.append(simulate(Quadrotor(), ctl, sc, seed=2))
    np.testing.assert_array_equal(traces[0].thrust, traces[1].thrust)


#: The first robust tuning (N = 27; docs/adaptive.md, "The robust tuning"), on which the freeze
#: was measured: the refined preset no longer oscillates there even unconditioned.
FIRST_ROBUST_TUNING: dict[str, Any] = ROBUST_TUNING_FIRST


def _robust_dmc(sigma_y: float, tuning: dict[str, Any] | None = None) -> Any:
    from admc import ROBUST_TUNING

    return dmc_loop(solver="daqp", sigma_y=sigma_y, **(tuning or ROBUST_TUNING))


def test_on_the_raw_sensor_a_move_into_the_clamp_is_withheld() -> None:
    """The robust preset flies the PID on the raw sensor: after CONDITION_SAMPLES clamped
    samples, a move that pushes further into the clamp is undone (the command before the
    sample restored, exactly), and no other move is touched."""
    ctl = _robust_dmc(0.005)
    assert not ctl.filter_pid
    sc, plant, dt, t, masses = _payload80()
    withheld = clamped_in_a_row = 0
    for k in range(t.size):
        plant.set_mass(masses[k])
        before = ctl.outer.u_prev
        ctl.step(plant.altitude(), sc.setpoint(t[k]))
        plant.step(ctl.inner.last_output, dt, 0.0)
        applied = plant.last_thrust
        command = ctl.last_command
        ctl.record_applied(applied)
        clamped = ctl.inner.last_unsaturated - applied > 1e-6
        clamped_in_a_row = clamped_in_a_row + 1 if clamped else 0
        deepens = clamped_in_a_row >= CONDITION_SAMPLES and command > before
        if deepens:
            withheld += 1
            assert ctl.outer.u_prev == before
        else:
            assert ctl.outer.u_prev == command
    assert withheld > 5


@pytest.mark.parametrize("seed", [2, 8, 9])
def test_the_robust_preset_no_longer_winds_up_into_a_limit_cycle(seed: int) -> None:
    """Payload +80 % at 2 cm, the seeds on which DMC-robust (its first tuning) oscillated:
    conditioned (the command frozen), no sustained oscillation; unconditioned, the
    oscillation."""
    sc = SCENARIOS["payload80"].with_(noise_std=0.02)
    out = {}
    for condition in (True, False):
        ctl = _robust_dmc(0.02, FIRST_ROBUST_TUNING)
        ctl.condition = condition
        out[condition] = run_metrics(simulate(Quadrotor(), ctl, sc, seed=seed), sc, 0.02)
    assert out[False]["oscillating"] == 1.0
    assert out[True]["oscillating"] == 0.0
