"""Altimeter faults: Scenario.sensor_faults against arrays written by hand, simulate's reading
against altitude + noise + fault by construction, the filter in closed loop against the raw
loops on the same seeds (paired), and the separation principle against python-control: with the
filter's exact model the command-to-altitude loop is the PID loop without it.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from admc import (
    ROBUST_ADMC,
    ROBUST_TUNING,
    SCENARIOS,
    ProblemError,
    Quadrotor,
    QuadrotorParams,
    Scenario,
    admc_loop,
    dmc_loop,
    pid_loop,
    simulate,
)
from admc.models.linear import cascade_margins, filter_state_space, loop_model
from admc.models.pid import (
    altitude_closed_loop,
    altitude_plant_tf,
    pid_transfer_functions,
    tune_altitude_pid,
)
from admc.sim.loops import vertical_filter
from tests.conftest import arx_step_response

P = QuadrotorParams()
DT = 0.025

# --------------------------------------------------------------------------- sensor_faults

T = np.arange(11) * 0.5  # 0, 0.5, ..., 5 s; the window [1.0, 2.5) is samples 2, 3, 4


def _faults(kind: str, size: float = 0.0):
    sc = Scenario("f", sensor_fault=kind, t_fault=1.0, fault_duration=1.5, fault_size=size)  # type: ignore[arg-type]
    return sc.sensor_faults(T)


def test_sensor_faults_by_hand() -> None:
    nan = math.nan
    zeros, no_replace, no_hold = np.zeros(11), np.full(11, nan), np.zeros(11, dtype=bool)
    cases = {
        "none": (zeros, no_replace, no_hold),
        "bias": ([0, 0, 0.3, 0.3, 0.3, 0, 0, 0, 0, 0, 0], no_replace, no_hold),
        # fault_size m/s times the time since the onset, inside the window
        "drift": ([0, 0, 0.0, 0.01, 0.02, 0, 0, 0, 0, 0, 0], no_replace, no_hold),
        # one sample, the first at or after t_fault, whatever the duration
        "spike": ([0, 0, 0.3, 0, 0, 0, 0, 0, 0, 0, 0], no_replace, no_hold),
        "nan": ([0, 0, nan, nan, nan, 0, 0, 0, 0, 0, 0], no_replace, no_hold),
        "dropout": (zeros, [nan, nan, 0, 0, 0, nan, nan, nan, nan, nan, nan], no_hold),
        "stuck": (zeros, no_replace, [False, False, True, True, True] + [False] * 6),
    }
    for kind, (offset, rep, hold) in cases.items():
        size = 0.02 if kind == "drift" else 0.3
        got = _faults(kind, size)
        np.testing.assert_allclose(got[0], offset, rtol=0, atol=1e-15, err_msg=kind)
        np.testing.assert_array_equal(got[1], rep, err_msg=kind)
        np.testing.assert_array_equal(got[2], np.asarray(hold, dtype=bool), err_msg=kind)


def test_spike_between_samples_hits_the_next_one() -> None:
    sc = Scenario("f", sensor_fault="spike", t_fault=1.2, fault_size=-5.0)
    offset, _, _ = sc.sensor_faults(T)
    np.testing.assert_array_equal(offset, [0, 0, 0, -5.0] + [0] * 7)


@pytest.mark.parametrize("bad", ["Stuck", "spikes", "", 3, None])
def test_bad_sensor_fault_names_the_field(bad) -> None:
    with pytest.raises(ProblemError, match="sensor_fault"):
        Scenario("f", sensor_fault=bad)


@pytest.mark.parametrize("kind", ["bias", "drift", "spike", "nan", "dropout", "stuck"])
def test_measured_is_altitude_plus_noise_plus_fault(kind: str) -> None:
    sc = Scenario(
        "f",
        sensor_fault=kind,  # type: ignore[arg-type]
        t_fault=1.0,
        fault_duration=0.5,
        fault_size=0.3 if kind != "drift" else 0.1,
        noise_std=0.02,
        t_end=2.5,
    )
    tr = simulate(Quadrotor(), pid_loop(sigma_y=0.02), sc, seed=2)
    clean = tr.altitude + tr.noise
    window = (tr.t >= 1.0) & (tr.t < 1.5)
    first = int(np.flatnonzero(window)[0])
    expected = clean.copy()
    if kind == "bias":
        expected[window] += 0.3
    elif kind == "drift":
        expected[window] += 0.1 * (tr.t[window] - 1.0)
    elif kind == "spike":
        expected[first] += 0.3
    elif kind == "nan":
        expected[window] = math.nan
    elif kind == "dropout":
        expected[window] = 0.0
    else:  # stuck at the last reading before the fault
        expected[window] = clean[first - 1]
    np.testing.assert_allclose(tr.measured, expected, rtol=0, atol=1e-15)
    assert np.isfinite(tr.altitude).all()
    assert tr.noise.std() == pytest.approx(0.02, rel=0.15)


# --------------------------------------------------------------------------- closed loop


def _iae(tr) -> float:
    return float(np.sum(np.abs(tr.altitude - tr.setpoint)) * tr.dt)


@pytest.mark.parametrize("seed", range(8))
def test_filter_reduces_iae_at_hover_with_noise(seed: int) -> None:
    """2 cm of noise at hover (15 s of SCENARIOS["hover"]), paired on the seed: the filtered
    DMC keeps the true altitude nearer the set-point than the DMC on the raw sensor."""
    sc = SCENARIOS["hover"].with_(t_end=15.0)
    filtered = simulate(Quadrotor(), dmc_loop(sigma_y=0.02), sc, seed=seed)
    raw = simulate(Quadrotor(), dmc_loop(), sc, seed=seed)
    np.testing.assert_array_equal(filtered.noise, raw.noise)  # the same noise
    assert _iae(filtered) < _iae(raw)


_FILTERED_LOOPS = {
    "dmc+filter": lambda: dmc_loop(sigma_y=0.02),
    "physical": lambda: admc_loop(variant="physical"),
    # the PID on the raw altimeter: a rejected sample must not reach it either
    "dmc-robust": lambda: dmc_loop(sigma_y=0.02, **ROBUST_TUNING),
    "admc-robust": lambda: admc_loop(sigma_y=0.02, **ROBUST_ADMC),
}


@pytest.mark.parametrize("noise", [0.0, 0.02])
@pytest.mark.parametrize("loop", list(_FILTERED_LOOPS))
def test_a_1e6_spike_moves_the_altitude_by_less_than_5_cm(loop: str, noise: float) -> None:
    """SCENARIOS["spike"] (one reading 1e6 m off at 5 s) against the same run without the
    spike (same seed, same noise): the true altitudes differ by less than 5 cm."""
    make = _FILTERED_LOOPS[loop]
    sc = SCENARIOS["spike"].with_(noise_std=noise, t_end=10.0)
    spiked = simulate(Quadrotor(), make(), sc, seed=6)
    clean = simulate(Quadrotor(), make(), sc.with_(sensor_fault="none"), seed=6)
    k = int(np.searchsorted(spiked.t, 5.0))
    assert spiked.measured[k] > 1e5  # the spike is really there
    assert np.abs(spiked.altitude - clean.altitude).max() < 0.05


@pytest.mark.parametrize("seed", range(4))
def test_stuck_sensor_no_worse_than_the_pid(seed: int) -> None:
    """SCENARIOS["stuck"] at 2 cm of noise: the peak excursion of the true altitude from the
    set-point after the onset, for the filtered loops, is no worse than the raw PID's."""
    sc = SCENARIOS["stuck"].with_(noise_std=0.02, t_end=15.0)

    def peak(ctl) -> float:
        tr = simulate(Quadrotor(), ctl, sc, seed=seed)
        after = tr.t >= sc.t_fault
        return float(np.abs(tr.altitude[after] - tr.setpoint[after]).max())

    reference = peak(pid_loop())
    for make in _FILTERED_LOOPS.values():
        assert peak(make()) <= reference


# --------------------------------------------------------------------------- margins


def test_outer_margins_unchanged_by_the_filter() -> None:
    """The separation principle: the filter's model is the plant's, so the loop broken at the
    altitude command is the same with and without it (a short DMC model keeps the state small;
    the claim holds for any linear outer controller). The sensor break does see the filter."""
    kw = {"p": 10, "c": 3, "n_model": 40}
    raw = cascade_margins(dmc_loop(**kw), n_freq=400)
    filt = cascade_margins(dmc_loop(sigma_y=0.02, **kw), n_freq=400)
    for field in ("gain_margin_db", "lower_gain_margin_db", "phase_margin", "crossover_frequency"):
        a, b = getattr(raw.outer, field), getattr(filt.outer, field)
        if math.isinf(a):
            assert a == b, field
        else:
            np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-6, err_msg=field)
    assert abs(raw.sensor.phase_margin - filt.sensor.phase_margin) > 1.0
    np.testing.assert_allclose(filt.spectral_radius, raw.spectral_radius, rtol=1e-6)


@pytest.mark.filterwarnings("ignore:Unused output:UserWarning")  # the filter's force output
@pytest.mark.parametrize("fast", [False, True])
@pytest.mark.parametrize("sigma_y", [0.005, 0.02, 0.1])
def test_command_to_altitude_with_the_filter_is_the_pid_loop(sigma_y: float, fast: bool) -> None:
    """python-control interconnect of filter_state_space, the PID's two halves and the ZOH
    plant, from the altitude command to the true altitude: its step response equals the PID
    loop without the filter (altitude_closed_loop) and loop_model's ARX (scipy lfilter)."""
    gains = tune_altitude_pid(P, DT)
    est = vertical_filter(sigma_y, DT, P)
    cr, cy = pid_transfer_functions(gains)
    blocks = [
        control.ss(
            filter_state_space(est, fast), inputs=["y", "u1"], outputs=["hh", "f"], name="kf"
        ),
        control.ss(cr, inputs=["cmd"], outputs=["ur"], name="pid_r"),
        control.ss(cy, inputs=["hh"], outputs=["uy"], name="pid_y"),
        control.summing_junction(inputs=["ur", "-uy"], output="u1", name="pid", dt=DT),
        control.ss(altitude_plant_tf(P, DT), inputs=["u1"], outputs=["y"], name="plant"),
    ]
    closed = control.interconnect(
        blocks,
        connections=[
            ["kf.y", "plant.y"],
            ["kf.u1", "pid.u1"],
            ["pid_y.hh", "kf.hh"],
            ["pid.ur", "pid_r.ur"],
            ["pid.uy", "pid_y.uy"],
            ["plant.u1", "pid.u1"],
        ],
        inplist=["pid_r.cmd"],
        outlist=["plant.y"],
    )
    n = 600
    t = np.arange(n + 1) * DT
    _, with_filter = control.step_response(closed, T=t)
    _, without = control.step_response(altitude_closed_loop(gains, P), T=t)
    model = loop_model(gains, P)
    arx = arx_step_response(list(model.a), list(model.b), n)
    with_filter, without = np.ravel(with_filter), np.ravel(without)
    np.testing.assert_allclose(with_filter, without, rtol=0, atol=1e-9)
    np.testing.assert_allclose(with_filter[1:], arx, rtol=0, atol=1e-9)
    assert with_filter[-1] == pytest.approx(1.0, abs=1e-3)  # the loop settles (DC gain 1)
