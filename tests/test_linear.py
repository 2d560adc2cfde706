"""admc.linear against python-control, hand-run difference equations and the nonlinear plant.

The independent references here: the PID's difference equations of admc/models/pid.py (``PID.step``
with no limit active) written out by hand around the exact ZOH double integrator
:math:`\\ddot h = (u + F)/m`; the real :class:`admc.DMC` stepped sample by sample; the
nonlinear :class:`admc.Quadrotor` (RK4 integrates a held thrust exactly at zero attitude); and
loop frequency responses evaluated directly with numpy from the DMC's measured impulse
response and the PID/plant formulas of the module docstrings.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc.models.identification import run_experiment
from admc.models.linear import cascade_margins, dmc_state_space, force_responses, loop_model
from admc.models.pid import PID, altitude_closed_loop, altitude_loop_margins, tune_altitude_pid

P = admc.QuadrotorParams()
DT = 0.025
GAINS = tune_altitude_pid(P, DT)


# --------------------------------------------------------------------------- references


def hand_loop(
    cmd: np.ndarray, force: np.ndarray, gains=GAINS, mass: float = P.mass, h0: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """The unsaturated PID loop in deviation variables, by hand: ``PID.step``'s difference
    equations (no clamp, so no back-calculation) and the exact ZOH double integrator.

    ``h[k]`` is the altitude measured at sample k, before the thrust of sample k is applied;
    ``u[k]`` the thrust deviation the PID asks for at sample k."""
    g = gains
    a_d, b_d = g.tf / (g.tf + g.dt), g.kd / (g.tf + g.dt)
    n = len(cmd)
    h_out, u_out = np.empty(n), np.empty(n)
    h, v, integ, deriv, y_prev = h0, 0.0, 0.0, 0.0, h0
    for k in range(n):
        y = h
        deriv = a_d * deriv - b_d * (y - y_prev)
        u = g.kp * (g.setpoint_weight * cmd[k] - y) + integ + deriv
        integ += g.ki * g.dt * (cmd[k] - y)
        y_prev = y
        h_out[k], u_out[k] = h, u
        acc = (u + force[k]) / mass
        h += v * g.dt + 0.5 * acc * g.dt**2
        v += acc * g.dt
    return h_out, u_out


def unconstrained_twin(dmc: admc.DMC) -> admc.DMC:
    """The same step response and tuning with no bound: the linear controller cascade_margins
    analyses."""
    return admc.DMC(dmc.step_response_, dmc.p, dmc.c, dmc.r, alpha=dmc.alpha, solver="closed-form")


def closed_loop_run(dmc: admc.DMC, n: int, h0: float = 0.01) -> np.ndarray:
    """The linear cascade (unconstrained DMC -> hand PID -> ZOH plant) in deviation
    variables, started from rest at altitude h0 with set-point 0; returns the altitude."""
    g = GAINS
    ctl = unconstrained_twin(dmc)
    ctl.reset(y=0.0, u=0.0)
    a_d, b_d = g.tf / (g.tf + g.dt), g.kd / (g.tf + g.dt)
    h, v, integ, deriv, y_prev = h0, 0.0, 0.0, 0.0, h0
    out = np.empty(n)
    for k in range(n):
        y = h
        out[k] = y
        cmd = ctl.step(y, 0.0)
        deriv = a_d * deriv - b_d * (y - y_prev)
        u = g.kp * (cmd - y) + integ + deriv
        integ += g.ki * g.dt * (cmd - y)
        y_prev = y
        acc = u / P.mass
        h += v * g.dt + 0.5 * acc * g.dt**2
        v += acc * g.dt
    return out


def loop_frequency_responses(dmc: admc.DMC, n_w: int = 60000) -> dict[str, np.ndarray]:
    """L(e^{jω}) at the two breaks, computed without python-control.

    The DMC's transfer y -> u is measured: the Δu impulse response of the real (unconstrained)
    DMC, summed as a polynomial in z^-1, over (1 - z^-1). The PID and plant are the formulas
    of admc/models/pid.py's docstring. Outer: -D_y T; sensor: G (C_y - C_r D_y)."""
    g = GAINS
    ctl = unconstrained_twin(dmc)
    ctl.reset(y=0.0, u=0.0)
    u = np.array([ctl.step(1.0 if k == 0 else 0.0, 0.0) for k in range(4000)])
    h = np.diff(np.r_[0.0, u])
    assert np.abs(h[-200:]).max() < 1e-12  # the impulse response has died out
    w = np.linspace(1e-3, math.pi / DT * 0.999, n_w)
    z = np.exp(1j * w * DT)
    dy = np.polyval(h[::-1], 1.0 / z) / (1.0 - 1.0 / z)
    cr = g.kp + g.ki * DT / (z - 1)
    cy = cr + g.kd * (z - 1) / ((g.tf + DT) * z - g.tf)
    G = DT**2 / (2 * P.mass) * (z + 1) / (z - 1) ** 2
    T = cr * G / (1 + cy * G)
    return {"w": w, "outer": -dy * T, "sensor": G * (cy - cr * dy)}


def grid_margins(L: np.ndarray, w: np.ndarray) -> tuple[float, float]:
    """(upper gain margin dB, phase margin deg nearest 0) by sign changes on a dense grid."""
    mag = np.abs(L)
    i = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    pm = (np.angle(L[i], deg=True) + 180.0) % 360.0
    pm = np.where(pm > 180.0, pm - 360.0, pm)
    j = np.nonzero((np.diff(np.sign(L.imag)) != 0) & (L.real[:-1] < 0))[0]
    gm = -20 * np.log10(np.abs(L[j]))
    up = gm[gm > 0]
    return (
        float(up.min()) if up.size else math.inf,
        float(pm[np.argmin(np.abs(pm))]) if pm.size else math.inf,
    )


# --------------------------------------------------------------------------- 1. loop_model


def test_loop_model_matches_python_control_closed_loop() -> None:
    m = loop_model(GAINS, P)
    tf = altitude_closed_loop(GAINS, P)
    n = 600
    _, y = control.step_response(tf, T=np.arange(n + 1) * DT)
    y = np.ravel(y)
    assert y[0] == 0.0  # strictly proper: nothing at the step
    # ARXModel.step_response(n)[0] is the output one sample after the step: y[1]
    np.testing.assert_allclose(m.step_response(n), y[1:], rtol=0, atol=1e-10)
    assert m.dc_gain == pytest.approx(1.0, abs=1e-9)
    assert m.na == 4 and m.nb == 4
    np.testing.assert_allclose(
        np.sort_complex(m.poles), np.sort_complex(control.poles(tf)), rtol=0, atol=1e-9
    )


def test_loop_model_matches_hand_run_difference_equations() -> None:
    n = 600
    h, _ = hand_loop(np.ones(n + 1), np.zeros(n + 1))
    assert h[0] == 0.0
    np.testing.assert_allclose(loop_model(GAINS, P).step_response(n), h[1:], rtol=0, atol=1e-10)


def test_loop_model_matches_small_step_of_the_nonlinear_plant() -> None:
    """A 1 cm step (from sample 10) on the nonlinear quadrotor under the real PID.

    With zero attitude the altitude channel of eqs (1)-(2) is exactly h'' = (u1 - mg)/m, RK4
    integrates a held thrust on it exactly, and the PID is linear while no limit is hit
    (n_saturated == 0 checks the thrust range and slew). So the only difference is rounding:
    ~1e-16 relative on h = 1 m, accumulated over 800 samples -> 1e-9 m is generous, and 1e-3
    of the 1 cm step."""
    amp = 0.01
    ex = run_experiment("step", dt=DT, t_end=20.0, amplitude=amp, h0=1.0)
    assert ex.n_saturated == 0
    s = loop_model(GAINS, P).step_response(ex.y.size - 11)
    np.testing.assert_allclose(ex.y[:11], 0.0, atol=1e-12)  # y[10] is before the step acts
    np.testing.assert_allclose(ex.y[11:], amp * s, rtol=0, atol=1e-9)
    assert ex.y[-1] == pytest.approx(amp, rel=1e-3)  # DC gain 1, observed on the plant


# --------------------------------------------------------------------------- 2. force_responses


def test_force_responses_match_hand_run_loop() -> None:
    n = 400
    s_d, s_dz = force_responses(GAINS, P, n=n)
    assert s_d.shape == (n,) and s_dz.shape == (n,)
    h, u = hand_loop(np.zeros(n + 1), np.ones(n + 1))
    np.testing.assert_allclose(s_d, h[1:], rtol=0, atol=1e-10)
    np.testing.assert_allclose(s_dz, u[:n], rtol=0, atol=1e-10)
    assert s_dz[0] == 0.0


def test_force_responses_final_values() -> None:
    s_d, s_dz = force_responses(GAINS, P, n=3000)
    # integral action: the altitude returns; the PID cancels the force with -1 N of thrust
    assert abs(s_d[-1]) < 1e-9
    assert s_dz[-1] == pytest.approx(-1.0, abs=1e-9)
    assert s_d[:40].max() > 1e-3  # it did move in between (a unit force is not nothing)


def test_force_responses_match_nonlinear_plant_with_a_small_force() -> None:
    """0.05 N up from sample 0, at hover under the real PID, scaled by 1/F. Exact up to
    rounding for the reasons of the small-step test; the thrust moves < 0.05 N, far from
    the 1 N/sample slew limit and the [0, T_max] range (checked)."""
    n, F, h0 = 400, 0.05, 1.0
    plant, pid = admc.Quadrotor(P), PID(GAINS)
    plant.reset(h0)
    h, du = np.empty(n + 1), np.empty(n)
    for k in range(n + 1):
        h[k] = plant.altitude() - h0
        if k == n:
            break
        thrust = pid.step(plant.altitude(), h0)
        plant.step(thrust, DT, disturbance=F)
        assert plant.last_applied[0] == pytest.approx(thrust, abs=1e-12)
        du[k] = thrust - P.hover_thrust
        pid.record_applied(plant.last_applied[0])
    s_d, s_dz = force_responses(GAINS, P, n=n)
    np.testing.assert_allclose(h[1:] / F, s_d, rtol=0, atol=1e-7)
    np.testing.assert_allclose(du / F, s_dz, rtol=0, atol=1e-7)


def test_force_responses_rejects_bad_n() -> None:
    for bad in (1, 0, 2.5, True, "10"):
        with pytest.raises(admc.ProblemError, match="n"):
            force_responses(GAINS, P, n=bad)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- 3. dmc_state_space


def _run_ss(sys: control.StateSpace, y: np.ndarray, d: np.ndarray) -> np.ndarray:
    A, B, C, D = (np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.D))
    x = np.zeros(A.shape[0])
    out = np.empty(y.size)
    for k in range(y.size):
        w = np.array([y[k], d[k]])
        out[k] = (C @ x + D @ w).item()
        x = A @ x + B @ w
    return out


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    alpha=st.sampled_from([0.0, 0.5, 0.9]),
    pc=st.sampled_from([(5, 5), (10, 3), (20, 5)]),
    with_d=st.booleans(),
)
def test_dmc_state_space_reproduces_the_dmc(seed: int, alpha: float, pc, with_d: bool) -> None:
    p, c = pc
    rng = np.random.default_rng(seed)
    s = loop_model(GAINS, P).step_response(80)
    sd = force_responses(GAINS, P, n=60)[0] * rng.uniform(0.5, 20.0) if with_d else None
    dmc = admc.DMC(s, p, c, 0.01 + rng.uniform(0, 1), alpha=alpha, disturbance_response=sd)
    assert not dmc._bounded  # Constraints() is unbounded: every step is the closed form
    dmc.reset(y=0.0, u=0.0)
    n = 150
    y = rng.normal(0.0, 0.1, n)
    d = np.cumsum(rng.normal(0.0, 0.3, n)) if with_d else np.zeros(n)
    u = np.empty(n)
    for k in range(n):
        dmc.feed_forward(float(d[k]))
        u[k] = dmc.step(float(y[k]), 0.0)
    ref = _run_ss(dmc_state_space(dmc, DT), y, d)
    scale = max(1.0, float(np.abs(u).max()))
    np.testing.assert_allclose(ref, u, rtol=0, atol=1e-9 * scale)
    assert np.abs(u).max() > 1e-3  # the comparison is not between two zero sequences


def test_dmc_state_space_python_control_simulation() -> None:
    """The same with python-control's own simulator and the default dmc_loop's DMC model."""
    d0 = admc.dmc_loop().outer
    sd = force_responses(GAINS, P, n=400)[0]
    dmc = admc.DMC(d0.step_response_, d0.p, d0.c, d0.r, alpha=d0.alpha, disturbance_response=sd)
    dmc.reset(y=0.0, u=0.0)
    rng = np.random.default_rng(3)
    n = 200
    y, d = rng.normal(0, 0.05, n), np.r_[np.zeros(50), np.full(n - 50, -0.8)]
    u = np.empty(n)
    for k in range(n):
        dmc.feed_forward(float(d[k]))
        u[k] = dmc.step(float(y[k]), 0.0)
    sys = dmc_state_space(dmc, DT)
    ref = control.forced_response(sys, T=np.arange(n) * DT, U=np.vstack([y, d])).outputs
    np.testing.assert_allclose(np.ravel(ref), u, rtol=0, atol=1e-9 * max(1, np.abs(u).max()))


# --------------------------------------------------------------------------- 4. cascade_margins


@pytest.fixture(scope="module")
def margins() -> dict[str, tuple[admc.Cascade, object]]:
    cases = {
        "default": admc.dmc_loop(),
        "r1e8": admc.dmc_loop(r=1e8),
        "paper_pc5": admc.dmc_loop("paper", p=5, c=5),
        "paper_tuning": admc.dmc_loop("paper", p=5, c=5, alpha=0.0),
    }
    return {k: (v, cascade_margins(v, P, n_freq=200)) for k, v in cases.items()}


def test_huge_move_weight_leaves_the_pid_margins(margins) -> None:
    _, m = margins["r1e8"]
    ref = altitude_loop_margins(GAINS, P)
    assert m.sensor.phase_margin == pytest.approx(ref.phase_margin, abs=1.0)
    assert m.sensor.gain_margin_db == pytest.approx(ref.gain_margin_db, abs=0.5)
    assert m.sensor.lower_gain_margin_db == pytest.approx(ref.lower_gain_margin_db, abs=0.5)
    assert m.sensor.crossover_frequency == pytest.approx(ref.crossover_frequency, rel=0.01)


def test_huge_move_weight_slow_pole_is_at_one_to_rounding(margins) -> None:
    """With r = 1e8 the DMC barely moves: the slowest closed-loop pole is 1 + H_du(1) T(1)
    with T(1) = 1, H_du(1) the sum of the DMC's Δu impulse response (measured: ~ -5e-8).
    cascade_margins' eigenvalues cannot resolve that from 1 (it reports 1 ± 1e-8 depending on
    the BLAS threads), so only agreement to 1e-6 is asserted."""
    cascade, m = margins["r1e8"]
    ctl = unconstrained_twin(cascade.outer)
    ctl.reset(y=0.0, u=0.0)
    k_i = [ctl.step(1.0 if k == 0 else 0.0, 0.0) for k in range(2000)][-1]
    assert -1e-6 < k_i < 0  # negative feedback, tiny: the pole is just inside the unit circle
    assert m.spectral_radius == pytest.approx(1.0 + k_i, abs=1e-6)


def test_default_dmc_loop_margins(margins) -> None:
    cascade, m = margins["default"]
    assert m.outer.phase_margin >= 45.0
    assert m.outer.gain_margin_db >= 6.0
    assert m.stable and m.spectral_radius < 1.0
    # independently: the loop's frequency response from the DMC's measured impulse response
    fr = loop_frequency_responses(cascade.outer)
    for brk in ("outer", "sensor"):
        gm, pm = grid_margins(fr[brk], fr["w"])
        got = getattr(m, brk)
        assert got.gain_margin_db == pytest.approx(gm, abs=0.1), brk
        assert got.phase_margin == pytest.approx(pm, abs=0.5), brk


def test_paper_model_with_paper_horizons_has_less_than_6_db(margins) -> None:
    """The paper's ARX on our loop with the paper's p = c = 5 (our α = 0.9): outer gain
    margin below 6 dB (≈5.4 dB), confirmed on the independently computed loop."""
    cascade, m = margins["paper_pc5"]
    assert m.outer.gain_margin_db < 6.0
    fr = loop_frequency_responses(cascade.outer)
    gm, pm = grid_margins(fr["outer"], fr["w"])
    assert gm < 6.0
    assert m.outer.gain_margin_db == pytest.approx(gm, abs=0.1)
    assert m.outer.phase_margin == pytest.approx(pm, abs=0.5)


@pytest.mark.parametrize("case", ["default", "paper_pc5", "paper_tuning"])
def test_spectral_radius_agrees_with_closed_loop_simulation(margins, case: str) -> None:
    """The linear cascade simulated sample by sample (real DMC, hand PID, ZOH plant) from a
    1 cm offset: its envelope grows or decays per sample by the reported spectral radius."""
    cascade, m = margins[case]
    rho = m.spectral_radius
    n = 1600 if rho < 1 else 600
    h = closed_loop_run(cascade.outer, n)
    if rho < 1:
        assert np.abs(h[-200:]).max() < 1e-3 * 0.01  # it has died out
    else:
        assert np.abs(h[-100:]).max() > 1e3 * 0.01  # it has grown
    # envelope rate between two windows, both long against the slowest oscillation
    k1, k2, win = n // 2 - 200, n - 200, 200
    e1, e2 = np.abs(h[k1 : k1 + win]).max(), np.abs(h[k2 : k2 + win]).max()
    rate = (e2 / e1) ** (1.0 / (k2 - k1))
    assert rate == pytest.approx(rho, abs=2e-3)


def test_paper_tuning_is_unstable_on_our_loop(margins) -> None:
    _, m = margins["paper_tuning"]
    assert not m.stable and m.spectral_radius > 1.0
