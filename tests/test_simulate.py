"""Scenarios, admc.simulate and Trace: known-by-hand values and physics (force balance)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

import admc
from admc.models.quadrotor import Quadrotor
from admc.sim.loops import dmc_loop, pid_loop
from admc.sim.scenarios import SCENARIOS, Scenario
from admc.sim.simulate import simulate

G = 9.81


def test_scenario_profiles_by_hand() -> None:
    step = Scenario("s", reference="step", amplitude=2.0, t_ref=1.0, h0=1.0)
    assert step.setpoint(0.99) == 1.0 and step.setpoint(1.0) == 3.0
    ramp = Scenario("r", reference="ramp", amplitude=0.5, t_ref=2.0, ramp_duration=4.0, h0=0.0)
    assert ramp.setpoint(1.0) == 0.0
    assert ramp.setpoint(4.0) == pytest.approx(1.0)
    assert ramp.setpoint(100.0) == pytest.approx(2.0)
    sine = Scenario("x", reference="sinusoid", amplitude=0.5, frequency=0.25, t_ref=0.0, h0=1.0)
    assert sine.setpoint(1.0) == pytest.approx(1.5)  # a quarter period
    dist = Scenario("d", disturbance=-1.0, t_dist=2.0, dist_duration=3.0)
    assert [dist.disturbance_force(t) for t in (1.9, 2.0, 4.9, 5.0)] == [0.0, -1.0, -1.0, 0.0]
    pay = Scenario("p", mass_change=0.7, t_mass=1.0)
    assert pay.mass(0.5, 0.55) == 0.55 and pay.mass(1.0, 0.55) == 0.7


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"reference": "square"}, "reference"),
        ({"t_end": 0.0}, "t_end"),
        ({"noise_std": -1.0}, "noise_std"),
        ({"mass_change": 0.0}, "mass_change"),
        ({"amplitude": math.nan}, "amplitude"),
        ({"frequency": 0.0}, "frequency"),
    ],
)
def test_bad_scenarios_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}"):
        Scenario("bad", **kwargs)


def test_hover_stays_put() -> None:
    tr = simulate(Quadrotor(), pid_loop(), Scenario("hover", h0=2.0, t_end=3.0))
    np.testing.assert_allclose(tr.altitude, 2.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.thrust, 0.55 * G, rtol=0, atol=1e-9)


def test_disturbance_rejected_by_force_balance() -> None:
    """After a constant force F_d (up) the integral action holds altitude with T = m g - F_d."""
    tr = simulate(
        Quadrotor(), pid_loop(), SCENARIOS["disturbance"].with_(dist_duration=math.inf, t_end=30.0)
    )
    assert tr.altitude[-1] == pytest.approx(1.0, abs=1e-3)
    assert tr.thrust[-1] == pytest.approx(0.55 * G + 1.0, abs=1e-3)


def test_payload_thrust_is_new_weight() -> None:
    tr = simulate(Quadrotor(), pid_loop(), SCENARIOS["payload"].with_(t_end=30.0))
    assert tr.thrust[-1] == pytest.approx(0.55 * 1.3 * G, abs=1e-3)
    assert tr.mass[0] == 0.55 and tr.mass[-1] == pytest.approx(0.715)


def test_noise_is_seeded_and_measured_is_altitude_plus_noise() -> None:
    sc = SCENARIOS["noise"]
    a = simulate(Quadrotor(), pid_loop(), sc, seed=7)
    b = simulate(Quadrotor(), pid_loop(), sc, seed=7)
    c = simulate(Quadrotor(), pid_loop(), sc, seed=8)
    np.testing.assert_array_equal(a.noise, b.noise)
    assert not np.array_equal(a.noise, c.noise)
    np.testing.assert_allclose(a.measured, a.altitude + a.noise, rtol=0, atol=1e-15)
    assert np.std(a.noise) == pytest.approx(sc.noise_std, rel=0.1)  # 600 samples


def test_thrust_limits_hold_in_the_plant() -> None:
    tr = simulate(Quadrotor(), pid_loop(), SCENARIOS["step"].with_(amplitude=5.0))
    t_max = 2 * 0.55 * G
    assert tr.thrust.min() >= 0.0 and tr.thrust.max() <= t_max + 1e-12
    assert np.max(np.abs(np.diff(tr.thrust))) <= 40.0 * 0.025 + 1e-9  # slew limit, N per sample
    assert tr.thrust.max() == pytest.approx(t_max)  # it did saturate


class SlowController:
    """Takes longer than dt on purpose: every sample is a deadline miss."""

    def __init__(self, u: float) -> None:
        self.u = u
        self.k = 0

    def step(self, y: float, setpoint: float) -> float:
        time.sleep(0.002)
        self.k += 1
        return self.u + 0.01 * self.k


def test_deadline_miss_is_flagged_and_hold_delays_by_one_sample() -> None:
    sc = Scenario("hover", t_end=0.02)
    flag = simulate(Quadrotor(), SlowController(0.55 * G), sc, dt=1e-3)
    assert flag.deadline_miss.all()
    hold = simulate(Quadrotor(), SlowController(0.55 * G), sc, dt=1e-3, deadline="hold")
    # thrust applied at k is the command of k-1 (before the slew limiter, which is not active)
    np.testing.assert_allclose(hold.thrust[1:], hold.thrust_cmd[:-1], rtol=0, atol=1e-12)


def test_trace_exports_and_plots() -> None:
    tr = simulate(Quadrotor(), pid_loop(), SCENARIOS["step"].with_(t_end=2.0))
    df = tr.to_pandas()
    assert len(df) == len(tr) == 80
    assert {"altitude", "setpoint", "thrust", "compute_time", "status"} <= set(df.columns)
    handle = tr.plot()
    assert set(handle) == {"fig", "axes", "lines"}
    again = tr.plot(axes=handle["axes"], label="again")
    assert again["fig"] is handle["fig"]
    import matplotlib.pyplot as plt

    plt.close(handle["fig"])


def test_dmc_cascade_tracks_offset_free() -> None:
    tr = simulate(Quadrotor(), dmc_loop(r=1.0, solver="daqp"), SCENARIOS["step"].with_(t_end=30.0))
    assert tr.altitude[-1] == pytest.approx(2.0, abs=2e-3)
    assert set(tr.status) <= {"fast_path", "optimal"}


def test_bad_simulate_input() -> None:
    with pytest.raises(admc.ProblemError, match=r"^dt"):
        simulate(Quadrotor(), pid_loop(), SCENARIOS["step"], dt=-1.0)
    with pytest.raises(admc.ProblemError, match=r"^scenario"):
        simulate(Quadrotor(), pid_loop(), "step")  # type: ignore[arg-type]
    with pytest.raises(admc.ProblemError, match=r"^controller"):
        simulate(Quadrotor(), object(), SCENARIOS["step"])


@pytest.mark.parametrize("case", sorted(SCENARIOS))
@pytest.mark.parametrize("which", ["PID", "DMC", "ADMC"])
def test_every_section4_case_runs_for_every_controller(case: str, which: str) -> None:
    """Short runs of every scenario: finite signals, thrust within the motor limits."""
    from admc.sim.loops import admc_loop

    make = {
        "PID": pid_loop,
        "DMC": lambda: dmc_loop(solver="daqp"),
        "ADMC": lambda: admc_loop(solver="daqp"),
        "ADMC-rls": lambda: admc_loop(solver="daqp", variant="rls", dither=0.02),
        "ADMC-paper": lambda: admc_loop(solver="daqp", variant="paper"),
    }[which]
    tr = simulate(Quadrotor(), make(), SCENARIOS[case].with_(t_end=4.0), seed=0)
    assert np.isfinite(tr.altitude).all() and np.isfinite(tr.thrust).all()
    assert tr.thrust.min() >= 0.0 and tr.thrust.max() <= 2 * 0.55 * G + 1e-9
    assert len(tr) == 160


@pytest.mark.parametrize("dt", [0.1, 1e-4])
@pytest.mark.parametrize("which", ["PID", "DMC"])
def test_sampling_time_variants_run(dt: float, which: str) -> None:
    """§4's sampling-time observation: the step case at 0.1 s and 1e-4 s (short runs)."""
    make = {"PID": lambda: pid_loop(dt), "DMC": lambda: dmc_loop(dt=dt, solver="daqp")}[which]
    t_end = 3.0 if dt > 1e-3 else 0.3
    tr = simulate(Quadrotor(), make(), SCENARIOS["step"].with_(t_ref=0.05), dt=dt, t_end=t_end)
    assert len(tr) == round(t_end / dt)
    assert np.isfinite(tr.altitude).all()
    assert tr.deadline_miss.dtype == bool
    assert np.all((tr.compute_time > dt) == tr.deadline_miss)


def test_metrics_take_the_disturbance_onset_from_the_scenario() -> None:
    """The `disturbance` case's force starts at 2 s (its definition): metrics() without t_dist
    gives the same recovery time and peak deviation as metrics(t_dist=2.0); an undisturbed case
    has neither."""
    from admc.sim.loops import pid_loop

    sc = SCENARIOS["disturbance"]
    assert sc.onset == 2.0 and SCENARIOS["payload"].onset == 2.0 and SCENARIOS["ramp"].onset is None
    tr = simulate(Quadrotor(), pid_loop(), sc)
    auto, given = tr.metrics(), tr.metrics(t_dist=2.0)
    assert auto["recovery_time"] == given["recovery_time"]
    assert auto["peak_deviation"] == given["peak_deviation"] > 0.05
    assert "recovery_time" not in simulate(Quadrotor(), pid_loop(), SCENARIOS["ramp"]).metrics()


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"dt": 1e-300}, "dt"),
        ({"t_end": 1e-9}, "dt"),
    ],
)
def test_simulate_rejects_bad_seed_and_sample_count_before_running(kwargs, field) -> None:
    with pytest.raises(admc.ProblemError, match=field):
        simulate(Quadrotor(), pid_loop(), SCENARIOS["ramp"], **kwargs)


# --------------------------------------------------------------------------- the lean loop


def reference_simulate(plant, controller, scenario, dt, seed, preview=False, hold=False):
    """The loop as it was written before it was made lean (one scenario call per quantity
    and sample, a dict of columns written sample by sample): the independent formula."""
    seeds = np.random.SeedSequence(seed)
    rng = np.random.default_rng(seeds)
    gust_rng = np.random.default_rng(seeds.spawn(1)[0])
    n = round(scenario.t_end / dt)
    plant.reset(scenario.h0)
    horizon = getattr(controller, "p", None) if preview else None
    t = np.arange(n) * dt
    names = ("altitude", "measured", "setpoint", "command", "thrust_cmd", "thrust")
    names += ("disturbance", "noise", "mass", "thrust_efficiency")
    cols = {key: np.empty(n) for key in names}
    status, extra = [], {}
    thrust_prev = float(plant.last_applied[0])
    noise = rng.normal(0.0, scenario.noise_std, n) if scenario.noise_std > 0 else np.zeros(n)
    gust = scenario.gust_force(n, dt, gust_rng)
    for k in range(n):
        # a float, as simulate now passes: with t[k] (numpy float64) a ramp's or sinusoid's
        # set-point came out a numpy scalar, which DMC.step takes on a slower path that
        # rounds differently (by ~1e-16); the loop's own arithmetic is the same either way
        tk = float(t[k])
        mass = scenario.mass(tk, plant.params.mass)
        if mass != plant.mass:
            plant.set_mass(mass)
        eta = scenario.efficiency(tk)
        if eta != plant.thrust_efficiency:
            plant.set_thrust_efficiency(eta)
        h = plant.altitude()
        y = h + noise[k]
        sp_now = scenario.setpoint(tk)
        sp = sp_now
        if horizon:
            sp = np.array([scenario.setpoint(tk + i * dt) for i in range(1, horizon + 1)])
        t0 = time.perf_counter()
        thrust = float(controller.step(y, sp))
        late = time.perf_counter() - t0 > dt
        d = scenario.disturbance_force(tk) + gust[k]
        plant.step(thrust_prev if (late and hold) else thrust, dt, d)
        applied = float(plant.last_applied[0])
        if hasattr(controller, "record_applied"):
            controller.record_applied(applied)
        thrust_prev = thrust
        row = (h, y, sp_now, getattr(controller, "last_command", thrust), thrust, applied)
        row += (d, noise[k], mass, eta)
        for key, value in zip(names, row, strict=True):
            cols[key][k] = value
        status.append(str(getattr(controller, "last_status", "ok")))
        if hasattr(controller, "trace_fields"):
            for key, value in controller.trace_fields().items():
                extra.setdefault(key, []).append(value)
    return cols, tuple(status), {k: np.asarray(v) for k, v in extra.items()}


def assert_same_trace(tr, ref) -> None:
    cols, status, extra = ref
    for key, expected in cols.items():
        np.testing.assert_array_equal(getattr(tr, key), expected, err_msg=key)
    assert tr.status == status
    assert sorted(tr.extra) == sorted(extra)
    for key, expected in extra.items():
        np.testing.assert_array_equal(tr.extra[key], expected, err_msg=key)


SHORT_CASES = {
    # noise, gust, a force step, a payload, a ramp set-point and a thrust loss between them
    "gusty": SCENARIOS["disturbance"].with_(t_end=6.0, noise_std=0.01, gust_std=0.3, t_gust=1.0),
    "payload": SCENARIOS["payload"].with_(t_end=5.0),
    "ramp": SCENARIOS["ramp"].with_(t_end=5.0),
}


@pytest.mark.parametrize("case", sorted(SHORT_CASES))
@pytest.mark.parametrize("which", ["PID", "DMC", "ADMC"])
def test_lean_loop_gives_the_trace_of_the_step_by_step_formula(case: str, which: str) -> None:
    """Bitwise: every column, status and extra history (timings aside) of simulate equals the
    old sample-by-sample loop's on the same seed."""
    from admc.sim.loops import admc_loop

    make = {
        "PID": pid_loop,
        "DMC": lambda: dmc_loop(solver="daqp"),
        "ADMC": lambda: admc_loop(solver="daqp"),
    }[which]
    sc = SHORT_CASES[case]
    if case == "payload" and which != "PID":
        sc = sc.with_(thrust_efficiency=0.8, t_thrust=3.0)
    tr = simulate(Quadrotor(), make(), sc, seed=5, preview=False)
    assert_same_trace(tr, reference_simulate(Quadrotor(), make(), sc, 0.025, seed=5))
    np.testing.assert_array_equal(tr.deadline_miss, tr.compute_time > tr.dt)


def test_lean_loop_with_preview_and_hold_matches_too() -> None:
    sc = SCENARIOS["ramp"].with_(t_end=3.0, noise_std=0.005)
    tr = simulate(Quadrotor(), dmc_loop(solver="daqp"), sc, seed=2, preview=True)
    assert_same_trace(
        tr, reference_simulate(Quadrotor(), dmc_loop(solver="daqp"), sc, 0.025, 2, True)
    )

    class LateEveryThird(SlowController):
        def step(self, y: float, setpoint: float) -> float:
            self.k += 1
            if self.k % 3 == 0:
                time.sleep(0.015)  # late at dt = 0.01; the others take microseconds
            return self.u + 0.05 * math.sin(self.k)

    sc = Scenario("hover", t_end=0.3)
    tr = simulate(Quadrotor(), LateEveryThird(0.55 * G), sc, dt=0.01, deadline="hold")
    ref = reference_simulate(Quadrotor(), LateEveryThird(0.55 * G), sc, 0.01, None, hold=True)
    assert_same_trace(tr, ref)
    assert tr.deadline_miss.sum() == 10


# ----------------------------------------------------------------- admc bench simulate / plant


def test_bench_simulate_rows_are_consistent() -> None:
    from admc.apps.bench import simulate as bench

    (row,) = bench.simulate_throughput(loops=("PID",), scenarios=("hover",), repeats=2, t_end=1.0)
    assert (row.loop, row.scenario, row.steps, row.repeats) == ("PID", "hover", 40, 2)
    assert 0 < row.steps_per_s_min <= row.steps_per_s <= row.steps_per_s_max
    shares = (row.controller_share, row.plant_share, row.loop_share)
    assert all(0.0 <= s <= 1.0 for s in shares)
    assert row.controller_share + row.plant_share <= 1.0 + 1e-12
    assert row.plant_backend in ("c", "casadi")
    assert bench.loop_markdown_row(row).count("|") == bench.LOOP_MARKDOWN_HEAD.split("\n")[0].count(
        "|"
    )


def test_bench_plant_times_every_variant() -> None:
    from admc.apps.bench import plant as bench

    rows = bench.plant_timing(calls=300, warmup=10)
    names = [r.variant for r in rows]
    assert "Quadrotor.step (casadi)" in names and names[-1].startswith("before")
    assert all(r.calls == 300 and 0 < r.median_us <= r.p99_us <= r.max_us for r in rows)


def test_cli_bench_plant_and_a_bad_simulate_option(capsys) -> None:
    from admc.apps.cli import main

    assert main(["bench", "plant", "--calls", "200"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("admc bench plant — ") and "| Quadrotor.step (casadi) | 200 |" in out
    assert main(["bench", "simulate", "--solver", "daqp", "--solver", "osqp"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("admc bench: --solver") and len(err.splitlines()) == 1
