"""The quadrotor plant against independent derivations.

References used here, none of them the code under test: scipy's rotation matrices (eq. (1) is
R(ZYX) applied to the body thrust), numpy's cross product (Euler's equation), the identity
R^T dR/dt = [omega]_x (the kinematics of eq. (2)), hand-written Jacobians at hover, finite
differences, scipy.linalg.expm for the ZOH discretisation, and CVODES for RK4.
"""

from __future__ import annotations

import math
import re

import casadi as ca
import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from admc.exceptions import ProblemError
from admc.models.quadrotor import (
    INPUT_NAMES,
    STATE_NAMES,
    Quadrotor,
    QuadrotorParams,
    altitude,
    altitude_channel,
    cvodes_step_function,
    dynamics,
    hover_input,
    hover_state,
    inputs_from_rotor_speeds,
    inputs_from_rotor_speeds_squared,
    limit_input,
    linearize,
    mixer_matrix,
    rk4_step_function,
    rotor_speeds_from_inputs,
    rotor_speeds_squared_from_inputs,
)

P = QuadrotorParams()
M, G = P.mass, P.gravity
IXX, IYY, IZZ = P.inertia
I = {name: i for i, name in enumerate(STATE_NAMES)}  # noqa: E741


def manoeuvre() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A non-trivial point: tilted, yawed, rotating, moving, with torques and a disturbance."""
    x = hover_state(1.0)
    x[3:6] = [0.2, -0.15, 0.3]
    x[6:9] = [0.3, -0.2, 0.1]
    x[9:12] = [0.5, -0.4, 0.3]
    u = np.array([6.0, 2e-3, -1.5e-3, 1e-3])
    p = np.array([M, 0.3])
    return x, u, p


# --------------------------------------------------------------------------- parameters


def test_defaults_are_table_1() -> None:
    assert (P.mass, P.arm_length, P.drag_factor, P.thrust_factor) == (0.55, 0.23, 7.5e-3, 3.13e-3)
    assert P.gravity == 9.81
    assert P.thrust_to_weight == 2.0
    assert_allclose(P.max_thrust, 2 * 0.55 * 9.81, rtol=1e-15, atol=0)
    assert_allclose(4 * P.thrust_factor * P.max_rotor_speed**2, P.max_thrust, rtol=1e-14, atol=0)
    assert_allclose(4 * P.thrust_factor * P.hover_rotor_speed**2, M * G, rtol=1e-14, atol=0)


def test_names() -> None:
    assert STATE_NAMES == ("x", "y", "z", "phi", "theta", "psi", "vx", "vy", "vz", "p", "q", "r")
    assert INPUT_NAMES == ("u1", "tau_phi", "tau_theta", "tau_psi")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass": 0.0}, "mass"),
        ({"mass": -1.0}, "mass"),
        ({"mass": math.nan}, "mass"),
        ({"mass": math.inf}, "mass"),
        ({"arm_length": 0.0}, "arm_length"),
        ({"drag_factor": -1e-3}, "drag_factor"),
        ({"thrust_factor": 0.0}, "thrust_factor"),
        ({"gravity": 0.0}, "gravity"),
        ({"inertia": (1e-3, 1e-3)}, "inertia"),
        ({"inertia": (1e-3, -1e-3, 1e-3)}, "inertia[1]"),
        ({"inertia": (1e-3, 1e-3, 3e-3)}, "inertia"),
        ({"thrust_to_weight": 1.0}, "thrust_to_weight"),
        ({"thrust_slew_rate": 0.0}, "thrust_slew_rate"),
        ({"mass": "heavy"}, "mass"),
    ],
)
def test_params_validation_names_the_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ProblemError, match=r"^" + re.escape(field)):
        QuadrotorParams(**kwargs)


def test_params_frozen_and_infinite_slew_allowed() -> None:
    p = QuadrotorParams(thrust_slew_rate=math.inf)
    assert p.thrust_slew_rate == math.inf
    with pytest.raises(AttributeError):
        p.mass = 1.0  # type: ignore[misc]


# --------------------------------------------------------------------------- rotor map


def test_mixer_is_the_plus_configuration() -> None:
    w = np.array([20.0, 21.0, 19.0, 22.0])
    w2 = w * w
    b, lb, d = P.thrust_factor, P.arm_length * P.thrust_factor, P.drag_factor
    expected = [
        b * w2.sum(),
        lb * (w2[3] - w2[1]),
        lb * (w2[2] - w2[0]),
        d * (-w2[0] + w2[1] - w2[2] + w2[3]),
    ]
    assert_allclose(inputs_from_rotor_speeds(w, P), expected, rtol=1e-14, atol=1e-16)
    assert_allclose(inputs_from_rotor_speeds_squared(w2, P), expected, rtol=1e-14, atol=1e-16)
    assert_allclose(mixer_matrix(P) @ w2, expected, rtol=1e-14, atol=1e-16)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 40.0), min_size=4, max_size=4))
def test_rotor_map_round_trip(w: list[float]) -> None:
    u = inputs_from_rotor_speeds(w, P)
    assert_allclose(rotor_speeds_from_inputs(u, P), w, rtol=1e-9, atol=1e-6)
    assert_allclose(rotor_speeds_squared_from_inputs(u, P), np.square(w), rtol=1e-9, atol=1e-9)


def test_rotor_speeds_at_hover_and_infeasible_input() -> None:
    assert_allclose(
        rotor_speeds_from_inputs(hover_input(P), P), [P.hover_rotor_speed] * 4, rtol=1e-14, atol=0
    )
    with pytest.raises(ProblemError, match=r"^u: needs omega_"):
        rotor_speeds_from_inputs([1.0, 1.0, 0.0, 0.0], P)  # roll torque larger than thrust allows


# --------------------------------------------------------------------------- dynamics


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def test_translation_is_rotated_body_thrust() -> None:
    x, u, p = manoeuvre()
    phi, theta, psi = x[3:6]
    R = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()  # R = Rz Ry Rx
    f_dist = p[1]
    acc = R @ np.array([0.0, 0.0, -u[0]]) / M + np.array([0.0, 0.0, G - f_dist / M])
    xdot = dynamics(x, u, P, disturbance=f_dist)
    assert_allclose(xdot[6:9], acc, rtol=1e-13, atol=1e-14)
    assert_allclose(xdot[0:3], x[6:9], rtol=0, atol=0)


def test_rotation_is_euler_equation() -> None:
    x, u, _ = manoeuvre()
    J = np.diag(P.inertia)
    w = x[9:12]
    wdot = np.linalg.solve(J, u[1:] - np.cross(w, J @ w))
    assert_allclose(dynamics(x, u, P)[9:12], wdot, rtol=1e-13, atol=1e-14)


def test_euler_kinematics_satisfy_rotation_identity() -> None:
    # R^T dR/dt = [omega]_x: the W of eq. (2) is right iff this holds
    x, u, _ = manoeuvre()
    eul, w = x[3:6], x[9:12]
    eul_dot = dynamics(x, u, P)[3:6]

    def R(e: np.ndarray) -> np.ndarray:
        return Rotation.from_euler("ZYX", [e[2], e[1], e[0]]).as_matrix()

    h = 1e-6
    dR = (R(eul + h * eul_dot) - R(eul - h * eul_dot)) / (2 * h)
    assert_allclose(R(eul).T @ dR, skew(w), rtol=0, atol=1e-8)


def test_hover_is_equilibrium_and_disturbance_is_up() -> None:
    x = hover_state(3.0)
    assert altitude(x) == 3.0 and x[I["z"]] == -3.0
    assert_allclose(dynamics(x, hover_input(P), P), np.zeros(12), rtol=0, atol=1e-15)
    # +1 N up at hover thrust: zddot = -1/m, i.e. hddot = +1/m
    xdot = dynamics(x, hover_input(P), P, disturbance=1.0)
    assert_allclose(xdot[I["vz"]], -1.0 / M, rtol=1e-14, atol=0)
    # the trim input cancels the disturbance, and mass is a runtime parameter
    assert_allclose(
        dynamics(x, hover_input(P, mass=0.8, disturbance=1.0), P, mass=0.8, disturbance=1.0),
        np.zeros(12),
        rtol=0,
        atol=1e-15,
    )


# --------------------------------------------------------------------------- integration


def rollout(f: ca.Function, n: int, T: float = 1.0) -> np.ndarray:
    x, u, p = manoeuvre()
    for _ in range(n):
        x = np.asarray(f(x, u, p, T / n)).ravel()
    return x


@pytest.fixture(scope="module")
def cvodes_reference() -> np.ndarray:
    x, u, p = manoeuvre()
    return np.asarray(cvodes_step_function(P)(x, u, p, 1.0)).ravel()


def test_rk4_is_one_casadi_function() -> None:
    f = rk4_step_function(P)
    assert isinstance(f, ca.Function)
    assert f.name_in() == ["x", "u", "p", "dt"] and f.name_out() == ["x_next"]


def test_rk4_matches_cvodes(cvodes_reference: np.ndarray) -> None:
    # 1 s, 40 steps of the paper's 25 ms: the manoeuvre moves every state
    x_rk = rollout(rk4_step_function(P), 40)
    x0, _, _ = manoeuvre()
    assert np.abs(x_rk - x0).min() > 1e-3
    assert_allclose(x_rk, cvodes_reference, rtol=0, atol=5e-8)
    # sub-stepping is the same as more steps
    assert_allclose(rollout(rk4_step_function(P, substeps=2), 20), x_rk, rtol=0, atol=1e-12)


def test_rk4_is_fourth_order(cvodes_reference: np.ndarray) -> None:
    err = [np.abs(rollout(rk4_step_function(P), n) - cvodes_reference).max() for n in (10, 20, 40)]
    ratios = [err[0] / err[1], err[1] / err[2]]
    assert all(13.0 < r < 19.0 for r in ratios), ratios


def test_cvodes_is_converged(cvodes_reference: np.ndarray) -> None:
    x, u, p = manoeuvre()
    looser = np.asarray(cvodes_step_function(P, abstol=1e-11, reltol=1e-10)(x, u, p, 1.0)).ravel()
    assert_allclose(looser, cvodes_reference, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------- linearisation


def hover_jacobians(psi: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """By hand from eqs. (1)-(2) at level hover with heading psi, u1 = m g."""
    A = np.zeros((12, 12))
    A[0:3, 6:9] = np.eye(3)
    A[3:6, 9:12] = np.eye(3)  # W(0, 0) = I
    c, s = math.cos(psi), math.sin(psi)
    A[I["vx"], I["theta"]] = -G * c
    A[I["vx"], I["phi"]] = -G * s
    A[I["vy"], I["theta"]] = -G * s
    A[I["vy"], I["phi"]] = G * c
    B = np.zeros((12, 4))
    B[I["vz"], 0] = -1.0 / M
    B[I["p"], 1], B[I["q"], 2], B[I["r"], 3] = 1 / IXX, 1 / IYY, 1 / IZZ
    return A, B


@pytest.mark.parametrize("psi", [0.0, 0.7])
def test_linearisation_at_hover_is_analytic(psi: float) -> None:
    lin = linearize(P, hover_state(2.0, yaw=psi))
    A, B = hover_jacobians(psi)
    assert_allclose(lin.A, A, rtol=1e-14, atol=1e-14)
    assert_allclose(lin.B, B, rtol=1e-14, atol=1e-14)
    assert_allclose(lin.residual, np.zeros(12), rtol=0, atol=1e-14)
    assert isinstance(lin.continuous, control.StateSpace) and lin.discrete is None


def test_linearisation_matches_finite_differences() -> None:
    x, u, p = manoeuvre()
    lin = linearize(P, x, u, disturbance=p[1])
    h = 1e-6

    def f(xx: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return dynamics(xx, uu, P, disturbance=p[1])

    fd_A = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(12)])
    fd_B = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(4)])
    assert_allclose(lin.A, fd_A, rtol=0, atol=1e-6)
    assert_allclose(lin.B, fd_B, rtol=0, atol=1e-6)
    assert np.abs(lin.residual).max() > 0.1  # not a trim point, and it says so


def test_discretisation_is_zoh_expm() -> None:
    dt = 0.025
    lin = linearize(P, dt=dt)
    assert lin.discrete is not None
    aug = np.zeros((16, 16))
    aug[:12, :12], aug[:12, 12:] = lin.A, lin.B
    E = expm(aug * dt)
    assert lin.discrete.dt == dt
    assert_allclose(lin.discrete.A, E[:12, :12], rtol=1e-12, atol=1e-14)
    assert_allclose(lin.discrete.B, E[:12, 12:], rtol=1e-12, atol=1e-14)


def test_altitude_channel_is_the_z_block_of_the_linearisation() -> None:
    lin = linearize(P)
    iz, ivz = I["z"], I["vz"]
    sel = [iz, ivz]
    # h = -z: the similarity S = -I leaves A and flips B
    ch = altitude_channel(P)
    assert_allclose(ch.A, lin.A[np.ix_(sel, sel)], rtol=0, atol=0)
    assert_allclose(ch.B, -lin.B[np.ix_(sel, [0])], rtol=0, atol=0)
    assert_allclose(ch.C, [[1.0, 0.0]], rtol=0, atol=0)
    dt = 0.025
    chd = altitude_channel(P, dt)
    assert_allclose(chd.A, [[1.0, dt], [0.0, 1.0]], rtol=1e-14, atol=1e-15)
    assert_allclose(chd.B, [[dt**2 / (2 * M)], [dt / M]], rtol=1e-12, atol=0)


# --------------------------------------------------------------------------- plant object


def test_reset_and_hover_stays_put() -> None:
    q = Quadrotor()
    q.reset(altitude=2.0)
    assert q.altitude() == 2.0 and q.time == 0.0
    for _ in range(40):
        q.step(M * G, 0.025)
    assert_allclose(q.state, hover_state(2.0), rtol=0, atol=1e-12)
    assert_allclose(q.time, 1.0, rtol=1e-14, atol=0)


def test_thrust_saturation_and_slew_limit_act_before_integration() -> None:
    dt = 0.025
    q = Quadrotor()
    q.reset(altitude=1.0)
    rate = P.thrust_slew_rate * dt
    thrust = [q.last_applied[0]]
    for _ in range(12):
        q.step(100.0, dt)
        thrust.append(q.last_applied[0])
    steps = np.diff(thrust)
    assert_allclose(steps[:5], rate, rtol=1e-12, atol=0)  # 5.40 -> 10.40 in 1 N steps
    assert_allclose(thrust[-1], P.max_thrust, rtol=1e-15, atol=0)  # then clamped at T_max
    assert np.all(q.last_rotor_speeds <= P.max_rotor_speed * (1 + 1e-12))
    # the integrated thrust was the applied one: at T_max hddot = (T_max - m g)/m = g
    v0 = q.climb_rate
    q.step(100.0, dt)
    assert_allclose(q.climb_rate - v0, G * dt, rtol=1e-12, atol=0)
    for _ in range(30):
        q.step(-5.0, dt)
    assert q.last_applied[0] == 0.0 and np.all(q.last_rotor_speeds == 0.0)


def test_rotor_clip_bounds_torques() -> None:
    applied, w2 = limit_input([M * G, 1.0, 0.0, 0.0], M * G, 0.025, P)
    assert np.all(w2 >= 0.0) and np.all(w2 <= P.max_rotor_speed**2 * (1 + 1e-12))
    # applied = u + M (clip(w2) - w2): M @ w2 up to the rounding of sums of terms ~ u1
    assert_allclose(applied, mixer_matrix(P) @ w2, rtol=1e-14, atol=1e-14 * M * G)
    assert 0.0 < applied[1] < 1.0


def test_disturbance_and_mass_change() -> None:
    dt = 0.025
    q = Quadrotor()
    q.reset(altitude=1.0)
    q.step(M * G, dt, disturbance=1.0)  # +1 N up: h = 1 + dt^2 / (2 m), RK4 exact
    assert_allclose(q.altitude(), 1.0 + dt**2 / (2 * M), rtol=1e-14, atol=0)
    q.reset(altitude=1.0)
    q.set_mass(2 * M)  # payload: nominal hover thrust now gives hddot = -g/2
    q.step(M * G, dt)
    assert_allclose(q.altitude(), 1.0 - G / 4 * dt**2, rtol=1e-14, atol=0)
    assert q.mass == 2 * M
    q.reset()
    assert q.mass == M
    with pytest.raises(ProblemError, match=r"^mass"):
        q.set_mass(0.0)


def test_cvodes_plant_agrees_with_rk4_plant() -> None:
    a, b = Quadrotor(integrator="rk4"), Quadrotor(integrator="cvodes")
    x, u, _ = manoeuvre()
    for q in (a, b):
        q.reset(state=x)
        for _ in range(20):
            q.step(u, 0.025)
    assert_allclose(a.state, b.state, rtol=0, atol=1e-7)


@pytest.mark.parametrize(
    ("call", "field"),
    [
        (lambda q: q.step(M * G, 0.0), "dt"),
        (lambda q: q.step(M * G, math.nan), "dt"),
        (lambda q: q.step(math.nan, 0.025), "u_cmd"),
        (lambda q: q.step([1.0, 2.0], 0.025), "u_cmd"),
        (lambda q: q.step(M * G, 0.025, disturbance=math.inf), "disturbance"),
        (lambda q: q.reset(state=np.zeros(11)), "state"),
        (lambda q: q.reset(altitude=math.nan), "altitude"),
        (lambda q: Quadrotor(integrator="euler"), "integrator"),  # type: ignore[arg-type]
        (lambda q: Quadrotor(substeps=0), "substeps"),
    ],
)
def test_plant_input_validation(call, field: str) -> None:
    with pytest.raises(ProblemError, match=r"^" + re.escape(field)):
        call(Quadrotor())


# --------------------------------------------------------------------------- the fast step


def random_flight(seed: int, n: int) -> list[tuple[object, float, float, float, float]]:
    """(u_cmd, dt, disturbance, mass, eta) per step: thrust around hover that saturates and
    slews, torques on a third of the steps (some large enough to clip rotors), a disturbance
    force, a payload and a thrust loss partway."""
    rng = np.random.default_rng(seed)
    steps = []
    for k in range(n):
        thrust = float(rng.uniform(-2.0, 1.3 * P.max_thrust))
        u: object = thrust
        if rng.random() < 1 / 3:
            scale = 1e-3 if rng.random() < 0.8 else 0.5
            u = [thrust, *rng.normal(0.0, scale, 3)]
        dt = float(rng.choice([0.025, 0.01, 1e-3]))
        mass = M if k < n // 3 else 1.3 * M
        eta = 1.0 if k < n // 2 else 0.8
        steps.append((u, dt, float(rng.normal(0.0, 0.5)), mass, eta))
    return steps


def fly(q: Quadrotor, steps: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States, applied inputs and rotor speeds after each step; restarts near hover whenever
    the random inputs have thrown the vehicle far (so the comparison stays in a sane range)."""
    q.reset(altitude=1.0)
    xs, us, ws = [], [], []
    for u, dt, d, mass, eta in steps:
        if mass != q.mass:
            q.set_mass(mass)
        if eta != q.thrust_efficiency:
            q.set_thrust_efficiency(eta)
        xs.append(q.step(u, dt, d))
        us.append(q.last_applied)
        ws.append(q.last_rotor_speeds)
        if np.abs(q.state[3:5]).max() > 1.0 or np.abs(q.state).max() > 1e3:
            q.reset(altitude=1.0, mass=q.mass, thrust_efficiency=q.thrust_efficiency)
    return np.array(xs), np.array(us), np.array(ws)


def reference_step(x, u_cmd, dt, d, mass, eta, previous_thrust):
    """The plant's step by the textbook route: M^-1 by np.linalg.solve, M @ clip(w2), and the
    RK4 CasADi Function called directly (the pre-buffer implementation)."""
    u = np.array([u_cmd, 0.0, 0.0, 0.0]) if np.ndim(u_cmd) == 0 else np.array(u_cmd, float)
    rate = P.thrust_slew_rate * dt
    u[0] = min(
        max(min(max(u[0], 0.0), P.max_thrust), previous_thrust - rate), previous_thrust + rate
    )
    w2 = np.clip(np.linalg.solve(mixer_matrix(P), u), 0.0, P.max_rotor_speed**2)
    applied = mixer_matrix(P) @ w2
    u_eff = applied * np.array([eta, eta, eta, 1.0])
    x_next = np.asarray(rk4_step_function(P)(x, u_eff, [mass, d], dt)).ravel()
    return x_next, applied, w2


def test_fast_step_matches_the_textbook_step() -> None:
    """Each step of the compiled (or buffered) plant from the state the reference reached."""
    q = Quadrotor()
    steps = random_flight(3, 400)
    q.reset(altitude=1.0)
    clipped = 0
    for u, dt, d, mass, eta in steps:
        q.set_mass(mass)
        q.set_thrust_efficiency(eta)
        x0, prev = q.state, float(q.last_applied[0])
        x_ref, applied_ref, w2_ref = reference_step(x0, u, dt, d, mass, eta, prev)
        x1 = q.step(u, dt, d)
        assert_allclose(x1, x_ref, rtol=1e-12, atol=1e-12)
        assert_allclose(q.last_applied, applied_ref, rtol=1e-12, atol=1e-14)
        assert_allclose(q.last_rotor_speeds**2, w2_ref, rtol=1e-12, atol=1e-9)
        if np.ndim(u) == 1 and 0.0 < applied_ref[0] < P.max_thrust:
            clipped += bool(np.any(w2_ref == 0.0) or np.any(w2_ref == P.max_rotor_speed**2))
        if np.abs(x1[3:5]).max() > 1.0:
            q.reset(altitude=1.0, mass=mass, thrust_efficiency=eta)
    assert clipped >= 5  # the torques clipped rotors, not only the thrust clamp


def test_generated_c_plant_agrees_with_the_casadi_plant() -> None:
    """2,000 random steps with both backends from the same start: states, applied inputs and
    rotor speeds to 1e-12."""
    c_plant, vm_plant = Quadrotor(), Quadrotor(codegen=False)
    assert vm_plant.backend == "casadi"
    if c_plant.backend != "c":
        pytest.skip("no working C compiler here: the plant runs on CasADi's evaluator only")
    steps = random_flight(11, 2000)
    xc, uc, wc = fly(c_plant, steps)
    xv, uv, wv = fly(vm_plant, steps)
    assert np.ptp(xc[:, I["z"]]) > 1.0  # the flight went somewhere
    assert_allclose(xc, xv, rtol=1e-12, atol=1e-12)
    assert_allclose(uc, uv, rtol=1e-12, atol=1e-15)
    assert_allclose(wc, wv, rtol=1e-12, atol=1e-12)


def test_scalar_thrust_is_applied_bitwise_below_saturation() -> None:
    q = Quadrotor()
    q.reset(altitude=1.0)
    rng = np.random.default_rng(5)
    for thrust in rng.uniform(4.0, 7.0, 50):
        q.reset(altitude=1.0)
        q.step(float(thrust), 1.0)  # a long dt: the slew limit does not bind
        assert q.last_thrust == thrust and q.last_applied[0] == thrust
        assert np.all(q.last_applied[1:] == 0.0)


def test_outputs_are_copies() -> None:
    q = Quadrotor()
    x = q.step(M * G, 0.025)
    u = q.last_applied
    x[:] = 99.0
    u[:] = 99.0
    assert q.state[0] == 0.0 and q.last_applied[0] == pytest.approx(M * G, rel=1e-15)


def test_numpy_and_int_thrusts_take_the_same_path_as_floats() -> None:
    a, b, c = Quadrotor(), Quadrotor(), Quadrotor()
    for k in range(30):
        a.step(5.0 + 0.01 * k, 0.025)
        b.step(np.float64(5.0 + 0.01 * k), 0.025)
        c.step([5.0 + 0.01 * k], 0.025)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.state, c.state)
    d = Quadrotor()
    d.step(6, 0.025)
    assert d.last_thrust == 6.0


def test_a_refused_step_changes_nothing() -> None:
    q = Quadrotor()
    q.reset(altitude=1.0)
    q.step([M * G, 1e-3, 0.0, 0.0], 0.025)
    x, u = q.state, q.last_applied
    for bad in (lambda: q.step(M * G, -1.0), lambda: q.step(M * G, 0.025, disturbance="x")):
        with pytest.raises(ProblemError):
            bad()
    assert_allclose(q.state, x, rtol=0, atol=0)
    assert_allclose(q.last_applied, u, rtol=0, atol=0)
    q.step(M * G, 0.025)  # a scalar thrust after a torque: the torques are zero again
    assert q.last_applied[1] == 0.0


def test_codegen_falls_back_without_a_working_compiler(tmp_path, monkeypatch) -> None:
    from admc.models.quadrotor import codegen, plant_step_function

    f = plant_step_function(P)
    monkeypatch.setenv("ADMC_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a "compiler" that always fails
    assert codegen.compiled(f) is None
    monkeypatch.setenv("CC", "no-such-compiler-anywhere")
    assert codegen.compiler() is None and codegen.compiled(f) is None
    monkeypatch.delenv("CC")
    monkeypatch.setenv("ADMC_CODEGEN", "0")
    assert codegen.compiled(f) is None
    assert list(tmp_path.iterdir()) == []  # nothing half-built left behind


def test_codegen_caches_the_library_by_source(tmp_path, monkeypatch) -> None:
    from admc.models.quadrotor import codegen, plant_step_function

    if codegen.compiler() is None:
        pytest.skip("no C compiler on the path")
    monkeypatch.setenv("ADMC_CACHE_DIR", str(tmp_path))
    f = plant_step_function(P)
    lib = codegen.compiled(f)
    assert lib is not None
    (built,) = tmp_path.iterdir()
    assert built.name.startswith("admc_quadrotor_plant-")
    stamp = built.stat().st_mtime_ns
    codegen._compiled.cache_clear()
    assert (
        codegen.compiled(f) is not None and built.stat().st_mtime_ns == stamp
    )  # loaded, not rebuilt
    other = plant_step_function(QuadrotorParams(mass=0.7))
    assert codegen.library_key(codegen.source(other), "cc") != codegen.library_key(
        codegen.source(f), "cc"
    )
    x, w = hover_state(1.0), np.array([M * G, 0, 0, 0, M * G, M, 0.0, 1.0, 0.025])
    assert_allclose(np.asarray(lib(x, w)[0]).ravel(), hover_state(1.0), rtol=0, atol=1e-15)


finite = {"allow_nan": False, "allow_infinity": False}


@settings(max_examples=150, deadline=None)
@given(
    thrust=st.floats(-2.0, 1.3 * P.max_thrust, **finite),
    torques=st.lists(st.floats(-0.5, 0.5, **finite), min_size=3, max_size=3),
    previous=st.floats(0.0, P.max_thrust, **finite),
    dt=st.floats(1e-4, 0.1, **finite),
    force=st.floats(-3.0, 3.0, **finite),
    mass=st.floats(0.3, 1.0, **finite),
    eta=st.floats(0.1, 1.0, **finite),
    attitude=st.lists(st.floats(-0.6, 0.6, **finite), min_size=9, max_size=9),
)
def test_plant_step_function_is_the_textbook_step(
    thrust, torques, previous, dt, force, mass, eta, attitude
) -> None:
    """plant_step_function, on CasADi's evaluator and compiled, against limit-then-RK4 written
    out with np.linalg.solve and the RK4 Function (to 1e-12)."""
    from admc.models.quadrotor import codegen, plant_step_function

    x = hover_state(1.0)
    x[3:12] = attitude  # angles, velocities and body rates
    u = [thrust, *torques]
    x_ref, applied_ref, w2_ref = reference_step(x, u, dt, force, mass, eta, previous)
    w = np.array([*u, previous, mass, force, eta, dt])
    f = plant_step_function(P)
    for fn in (f, codegen.compiled(f)):
        if fn is None:  # no compiler here: the evaluator's answer is checked alone
            continue
        x_next, aux = (np.asarray(v).ravel() for v in fn(x, w))
        assert_allclose(x_next, x_ref, rtol=1e-12, atol=1e-12)
        assert_allclose(aux[:4], applied_ref, rtol=1e-12, atol=1e-14)
        assert_allclose(aux[4:], w2_ref, rtol=1e-12, atol=1e-9)
