"""The force-adaptive ADMC (the default of admc_loop): no false switches, small steps,
the step force of Fig. 9, the supervisor's rule by hand, robustness on wild measurements.

Independent references: the scenario's own force and set-point (known by construction), the
altitude trace reduced by hand (overshoot, peak-to-peak, IAE as explicit sums), the plain DMC
run on the same case, and switching sequences worked out by hand from the rule's definition.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admc import SCENARIOS, Constraints, ProblemError, Quadrotor, Scenario, admc_loop, dmc_loop
from admc import simulate as run
from admc.adaptive import (
    DISTURBANCE,
    NOMINAL,
    ForceSupervisor,
    ForceSupervisorConfig,
)
from admc.estimation.kalman import ForceObserver

DT = 0.025
WIDE = Constraints(u_min=0.0, u_max=20.0, du_min=-1.0, du_max=1.0)
SOLVER = "daqp"


def _step(amplitude: float) -> Scenario:
    return Scenario("step", reference="step", amplitude=amplitude, t_ref=1.0, t_end=15.0)


# --------------------------------------------------------------------------- 5: no false switch


@pytest.mark.parametrize("seed", range(16))
def test_no_switch_at_hover_with_2cm_noise(seed: int) -> None:
    ctl = admc_loop(variant="force", solver=SOLVER)
    trace = run(Quadrotor(), ctl, Scenario("hover", noise_std=0.02, t_end=30.0), seed=seed)
    assert ctl.outer.switch_times == []
    assert set(trace.extra["mode"].tolist()) == {NOMINAL}


@pytest.mark.parametrize("amplitude", [0.01, 0.05, 2.0])
def test_no_switch_on_noise_free_setpoint_steps(amplitude: float) -> None:
    ctl = admc_loop(variant="force", solver=SOLVER)
    run(Quadrotor(), ctl, _step(amplitude))
    assert ctl.outer.switch_times == []


# --------------------------------------------------------------------------- 6: small steps


def _step_response_checks(t: np.ndarray, h: np.ndarray, h0: float, amplitude: float) -> None:
    """Overshoot <= 20 %, and no sustained oscillation: the peak-to-peak altitude over the last
    3 s below 1 % of the step (and the set-point reached within 1 %).

    Why 1 %: the loop's slowest closed-loop pole is 0.976 per sample, so a stable, settled
    response has decayed to ~0.976^440 ~ 2e-5 of the step 11 s after it; a limit cycle (the
    paper-model failure of PITFALLS.md) keeps an amplitude of the order of the step or of a
    fixed few millimetres, which on a 1 cm step is tens of per cent."""
    target = h0 + amplitude
    overshoot = (h.max() - target) / amplitude
    assert overshoot <= 0.20, f"overshoot {overshoot:.3f}"
    last = h[t >= t[-1] - 3.0 + 0.5 * DT]
    assert last.size == 120
    assert (last.max() - last.min()) < 0.01 * amplitude
    assert abs(last.mean() - target) < 0.01 * amplitude


def test_oscillation_check_detects_a_limit_cycle() -> None:
    """The criterion above is not vacuous: a 1 % (peak) oscillation on a 1 cm step fails it."""
    t = np.arange(600) * DT
    h = 1.0 + 0.01 * (1.0 - np.exp(-t)) + 1e-4 * np.sin(2 * np.pi * 0.7 * t)
    with pytest.raises(AssertionError):
        _step_response_checks(t, h, 1.0, 0.01)


@pytest.mark.parametrize("constraints", [None, WIDE], ids=["default-box", "wide-box"])
@pytest.mark.parametrize("make", [dmc_loop, admc_loop], ids=["dmc", "admc"])
@pytest.mark.parametrize("amplitude", [0.01, 0.02, 0.1, 0.3, 2.0])
def test_small_and_large_setpoint_steps(amplitude, make, constraints) -> None:
    trace = run(Quadrotor(), make(solver=SOLVER, constraints=constraints), _step(amplitude))
    assert np.all(trace.setpoint[trace.t >= 1.0] == 1.0 + amplitude)
    _step_response_checks(trace.t, trace.altitude, 1.0, amplitude)


# --------------------------------------------------------------------------- 7: step force


@pytest.fixture(scope="module")
def force_runs():
    sc = SCENARIOS["disturbance"].with_(noise_std=0.0)
    out = {}
    for key, make in (
        ("admc", lambda: admc_loop(variant="force", solver=SOLVER)),
        ("dmc", lambda: dmc_loop(solver=SOLVER)),
        ("off", lambda: admc_loop(variant="force", solver=SOLVER, adapt=False)),
    ):
        ctl = make()
        out[key] = (ctl, run(Quadrotor(), ctl, sc))
    return sc, out


def test_supervisor_follows_the_step_force(force_runs) -> None:
    sc, runs = force_runs
    ctl, trace = runs["admc"]
    on, off = round(sc.t_dist / DT), round((sc.t_dist + sc.dist_duration) / DT)  # 80, 400
    assert trace.disturbance[on] == -1.0 and trace.disturbance[on - 1] == 0.0  # the known force
    assert trace.disturbance[off - 1] == -1.0 and trace.disturbance[off] == 0.0
    switches = ctl.outer.switch_times
    assert [m for _, m in switches] == [DISTURBANCE, NOMINAL]
    k_in, k_out = switches[0][0], switches[1][0]
    assert on < k_in <= on + round(0.5 / DT)  # detected within 0.5 s (measured 0.375 s)
    assert off < k_out <= off + round(1.5 / DT)  # back within 1.5 s (measured 0.625 s)
    mode = trace.extra["mode"]
    assert set(mode[:k_in]) == {NOMINAL}
    assert set(mode[k_in:k_out]) == {DISTURBANCE}  # stays while the force lasts
    assert set(mode[k_out:]) == {NOMINAL}


def test_force_estimate_converges_to_the_known_force(force_runs) -> None:
    sc, runs = force_runs
    _, trace = runs["admc"]
    t, est, force = trace.t, trace.extra["force_estimate"], trace.disturbance
    held = (t >= 3.1) & (t < 10.0)  # from 1.1 s after the onset while the force lasts
    assert np.abs(est[held] - force[held]).max() <= 0.05 * abs(sc.disturbance)
    assert np.abs(est[t < 2.0]).max() < 1e-9  # nothing before it
    assert abs(est[t >= 15.0]).max() < 0.01  # and gone after it
    # the Kalman transient's overshoot stays below 10 % (measured 8.1 % at 2.85 s)
    assert est[(t >= 2.0) & (t < 10.0)].min() > 1.10 * sc.disturbance


def _iae(trace) -> float:
    return float(np.sum(np.abs(trace.altitude - trace.setpoint)) * DT)


def test_admc_rejects_the_force_better_and_adaptation_is_the_only_difference(force_runs) -> None:
    _, runs = force_runs
    (_, admc_trace), (_, dmc_trace) = runs["admc"], runs["dmc"]
    off_ctl, off_trace = runs["off"]
    assert _iae(admc_trace) < _iae(dmc_trace)  # ratio documented (measured 0.55)
    np.testing.assert_allclose(off_trace.command, dmc_trace.command, rtol=0, atol=1e-12)
    np.testing.assert_allclose(off_trace.altitude, dmc_trace.altitude, rtol=0, atol=1e-12)
    # with adapt=False the observer and supervisor still ran (and detected the force)
    assert [m for _, m in off_ctl.outer.switch_times] == [DISTURBANCE, NOMINAL]
    assert not np.array_equal(admc_trace.command, dmc_trace.command)


# --------------------------------------------------------------------------- 8: the rule


def _modes(cfg: ForceSupervisorConfig, forces, std: float = 1.0) -> tuple[str, list]:
    sup = ForceSupervisor(std, cfg)
    modes = "".join("D" if sup.update(f) == DISTURBANCE else "N" for f in forces)
    return modes, sup.switches


def test_confirm_needs_consecutive_samples() -> None:
    cfg = ForceSupervisorConfig(z_on=3.0, z_off=1.0, min_force=0.0, confirm=3, dwell=0, warmup=0)
    modes, sw = _modes(cfg, [5, 5, 0, 5, 5, 5, 5])
    assert modes == "NNNNNDD" and sw == [(5, DISTURBANCE)]
    # a NaN breaks the streak like a small value
    modes, sw = _modes(cfg, [5, 5, math.nan, 5, 5, 5])
    assert modes == "NNNNND" and sw == [(5, DISTURBANCE)]
    # thresholds are strict: z = z_on does not count (std 0.5: force 1.5 is z = 3 exactly)
    assert _modes(cfg, [1.5] * 10, std=0.5)[0] == "N" * 10
    assert _modes(cfg, [-1.6] * 4, std=0.5)[0] == "NNDD"  # |z| = 3.2, either sign


def test_hysteresis_band_holds_either_mode() -> None:
    cfg = ForceSupervisorConfig(z_on=3.0, z_off=1.0, min_force=0.0, confirm=2, dwell=0, warmup=0)
    # in the band (1 <= z <= 3) nothing changes, in nominal or in disturbance mode
    assert _modes(cfg, [2.0] * 10)[0] == "N" * 10
    modes, sw = _modes(cfg, [4, 4] + [2.0] * 10 + [1.0, 1.0, 0.5, 0.5])
    assert modes == "ND" + "D" * 10 + "DD" + "DN"
    assert sw == [(1, DISTURBANCE), (15, NOMINAL)]


def test_min_force_gates_entry_and_half_of_it_forces_the_return() -> None:
    cfg = ForceSupervisorConfig(z_on=3.0, z_off=1.0, min_force=0.2, confirm=2, dwell=0, warmup=0)
    std = 0.01  # tiny noise level: every force here has z >= 5
    assert _modes(cfg, [0.19] * 6, std)[0] == "N" * 6  # z = 19 but below min_force
    # entered at 0.3 N; 0.15 N (z = 15 > z_off, above min/2) keeps it; 0.09 N (< 0.1) leaves
    modes, _ = _modes(cfg, [0.3, 0.3, 0.15, 0.15, 0.15, 0.09, 0.09], std)
    assert modes == "NDDDDDN"


def test_dwell_counts_from_the_last_switch_and_from_the_start() -> None:
    cfg = ForceSupervisorConfig(z_on=3.0, z_off=1.0, min_force=0.0, confirm=2, dwell=5, warmup=0)
    # from the start: the 5th sample in mode is the first one allowed (index 4)
    modes, sw = _modes(cfg, [9] * 6)
    assert modes == "NNNNDD" and sw == [(4, DISTURBANCE)]
    # after that switch at index 4 the return waits for 5 samples in mode: index 9
    modes, sw = _modes(cfg, [9] * 5 + [0] * 6)
    assert sw == [(4, DISTURBANCE), (9, NOMINAL)] and modes == "NNNNDDDDDNN"


def test_warmup_counts_for_neither_confirm_nor_dwell() -> None:
    cfg = ForceSupervisorConfig(z_on=3.0, z_off=1.0, min_force=0.0, confirm=3, dwell=0, warmup=3)
    # a force present during the 3 warm-up samples: the confirm count starts after them
    modes, sw = _modes(cfg, [9] * 8)
    assert modes == "NNNNNDDD" and sw == [(5, DISTURBANCE)]
    cfg = ForceSupervisorConfig(z_on=3.0, z_off=1.0, min_force=0.0, confirm=1, dwell=4, warmup=3)
    modes, sw = _modes(cfg, [9] * 8)  # dwell: samples 3, 4, 5, 6 in mode -> index 6
    assert modes == "NNNNNNDD" and sw == [(6, DISTURBANCE)]


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"z_on": 2.0, "z_off": 2.0}, "z_off"),
        ({"z_on": 2.0, "z_off": 3.0}, "z_off"),
        ({"z_on": -1.0}, "z_on"),
        ({"z_off": -0.5}, "z_off"),
        ({"min_force": -0.1}, "min_force"),
        ({"z_on": math.nan}, "z_on"),
        ({"z_on": math.inf}, "z_on"),
        ({"min_force": "x"}, "min_force"),
        ({"confirm": 2.0}, "confirm"),
        ({"confirm": 0}, "confirm"),
        ({"confirm": True}, "confirm"),
        ({"dwell": -1}, "dwell"),
        ({"warmup": 1.5}, "warmup"),
    ],
)
def test_config_validation(kwargs, field) -> None:
    with pytest.raises(ProblemError, match=field):
        ForceSupervisorConfig(**kwargs)


def test_supervisor_validation() -> None:
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ProblemError, match="force_std"):
            ForceSupervisor(bad)
    with pytest.raises(ProblemError, match="supervisor"):
        ForceSupervisor(1.0, object())  # type: ignore[arg-type]


# --------------------------------------------------------------------------- robustness

WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e150, 1e99, 0.0]),
    st.floats(-5.0, 25.0),
)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(WILD, WILD, WILD), min_size=1, max_size=40),
)
def test_step_never_raises_and_stays_inside_the_command_limits(samples) -> None:
    """Measurements, set-points and thrusts from anywhere (NaN, inf, 1e308): every command is
    finite, inside 0-20 m and moves at most 2 m/s * dt from the previous one."""
    outer = admc_loop(variant="force", solver=SOLVER).outer
    u_prev = 1.0  # h0
    with np.errstate(all="ignore"):
        for y, sp, thrust in samples:
            u = outer.step(y, sp)
            assert math.isfinite(u)
            assert 0.0 <= u <= 20.0
            assert abs(u - u_prev) <= 0.05 + 1e-12
            outer.record_output(thrust)
            u_prev = u


def test_observer_recovers_from_a_single_huge_measurement() -> None:
    obs = ForceObserver()
    with np.errstate(all="ignore"):
        for k in range(300):
            obs.update(1e308 if k == 20 else 1.0)
            obs.record_applied(obs.hover_thrust)
    assert math.isfinite(obs.force) and abs(obs.force) < 0.01
