"""The physical adaptation: the effective-mass RLS against the exact weighted least squares of
signals low-passed here with scipy, the CUSUM supervisor against sequences worked by hand and a
recursion written from its docstring, the PID's gain scale and feed-forward against PIDs built
with those gains, and the physical ADMC in closed loop against the scenarios' own mass and
efficiency (known by construction).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from admc import (
    SCENARIOS,
    ProblemError,
    Quadrotor,
    QuadrotorParams,
    admc_loop,
    dmc_loop,
    simulate,
)
from admc.adaptive.change_supervisor import ChangeSupervisor, ChangeSupervisorConfig
from admc.adaptive.modes import DISTURBANCE, NOMINAL
from admc.adaptive.physical import FULL_FORCE_RATE, QUIET_SIGMA
from admc.estimation.effective_mass import EffectiveMassEstimator
from admc.exceptions import InputTypeError
from admc.models.pid import PID, PIDGains, tune_altitude_pid

P = QuadrotorParams()
DT = 0.025
G = P.gravity
M0 = P.mass


# --------------------------------------------------------------------------- effective mass


@pytest.mark.parametrize("ratio", [1.3, 1.0 / 0.75])
def test_effective_mass_converges_on_a_static_balance(ratio: float) -> None:
    """Constant thrust M g at zero rate: the only M that explains it is M."""
    est = EffectiveMassEstimator(M0, DT, g=G)
    M = ratio * M0
    for _ in range(600):
        est.update(M * G, 0.0)
    # the prior's weight λ^n / (λ^n + g² Σ λ^i) is below 1e-9 after 600 samples at λ = 0.98
    np.testing.assert_allclose(est.mass, M, rtol=1e-9, atol=0)
    assert est.trusted


def _lowpass(x: np.ndarray, beta: float, x0: float) -> np.ndarray:
    """x̄_k = (1 - β) x̄_{k-1} + β x_k from x̄_{-1} = x0 (scipy lfilter with its state)."""
    return lfilter([beta], [1.0, -(1.0 - beta)], x, zi=[(1.0 - beta) * x0])[0]


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    lam=st.sampled_from([0.9, 0.98, 1.0]),
    smoothing=st.sampled_from([0.0, 0.1, 0.25]),
    n=st.integers(5, 150),
)
def test_effective_mass_is_the_weighted_least_squares_of_the_smoothed_signals(
    seed, lam, smoothing, n
) -> None:
    """θ̂_n = (λ^n θ0/ρ + Σ λ^{n-i} φ_i y_i) / (λ^n/ρ + Σ λ^{n-i} φ_i²) with ρ = 1 (the
    estimator's prior), y = ū, φ = ā + g, ū and ā the thrust and the differenced rate through
    the low-pass β = dt/(dt + smoothing), both computed here."""
    rng = np.random.default_rng(seed)
    thrust = M0 * G + rng.normal(0.0, 1.0, n + 1)
    rate = np.cumsum(rng.normal(0.0, 0.05, n + 1))
    est = EffectiveMassEstimator(M0, DT, g=G, lam=lam, smoothing=smoothing)
    for u, v in zip(thrust, rate, strict=True):
        est.update(u, v)
    beta = DT / (DT + smoothing)
    accel = np.diff(rate) / DT
    y = _lowpass(thrust[1:], beta, thrust[0])  # ū starts at the first thrust
    phi = _lowpass(accel, beta, 0.0) + G  # ā starts at 0
    w = lam ** np.arange(n - 1, -1, -1.0)
    num = lam**n * M0 + np.sum(w * phi * y)
    den = lam**n + np.sum(w * phi * phi)
    np.testing.assert_allclose(est.mass, num / den, rtol=1e-10, atol=0)
    assert est.n == n


def test_effective_mass_trusted_only_after_warmup_and_within_bounds() -> None:
    est = EffectiveMassEstimator(M0, DT, g=G, warmup=40)
    est.update(1.2 * M0 * G, 0.0)  # the first sample only initialises the low-passes
    for k in range(1, 40):
        est.update(1.2 * M0 * G, 0.0)
        assert est.n == k
        assert not est.trusted
    est.update(1.2 * M0 * G, 0.0)
    assert est.n == 40 and est.trusted
    for ratio in (0.4, 3.5):  # outside the default bounds (0.5, 3) on M/m0
        est = EffectiveMassEstimator(M0, DT, g=G)
        for _ in range(400):
            est.update(ratio * M0 * G, 0.0)
        np.testing.assert_allclose(est.mass, ratio * M0, rtol=1e-6)
        assert not est.trusted
    est.reset()
    assert est.mass == M0 and est.n == 0 and not est.trusted


def test_effective_mass_skips_non_finite_samples() -> None:
    est = EffectiveMassEstimator(M0, DT, g=G)
    ref = EffectiveMassEstimator(M0, DT, g=G)
    for k in range(60):
        est.update(1.1 * M0 * G, 0.0)
        ref.update(1.1 * M0 * G, 0.0)
        if k % 7 == 3:
            est.update(math.nan, 0.0)
            est.update(1.0, math.inf)
            est.update(1e300, 0.0)
    assert est.mass == ref.mass and est.n == ref.n


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("nominal_mass", {"nominal_mass": 0.0}),
        ("nominal_mass", {"nominal_mass": math.nan}),
        ("dt", {"dt": -0.01}),
        ("g", {"g": math.inf}),
        ("smoothing", {"smoothing": -1.0}),
        ("bounds", {"bounds": (1.2, 3.0)}),
        ("bounds", {"bounds": (0.5, 0.9)}),
        ("lam", {"lam": 1.5}),
    ],
)
def test_effective_mass_bad_input_names_the_field(field: str, kwargs: dict) -> None:
    args = {"nominal_mass": M0, "dt": DT} | kwargs
    with pytest.raises(ProblemError, match=field):
        EffectiveMassEstimator(**args)


# --------------------------------------------------------------------------- CUSUM supervisor


def test_cusum_worked_by_hand() -> None:
    """Defaults κ = 0.5, h = 10, hold 40, warm-up 20. z = 0 for samples 0..29, 2.0 for
    30..39, then 0. g+ = 1.5, 3.0, ..., 10.5 at sample 36 (the 7th of the 2.0s): the alarm;
    samples 37..39 raise g+ to 4.5 (no alarm), after which it decays to 0. The hold counts down
    over the 40 samples 37..76: nominal again at 76."""
    sup = ChangeSupervisor()
    z = np.zeros(120)
    z[30:40] = 2.0
    modes = []
    stats = []
    for v in z:
        modes.append(sup.update(float(v)))
        stats.append(sup.g_pos)
    assert sup.switches == [(36, DISTURBANCE), (76, NOMINAL)]
    assert modes == [NOMINAL] * 36 + [DISTURBANCE] * 40 + [NOMINAL] * 44
    np.testing.assert_allclose(stats[30:37], [1.5, 3.0, 4.5, 6.0, 7.5, 9.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(stats[37:40], [1.5, 3.0, 4.5], atol=1e-15)
    np.testing.assert_allclose(stats[40:50], [4.0, 3.5, 3.0, 2.5, 2.0, 1.5, 1.0, 0.5, 0, 0])
    assert sup.g_neg == 0.0


def test_cusum_negative_side_warmup_and_non_finite() -> None:
    """The same by hand on the negative side; a large z inside the warm-up and NaNs are not
    accumulated (but the warm-up counts samples, NaN ones too)."""
    sup = ChangeSupervisor(ChangeSupervisorConfig(warmup=5, hold=3))
    seq = [50.0] * 5 + [math.nan, -3.0, -3.0, math.inf, -3.0, -3.0, -3.0, 0.0, 0.0, 0.0, 0.0]
    modes = [sup.update(v) for v in seq]
    # g- = 2.5, 5.0, (inf skipped), 7.5, 10.0, 12.5 > 10 at index 11
    assert sup.switches == [(11, DISTURBANCE), (14, NOMINAL)]
    assert modes[:11] == [NOMINAL] * 11
    assert modes[11:14] == [DISTURBANCE] * 3
    assert modes[14:] == [NOMINAL] * 2


def _reference_cusum(z, drift, threshold, hold, warmup):
    """The rule of the module docstring, written out: modes and alarm indices."""
    gp = gn = 0.0
    mode, left, modes, alarms = NOMINAL, 0, [], []
    for k, v in enumerate(z):
        if k < warmup or not math.isfinite(v):
            modes.append(mode)
            continue
        gp, gn = max(0.0, gp + v - drift), max(0.0, gn - v - drift)
        if gp > threshold or gn > threshold:
            gp = gn = 0.0
            alarms.append(k)
            mode, left = DISTURBANCE, hold
        elif left:
            left -= 1
            if left == 0:
                mode = NOMINAL
        modes.append(mode)
    return modes, alarms


@settings(max_examples=60, deadline=None)
@given(
    z=st.lists(st.floats(-6.0, 6.0), min_size=1, max_size=300),
    drift=st.floats(0.0, 2.0),
    threshold=st.floats(0.5, 20.0),
    hold=st.integers(1, 50),
    warmup=st.integers(0, 30),
)
def test_cusum_matches_the_written_out_rule(z, drift, threshold, hold, warmup) -> None:
    sup = ChangeSupervisor(ChangeSupervisorConfig(drift, threshold, hold, warmup))
    modes = [sup.update(v) for v in z]
    ref_modes, alarms = _reference_cusum(z, drift, threshold, hold, warmup)
    assert modes == ref_modes
    entered = [k for k, m in sup.switches if m == DISTURBANCE]
    # a switch into disturbance at each alarm that found the supervisor nominal
    expected = [k for k in alarms if k == 0 or ref_modes[k - 1] == NOMINAL]
    assert entered == expected


def test_cusum_false_alarm_rate_on_white_noise() -> None:
    """White N(0, 1) innovations, 10 seeds × 20,000 samples: the docstring's mean time between
    false alarms above 10⁴ samples allows at most 20 alarms in 2·10⁵ samples (Siegmund's
    approximation gives an ARL of ~7·10⁴ for the two-sided rule: ~3 expected). With hold = 1
    every alarm is a switch (a second alarm would need one z above h + κ)."""
    alarms = 0
    for seed in range(10):
        sup = ChangeSupervisor(ChangeSupervisorConfig(hold=1))
        z = np.random.default_rng(seed).standard_normal(20_000)
        for v in z.tolist():
            sup.update(v)
        alarms += sum(1 for _, m in sup.switches if m == DISTURBANCE)
    assert alarms <= 20


@pytest.mark.parametrize(
    ("field", "kwargs"),
    [
        ("drift", {"drift": -0.1}),
        ("drift", {"drift": math.nan}),
        ("threshold", {"threshold": 0.0}),
        ("threshold", {"threshold": math.inf}),
        ("hold", {"hold": 0}),
        ("hold", {"hold": 2.5}),
        ("warmup", {"warmup": -1}),
    ],
)
def test_supervisor_config_names_the_field(field: str, kwargs: dict) -> None:
    with pytest.raises(ProblemError, match=field):
        ChangeSupervisorConfig(**kwargs)


def test_supervisor_rejects_a_foreign_config() -> None:
    with pytest.raises(ProblemError, match="supervisor"):
        ChangeSupervisor({"drift": 0.5})  # type: ignore[arg-type]


# --------------------------------------------------------------------------- PID


def _inputs(seed: int, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = 1.0 + np.cumsum(rng.normal(0.0, 0.05, n))
    r = 1.0 + 4.0 * (rng.random(n) > 0.5)  # 4 m set-point jumps: the clamp is reached
    return y, r


@settings(max_examples=40, deadline=None)
@given(scale=st.floats(0.2, 4.0), seed=st.integers(0, 1000))
def test_gain_scale_equals_scaled_gains(scale: float, seed: int) -> None:
    g = tune_altitude_pid(P, DT)
    scaled = PIDGains(
        kp=g.kp * scale,
        ki=g.ki * scale,
        kd=g.kd * scale,
        tf=g.tf,
        u_min=g.u_min,
        u_max=g.u_max,
        dt=g.dt,
        u_offset=g.u_offset,
    )
    a, b = PID(g), PID(scaled)
    a.set_gain_scale(scale)
    y, r = _inputs(seed)
    out_a = [a.step(yk, rk) for yk, rk in zip(y, r, strict=True)]
    out_b = [b.step(yk, rk) for yk, rk in zip(y, r, strict=True)]
    np.testing.assert_allclose(out_a, out_b, rtol=1e-12, atol=1e-12)
    assert any(u in (g.u_min, g.u_max) for u in out_b)  # the clamp and anti-windup exercised


def test_gain_scale_mid_run_is_bumpless() -> None:
    """After the switch the next output is, by the module docstring's formulas, u_0 +
    s k_p (r - y) + I + (a_d D - s k_d/(T_f + dt) Δy): the integral and the filtered derivative
    carry over unscaled."""
    g = tune_altitude_pid(P, DT)
    pid = PID(g)
    y, _ = _inputs(3, 50)
    for yk in y[:-1]:
        pid.step(yk, 1.0)
    integral, deriv, y_prev = pid.integral, pid.derivative, y[-2]
    s = 1.7
    pid.set_gain_scale(s)
    u = pid.step(y[-1], 1.0)
    a_d = g.tf / (g.tf + g.dt)
    d_new = a_d * deriv - s * g.kd / (g.tf + g.dt) * (y[-1] - y_prev)
    v = g.u_offset + s * g.kp * (1.0 - y[-1]) + integral + d_new
    np.testing.assert_allclose(u, min(max(v, g.u_min), g.u_max), rtol=1e-13, atol=1e-13)
    for bad in (0.0, -1.0, math.nan, math.inf):
        pid.set_gain_scale(bad)
        assert pid.gain_scale == s


@pytest.mark.parametrize("u0", [4.0, 6.3, 0.0])
def test_feed_forward_equals_the_offset(u0: float) -> None:
    g = tune_altitude_pid(P, DT)
    a = PID(g)
    b = PID(
        PIDGains(
            kp=g.kp, ki=g.ki, kd=g.kd, tf=g.tf, u_min=g.u_min, u_max=g.u_max, dt=g.dt, u_offset=u0
        )
    )
    a.set_feed_forward(u0)
    y, r = _inputs(11)
    np.testing.assert_allclose(
        [a.step(yk, rk) for yk, rk in zip(y, r, strict=True)],
        [b.step(yk, rk) for yk, rk in zip(y, r, strict=True)],
        rtol=1e-12,
        atol=1e-12,
    )
    a.set_feed_forward(math.nan)
    assert a.offset == u0
    a.reset()
    assert a.offset == g.u_offset


def test_integrate_false_holds_the_integral() -> None:
    g = tune_altitude_pid(P, DT)
    pid = PID(g)
    y, r = _inputs(5, 60)
    for yk, rk in zip(y[:30], r[:30], strict=True):
        pid.step(yk, rk)
    held = pid.integral
    assert held != 0.0
    pid.integrate = False
    outs = []
    for yk, rk in zip(y[30:], r[30:], strict=True):
        outs.append(pid.step(yk, rk))
        pid.record_applied(outs[-1] - 0.3)  # the anti-windup correction is held too
        assert pid.integral == held
    assert len(set(outs)) > 1  # P and D still act
    pid.integrate = True
    pid.step(0.0, 1.0)
    assert pid.integral != held


# --------------------------------------------------------------------------- closed loop

#: The true effective mass M = m/η of the plant-change scenarios, from the scenario's fields.
TRUE_MASS = {
    "payload50": SCENARIOS["payload50"].mass_change,
    "thrust_loss": M0 / SCENARIOS["thrust_loss"].thrust_efficiency,  # type: ignore[operator]
    "payload80": SCENARIOS["payload80"].mass_change,
    "thrust_loss40": M0 / SCENARIOS["thrust_loss40"].thrust_efficiency,  # type: ignore[operator]
}


@pytest.mark.parametrize("noise", [0.0, 0.02])
@pytest.mark.parametrize(
    ("name", "sigma_y"),
    [
        ("payload50", 0.005),  # the full adaptation follows every change past 3 %
        ("thrust_loss", 0.005),
        ("payload80", 0.02),  # the quiet one those past 50 %
        ("thrust_loss40", 0.02),
    ],
)
def test_physical_model_mass_converges_to_the_true_effective_mass(
    name: str, noise: float, sigma_y: float
) -> None:
    assert TRUE_MASS["payload50"] == pytest.approx(0.55 * 1.5)
    assert TRUE_MASS["thrust_loss"] == pytest.approx(0.55 / 0.75)
    cascade = admc_loop(variant="physical", sigma_y=sigma_y)
    assert cascade.adaptation.quiet(sigma_y) == (sigma_y > QUIET_SIGMA)
    simulate(Quadrotor(), cascade, SCENARIOS[name].with_(noise_std=noise), seed=4)
    np.testing.assert_allclose(cascade.adaptation.model_mass, TRUE_MASS[name], rtol=0.05)
    assert cascade.adaptation.n_refresh >= 1


@pytest.mark.parametrize("name", ["payload80", "thrust_loss40"])
def test_physical_no_sustained_oscillation(name: str) -> None:
    """Std of the true altitude over the last 8 s (of 16 s, the change at 2 s) below
    3 σ_y + 1 cm: noise free (one run: the seed only draws the noise), and 4 seeds at each of
    1 and 2 cm."""
    runs = [(0.0, 0)] + [(s, seed) for s in (0.01, 0.02) for seed in range(4)]
    for noise, seed in runs:
        trace = simulate(
            Quadrotor(),
            admc_loop(variant="physical"),
            SCENARIOS[name].with_(noise_std=noise, t_end=16.0),
            seed=seed,
        )
        last = trace.altitude[trace.t >= trace.t[-1] - 8.0]
        assert np.isfinite(trace.altitude).all()
        assert last.std() < 3 * noise + 0.01, (noise, seed, last.std())


# --------------------------------------------------------------------------- noise schedule


@pytest.mark.parametrize("filter_pid", [True, False])
def test_quiet_adaptation_flies_as_the_filtered_dmc_while_the_mass_holds(filter_pid: bool) -> None:
    """Above QUIET_SIGMA a 1 N force (no mass change) leaves the model at m0, so the quiet
    ADMC must apply exactly the thrust of the filtered DMC built by dmc_loop (another code
    path: no adaptation object at all), sample for sample; ``filter_pid`` reaches the PID
    in both (it was once dropped by admc_loop)."""
    case = SCENARIOS["disturbance"].with_(noise_std=0.02)
    admc = admc_loop(variant="physical", sigma_y=0.02, filter_pid=filter_pid)
    assert admc.adaptation.quiet(0.02)
    assert admc.filter_pid is filter_pid
    a = simulate(Quadrotor(), admc, case, seed=3)
    dmc = dmc_loop(sigma_y=0.02, alpha=0.7, filter_pid=filter_pid)
    b = simulate(Quadrotor(), dmc, case, seed=3)
    other = simulate(
        Quadrotor(), dmc_loop(sigma_y=0.02, alpha=0.7, filter_pid=not filter_pid), case, seed=3
    )
    assert np.max(np.abs(other.thrust - b.thrust)) > 1e-3  # the flag changes the loop
    assert admc.adaptation.n_refresh == 0
    assert admc.adaptation.switch_times == []
    np.testing.assert_allclose(a.thrust, b.thrust, rtol=0, atol=1e-12)


def test_full_adaptation_below_quiet_sigma_feeds_the_force_forward() -> None:
    """On a quiet sensor the force estimate reaches the thrust: after the 1 N step the PID's
    feed-forward has left the hover thrust by about the force (the filter's estimate of a
    known 1 N push down) through the faster force state; declared above QUIET_SIGMA it stays
    put (``noise="declared"``: a noise-free sensor would otherwise be measured quiet)."""
    case = SCENARIOS["disturbance"].with_(noise_std=0.0, t_end=8.0)
    full = admc_loop(variant="physical", sigma_y=0.005)
    assert full.estimator.force_rate == FULL_FORCE_RATE
    simulate(Quadrotor(), full, case, seed=0)
    assert full.inner.offset - P.hover_thrust == pytest.approx(1.0, abs=0.1)
    quiet = admc_loop(variant="physical", sigma_y=0.02, noise="declared")
    simulate(Quadrotor(), quiet, case, seed=0)
    assert quiet.inner.offset == P.hover_thrust
    never = admc_loop(variant="physical", sigma_y=0.02, quiet_sigma=None, noise="declared")
    simulate(Quadrotor(), never, case, seed=0)
    assert never.inner.offset - P.hover_thrust == pytest.approx(1.0, abs=0.1)


def test_quiet_adaptation_still_follows_a_large_mass_change() -> None:
    """Payload +80 % at 2 cm: the quiet adaptation refreshes the model and ends within 10 % of
    the scenario's mass (0.99 kg by construction)."""
    cascade = admc_loop(variant="physical", sigma_y=0.02)
    simulate(Quadrotor(), cascade, SCENARIOS["payload80"].with_(noise_std=0.02), seed=1)
    assert cascade.adaptation.n_refresh >= 1
    assert cascade.adaptation.model_mass == pytest.approx(0.55 * 1.8, rel=0.1)


@pytest.mark.parametrize(
    ("field", "value"),
    [("quiet_sigma", -0.01), ("quiet_sigma", math.nan), ("quiet_tolerance", 0.0)],
)
def test_noise_schedule_bad_input_names_the_field(field: str, value: float) -> None:
    with pytest.raises(ProblemError, match=field):
        admc_loop(variant="physical", **{field: value})


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("bad", [0.0, math.nan, -0.01, math.inf])
def test_physical_loop_bad_sigma_y(bad: float) -> None:
    with pytest.raises(ProblemError, match="sigma_y"):
        admc_loop(variant="physical", sigma_y=bad)


def test_only_the_physical_variant_has_a_filter() -> None:
    with pytest.raises(ProblemError, match="sigma_y"):
        admc_loop(variant="force", sigma_y=0.02)


def test_physical_loop_unknown_supervisor_field() -> None:
    with pytest.raises(ProblemError, match=r"supervisor\.nope"):
        admc_loop(variant="physical", supervisor={"nope": 1})
    with pytest.raises(ProblemError, match="threshold"):
        admc_loop(variant="physical", supervisor={"threshold": -1.0})


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: admc_loop(variant="force", dither=0.02), "dither"),
        (lambda: admc_loop(variant="rls", nope=1), "nope"),
        (lambda: admc_loop(variant="paper", nope=1), "nope"),
        (lambda: admc_loop(nope=1), "nope"),
        (lambda: dmc_loop(nope=1), "nope"),
    ],
)
def test_a_keyword_the_variant_does_not_take_is_a_problem_error_naming_it(make, key) -> None:
    with pytest.raises(ProblemError, match=rf"^{key}: not a keyword of"):
        make()


def test_dmc_loop_filter_options_reach_the_filter_and_bad_ones_are_named() -> None:
    ctl = dmc_loop(sigma_y=0.02, filter={"rate_noise": 0.5, "force_rate": 0.1})
    assert (ctl.estimator.rate_noise, ctl.estimator.force_rate) == (0.5, 0.1)
    admc = admc_loop(variant="physical", sigma_y=0.02, filter={"rate_noise": 0.5})
    assert admc.estimator.rate_noise == 0.5
    with pytest.raises(ProblemError, match=r"filter: .*need sigma_y"):
        dmc_loop(filter={"rate_noise": 0.5})
    with pytest.raises(InputTypeError, match="filter"):
        dmc_loop(sigma_y=0.02, filter=[("rate_noise", 0.5)])  # type: ignore[arg-type]
    with pytest.raises(ProblemError, match="filter"):
        dmc_loop(sigma_y=0.02, filter={"no_such_option": 1.0})
    with pytest.raises(ProblemError, match="rate_noise"):
        dmc_loop(sigma_y=0.02, filter={"rate_noise": -1.0})


@pytest.mark.parametrize(
    ("name", "noise"),
    [("payload80", 0.0), ("disturbance", 0.0), ("payload80", 0.02), ("thrust_loss40", 0.01)],
)
def test_no_alpha_as_adaptation(name: str, noise: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 15 item 3: the default ADMC adapts the filter, the mass and the feed-forward,
    never eq. (16)'s α: over a plant change, with its supervisor and refreshes at work, no
    sample calls the DMC's ``set_alpha`` and α is the same 0.7 at every declared noise."""
    from admc.dmc.controller import DMC

    calls: list[float] = []
    monkeypatch.setattr(DMC, "set_alpha", lambda self, a: calls.append(a))
    alphas = {s: admc_loop(sigma_y=s).outer.alpha for s in (0.0025, 0.005, 0.01, 0.02, 0.05)}
    assert set(alphas.values()) == {0.7}
    cascade = admc_loop(sigma_y=max(noise, 0.005))
    simulate(Quadrotor(), cascade, SCENARIOS[name].with_(noise_std=noise, t_end=8.0), seed=1)
    assert cascade.adaptation.n_refresh >= 1 or name == "disturbance"
    assert calls == [] and cascade.outer.alpha == 0.7


def test_the_force_variant_does_switch_alpha(monkeypatch: pytest.MonkeyPatch) -> None:
    """The check above can fail: the retired mechanism, kept as ``variant="force"``, switches
    α to 0.7 on the disturbance it detects, through the same ``set_alpha``."""
    from admc.dmc.controller import DMC

    calls: list[float] = []
    real = DMC.set_alpha
    monkeypatch.setattr(DMC, "set_alpha", lambda self, a: (calls.append(a), real(self, a)))
    simulate(Quadrotor(), admc_loop(variant="force"), SCENARIOS["disturbance"], seed=1)
    assert 0.7 in calls
