"""The cases where the plant really changes: payload +50 %, thrust loss, a random gust.

References are independent of the code under test: closed-form kinematics of a constant
acceleration, the force balance at trim worked by hand, scipy's ``lfilter`` for the gust
recursion, the statistics of an AR(1) process, and plain ``numpy.random`` draws for the seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.signal import lfilter

import admc
from admc.models.quadrotor import DEFAULT_INERTIA, Quadrotor
from admc.sim.scenarios import SCENARIOS, Scenario
from admc.sim.simulate import simulate
from admc.sim.trace import Trace

M, G = 0.55, 9.81
DT = 0.025
IXX, _, IZZ = DEFAULT_INERTIA


class HeldThrust:
    """Open loop: the same thrust every sample, no feedback."""

    def __init__(self, thrust: float) -> None:
        self.thrust = thrust

    def step(self, y: float, setpoint: float) -> float:
        return self.thrust


# --------------------------------------------------------------------------- plant: thrust loss


@pytest.mark.parametrize(("eta0", "eta"), [(1.0, 0.75), (0.75, 0.6)])
def test_thrust_loss_gives_the_hand_computed_acceleration(eta0: float, eta: float) -> None:
    """Held thrust T: h(t) = h0 + a t²/2 with a = (η T - m g)/m; RK4 is exact on a parabola."""
    q = Quadrotor()
    q.reset(altitude=1.0, thrust_efficiency=eta0)
    thrust = M * G / eta0  # the trim of eta0, which reset starts the slew limiter from
    assert q.last_applied[0] == pytest.approx(thrust, rel=1e-15)
    q.step(thrust, DT)
    assert_allclose(q.altitude(), 1.0, rtol=0, atol=1e-12)  # trim holds at eta0
    q.reset(altitude=1.0, thrust_efficiency=eta0)
    q.set_thrust_efficiency(eta)
    assert q.thrust_efficiency == eta
    a = (eta * thrust - M * G) / M
    n = 80  # 2 s
    for _ in range(n):
        q.step(thrust, DT)
        # what the motors were commanded after the limits, not the force produced
        assert q.last_applied[0] == thrust
    t = n * DT
    assert_allclose(q.altitude(), 1.0 + 0.5 * a * t**2, rtol=1e-12, atol=0)
    assert_allclose(q.climb_rate, a * t, rtol=1e-12, atol=0)


def test_thrust_loss_scales_roll_torque_not_yaw_torque() -> None:
    """Roll torque is a thrust difference (η τ); yaw torque is rotor drag (unchanged)."""
    eta, tau = 0.5, 1e-3
    for u, i_rate, inertia, scale in (
        ([M * G, tau, 0.0, 0.0], 9, IXX, eta),
        ([M * G, 0.0, 0.0, tau], 11, IZZ, 1.0),
    ):
        q = Quadrotor()
        q.reset(altitude=1.0)
        q.set_thrust_efficiency(eta)
        q.step(u, DT)
        assert_allclose(q.last_applied, u, rtol=1e-12, atol=1e-15)
        # from rest with one torque: rate = scale * tau * dt / I exactly
        assert_allclose(q.state[i_rate], scale * tau * DT / inertia, rtol=1e-12, atol=0)


def test_reset_restores_full_thrust() -> None:
    q = Quadrotor()
    assert q.thrust_efficiency == 1.0
    q.set_thrust_efficiency(0.8)
    q.reset()
    assert q.thrust_efficiency == 1.0
    assert q.last_applied[0] == pytest.approx(M * G, rel=1e-15)


@pytest.mark.parametrize("eta", [0.0, -0.5, 1.01, math.nan, math.inf, "x", None])
def test_bad_thrust_efficiency_is_refused_by_the_plant(eta: object) -> None:
    q = Quadrotor()
    with pytest.raises(admc.ProblemError, match=r"^thrust_efficiency") as err:
        q.set_thrust_efficiency(eta)  # type: ignore[arg-type]
    assert isinstance(err.value, ValueError)
    with pytest.raises(admc.ProblemError, match=r"^thrust_efficiency"):
        q.reset(thrust_efficiency=eta)  # type: ignore[arg-type]
    assert q.thrust_efficiency == 1.0


def test_simulate_applies_the_thrust_loss_on_the_open_loop_plant() -> None:
    """Held m g with η = 0.75 from t = 1 s: h = h0 - (1 - η) g (t - 1)²/2 after it."""
    eta, t_loss, h0 = 0.75, 1.0, 5.0
    sc = Scenario("loss", thrust_efficiency=eta, t_thrust=t_loss, h0=h0, t_end=3.0)
    tr = simulate(Quadrotor(), HeldThrust(M * G), sc, dt=DT)
    a = (eta * M * G - M * G) / M
    tau = np.maximum(tr.t - t_loss, 0.0)
    assert_allclose(tr.altitude, h0 + 0.5 * a * tau**2, rtol=0, atol=1e-11)
    assert_array_equal(tr.thrust_efficiency, np.where(tr.t >= t_loss, eta, 1.0))
    assert_allclose(tr.thrust, M * G, rtol=1e-15, atol=0)  # the command, not η × it


# --------------------------------------------------------------------------- scenario fields


def test_new_profiles_by_hand() -> None:
    loss = Scenario("l", thrust_efficiency=0.75, t_thrust=2.0)
    assert [loss.efficiency(t) for t in (0.0, 1.99, 2.0, 50.0)] == [1.0, 1.0, 0.75, 0.75]
    assert Scenario("none").efficiency(10.0) == 1.0
    assert SCENARIOS["payload50"].mass(1.9, M) == M
    assert SCENARIOS["payload50"].mass(2.0, M) == pytest.approx(1.5 * M, rel=1e-15)
    assert SCENARIOS["thrust_loss"].efficiency(2.0) == 0.75
    gust = SCENARIOS["gust"]
    assert (gust.gust_std, gust.gust_tau, gust.t_gust, gust.gust_duration) == (0.4, 1.0, 2.0, 10.0)
    # the gust is random, not part of the deterministic force
    assert gust.disturbance_force(5.0) == 0.0
    assert Scenario("none").gust_force(10, DT, np.random.default_rng(0)).tolist() == [0.0] * 10


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"thrust_efficiency": 0.0}, "thrust_efficiency"),
        ({"thrust_efficiency": 1.5}, "thrust_efficiency"),
        ({"thrust_efficiency": -0.2}, "thrust_efficiency"),
        ({"thrust_efficiency": math.nan}, "thrust_efficiency"),
        ({"thrust_efficiency": "most"}, "thrust_efficiency"),
        ({"t_thrust": math.nan}, "t_thrust"),
        ({"gust_std": -0.1}, "gust_std"),
        ({"gust_std": math.inf}, "gust_std"),
        ({"gust_tau": 0.0}, "gust_tau"),
        ({"gust_tau": -1.0}, "gust_tau"),
        ({"gust_tau": math.nan}, "gust_tau"),
        ({"t_gust": math.inf}, "t_gust"),
        ({"gust_duration": -1.0}, "gust_duration"),
        ({"gust_duration": math.nan}, "gust_duration"),
    ],
)
def test_bad_new_fields_name_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}") as err:
        Scenario("bad", **kwargs)
    assert isinstance(err.value, ValueError)
    with pytest.raises(admc.ProblemError, match=rf"^{field}"):
        SCENARIOS["step"].with_(**kwargs)


@pytest.mark.parametrize(
    ("n", "dt", "field"), [(-1, DT, "n"), (2.5, DT, "n"), (10, 0.0, "dt"), (10, math.nan, "dt")]
)
def test_bad_gust_arguments(n: float, dt: float, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}"):
        SCENARIOS["gust"].gust_force(n, dt, np.random.default_rng(0))  # type: ignore[arg-type]


# --------------------------------------------------------------------------- gust


def test_gust_is_the_exact_ou_recursion_from_the_stationary_law() -> None:
    """g_0 = σ w_0, g_j = a g_(j-1) + σ √(1-a²) w_j, by scipy's lfilter on the same draws."""
    sc = Scenario("g", gust_std=0.4, gust_tau=0.7, t_gust=0.0)
    n, dt = 500, 0.05
    g = sc.gust_force(n, dt, np.random.default_rng(3))
    w = np.random.default_rng(3).standard_normal(n)
    a = math.exp(-dt / 0.7)
    x = 0.4 * math.sqrt(1 - a * a) * w
    x[0] = 0.4 * w[0]
    assert_allclose(g, lfilter([1.0], [1.0, -a], x), rtol=1e-12, atol=1e-15)


def test_gust_statistics_match_std_and_correlation() -> None:
    """Sample std, lag-1 correlation and mean over 2e5 samples of one long window.

    Tolerances are 5 standard errors of each estimator for an AR(1) with a = e^(-dt/τ):
    sd(ŝ)/σ ≈ √((1+a²)/(2N(1-a²))) = 0.5 %, sd(r̂₁) ≈ √((1-a²)/N) = 0.001,
    sd(mean) = σ √((1+a)/(N(1-a))) = 0.004 N. The seed is fixed, so the test is deterministic;
    the 5σ bound says it does not pass by luck of that seed.
    """
    std, tau, dt, n = 0.4, 1.0, 0.1, 200_000
    sc = Scenario("g", gust_std=std, gust_tau=tau, t_gust=0.0)
    g = sc.gust_force(n, dt, np.random.default_rng(2024))
    a = math.exp(-dt / tau)
    se_s = math.sqrt((1 + a * a) / (2 * n * (1 - a * a)))
    se_r = math.sqrt((1 - a * a) / n)
    se_m = std * math.sqrt((1 + a) / (n * (1 - a)))
    assert abs(np.std(g) / std - 1.0) < 5 * se_s
    c = g - g.mean()
    r1 = float(np.dot(c[:-1], c[1:]) / np.dot(c, c))
    assert abs(r1 - a) < 5 * se_r
    assert abs(g.mean()) < 5 * se_m


def test_gust_is_zero_outside_its_window() -> None:
    sc = SCENARIOS["gust"]  # 2 s to 12 s
    n = round(sc.t_end / DT)
    g = sc.gust_force(n, DT, np.random.default_rng(5))
    t = np.arange(n) * DT
    inside = (t >= 2.0) & (t < 12.0)
    assert_array_equal(g[~inside], 0.0)
    assert np.all(g[inside] != 0.0)
    assert np.count_nonzero(inside) == 400


def test_gust_is_seeded_and_independent_of_the_noise() -> None:
    """simulate draws the gust from SeedSequence(seed).spawn(1)[0] and the noise as before."""
    sc = SCENARIOS["gust"].with_(noise_std=0.02, t_end=5.0)
    n = round(sc.t_end / DT)
    a = simulate(Quadrotor(), admc.pid_loop(), sc, seed=7)
    b = simulate(Quadrotor(), admc.pid_loop(), sc, seed=7)
    c = simulate(Quadrotor(), admc.pid_loop(), sc, seed=8)
    assert_array_equal(a.disturbance, b.disturbance)
    assert not np.array_equal(a.disturbance, c.disturbance)
    child = np.random.SeedSequence(7).spawn(1)[0]
    expected = sc.gust_force(n, DT, np.random.default_rng(child))
    assert_array_equal(a.disturbance, expected)
    # the noise is the plain draw it always was, gust or no gust
    assert_array_equal(a.noise, np.random.default_rng(7).normal(0.0, 0.02, n))
    plain = simulate(Quadrotor(), admc.pid_loop(), sc.with_(gust_std=0.0), seed=7)
    assert_array_equal(plain.noise, a.noise)


def test_noise_case_draws_are_unchanged() -> None:
    sc = SCENARIOS["noise"]
    tr = simulate(Quadrotor(), admc.pid_loop(), sc, seed=1)
    n = round(sc.t_end / DT)
    assert_array_equal(tr.noise, np.random.default_rng(1).normal(0.0, sc.noise_std, n))


def test_gust_enters_the_plant_as_a_force() -> None:
    """Open loop at hover thrust: v(t_k) = Σ_(j<k) g_j dt / m, the force held each sample."""
    sc = Scenario("g", gust_std=0.4, gust_tau=1.0, t_gust=0.5, gust_duration=1.0, t_end=2.0)
    tr = simulate(Quadrotor(), HeldThrust(M * G), sc, dt=DT, seed=4)
    v = np.r_[0.0, np.cumsum(tr.disturbance)[:-1]] * DT / M
    h = 1.0 + np.r_[0.0, np.cumsum(v[:-1] * DT + tr.disturbance[:-1] * DT**2 / (2 * M))]
    assert_allclose(tr.altitude, h, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- closed loop (PID)


@pytest.mark.parametrize(
    ("name", "mass", "eta"),
    [("payload50", 1.5 * M, 1.0), ("thrust_loss", M, 0.75), ("gust", M, 1.0)],
)
def test_pid_recovers_on_each_new_case(name: str, mass: float, eta: float) -> None:
    """Integral action: the altitude returns to the set-point with the trim thrust m g / η."""
    sc = SCENARIOS[name]
    tr = simulate(Quadrotor(), admc.pid_loop(), sc, seed=1)
    assert len(tr) == round(sc.t_end / DT)
    for col in (tr.altitude, tr.thrust, tr.disturbance):
        assert np.isfinite(col).all()
    err = tr.altitude - tr.setpoint
    assert np.max(np.abs(err)) < 0.5  # stays near the hover, whatever happened
    tail = tr.t >= sc.t_end - 2.0
    assert np.max(np.abs(err[tail])) < 5e-3
    assert tr.thrust[-1] == pytest.approx(mass * G / eta, abs=5e-3)
    assert tr.mass[-1] == pytest.approx(mass, rel=1e-15)
    assert tr.thrust_efficiency[-1] == eta
    if name == "thrust_loss":
        assert tr.thrust_efficiency[0] == 1.0
    if name == "gust":
        assert np.std(tr.disturbance[(tr.t >= 2.0) & (tr.t < 12.0)]) > 0.1
        assert_array_equal(tr.disturbance[tr.t >= 12.0], 0.0)


def test_trace_without_thrust_efficiency_defaults_to_full_thrust() -> None:
    n = 4
    z = np.zeros(n)
    tr = Trace(
        name="x",
        controller="c",
        dt=DT,
        t=np.arange(n) * DT,
        altitude=z,
        measured=z,
        setpoint=z,
        command=z,
        thrust_cmd=z,
        thrust=z,
        disturbance=z,
        noise=z,
        mass=z + M,
        compute_time=z,
        deadline_miss=np.zeros(n, dtype=bool),
        status=("ok",) * n,
    )
    assert_array_equal(tr.thrust_efficiency, np.ones(n))
    assert_array_equal(tr.to_pandas()["thrust_efficiency"].to_numpy(), np.ones(n))
