"""Adaptive DMC: pole distance, the supervisor's switching rule, RLS inside the loop, rejection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

import admc
from admc.adaptive import (
    DISTURBANCE,
    NOMINAL,
    AdaptiveDMC,
    Supervisor,
    SupervisorConfig,
    pole_distance,
)
from tests.test_controller import ARXPlant

NOM = np.array([0.9, 0.8])
FAR = np.array([0.9, 0.6])  # distance 0.2


def test_pole_distance_by_hand() -> None:
    assert pole_distance([0.5, 0.9], [0.9, 0.5]) == 0.0
    assert pole_distance([0.5, 0.9], [0.5, 0.8]) == pytest.approx(0.1)
    assert pole_distance([0.5 + 0.1j, 0.5 - 0.1j], [0.5, 0.5]) == pytest.approx(0.1)
    # Hausdorff: both poles near 0.9 vs a set with one far pole
    assert pole_distance([0.9, 0.9], [0.9, 0.3]) == pytest.approx(0.6)


def _run(sup: Supervisor, seq: list[np.ndarray]) -> list[str]:
    return [sup.update(p) for p in seq]


def test_supervisor_switches_after_confirm_and_back() -> None:
    cfg = SupervisorConfig(on_threshold=0.1, off_threshold=0.05, confirm=5, dwell=20, warmup=0)
    sup = Supervisor(NOM, cfg)
    modes = _run(sup, [NOM] * 50 + [FAR] * 50 + [NOM] * 50)
    # the 5th consecutive far sample (index 54) switches; the 5th near one after it (104) back
    assert modes[53] == NOMINAL and modes[54] == DISTURBANCE
    assert modes[103] == DISTURBANCE and modes[104] == NOMINAL
    assert sup.switches == [(54, DISTURBANCE), (104, NOMINAL)]


def test_supervisor_does_not_chatter() -> None:
    cfg = SupervisorConfig(on_threshold=0.1, off_threshold=0.05, confirm=3, dwell=30, warmup=0)
    sup = Supervisor(NOM, cfg)
    # alternating every sample never confirms
    _run(sup, [NOM, FAR] * 100)
    assert sup.switches == []
    # inside the hysteresis band (0.05 < d < 0.1) nothing happens in either mode
    band = np.array([0.9, 0.72])  # d = 0.08
    _run(sup, [FAR] * 10 + [band] * 200)
    assert [m for _, m in sup.switches] == [DISTURBANCE]
    # dwell: each switch waits until 30 samples in the current mode (the first one included)
    sup2 = Supervisor(NOM, cfg)
    _run(sup2, [FAR] * 35 + [NOM] * 40)
    assert sup2.switches == [(29, DISTURBANCE), (59, NOMINAL)]


def test_supervisor_ignores_warmup_and_invalid_estimates() -> None:
    sup = Supervisor(NOM, SupervisorConfig(confirm=1, dwell=0, warmup=10))
    _run(sup, [FAR] * 10 + [None] * 10)  # type: ignore[list-item]
    assert sup.mode == NOMINAL


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"on_threshold": 0.0}, "on_threshold"),
        ({"off_threshold": 0.2, "on_threshold": 0.1}, "off_threshold"),
        ({"confirm": 0}, "confirm"),
        ({"dwell": -1}, "dwell"),
        ({"warmup": 1.5}, "warmup"),
    ],
)
def test_bad_supervisor_config(kwargs: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}"):
        SupervisorConfig(**kwargs)


def _loop(ctl: AdaptiveDMC, plant: ARXPlant, n: int, sp) -> None:
    for k in range(n):
        u = ctl.step(plant.output(), sp(k))
        plant.apply(u)


def test_rls_inside_equals_standalone_rls_on_the_logged_data() -> None:
    """The estimator in the loop sees phi(k) = [-y(k-1), -y(k-2), u(k-1)] of the deviation data."""
    nominal = admc.ARXModel.paper()
    ctl = AdaptiveDMC(nominal, p=10, c=3, r=0.1, solver="daqp", adapt=False, min_excitation=0.0)
    plant = ARXPlant([-1.8, 0.81], [0.005])
    ys, us = [], []
    for k in range(300):
        y = plant.output()
        u = ctl.step(y, 1.0 if (k // 50) % 2 else 0.0)
        ys.append(y)
        us.append(u)
        plant.apply(u)
    ref = admc.RLS(3, theta0=[1.0, 1.0, 0.0])
    y = np.array(ys) - ys[0]
    u = np.array(us)
    for k in range(len(y)):
        phi = [
            -(y[k - 1] if k >= 1 else 0.0),
            -(y[k - 2] if k >= 2 else 0.0),
            u[k - 1] if k >= 1 else 0.0,
        ]
        ref.update(phi, y[k])
    np.testing.assert_allclose(ctl.rls.theta, ref.theta, rtol=1e-12, atol=1e-12)
    # with noise-free data from an ARX(2,1) plant the estimate converges to the plant
    np.testing.assert_allclose(ctl.rls.theta, [-1.8, 0.81, 0.005], rtol=0, atol=1e-6)


def test_rls_gate_skips_exactly_the_samples_whose_regressor_did_not_move() -> None:
    """With the excitation gate the in-loop estimate equals a standalone RLS updated only on
    the samples where some entry of phi moved by more than the threshold (rule applied here)."""
    nominal = admc.ARXModel.paper()
    gate = 1e-3
    ctl = AdaptiveDMC(nominal, p=10, c=3, r=0.1, solver="daqp", adapt=False, min_excitation=gate)
    plant = ARXPlant([-1.8, 0.81], [0.005])
    ys, us = [], []
    for k in range(400):
        y = plant.output()
        u = ctl.step(y, 1.0 if (k // 100) % 2 else 0.0)
        ys.append(y)
        us.append(u)
        plant.apply(u)
    ref = admc.RLS(3, theta0=[1.0, 1.0, 0.0])
    y = np.array(ys) - ys[0]
    u = np.array(us)
    prev, skipped = None, 0
    for k in range(len(y)):
        phi = np.array(
            [
                -(y[k - 1] if k >= 1 else 0.0),
                -(y[k - 2] if k >= 2 else 0.0),
                u[k - 1] if k >= 1 else 0.0,
            ]
        )
        if prev is None or np.max(np.abs(phi - prev)) > gate:
            ref.update(phi, y[k])
        else:
            skipped += 1
        prev = phi
    assert skipped > 50 and ctl.n_unexcited == skipped  # the settled stretches are skipped
    np.testing.assert_allclose(ctl.rls.theta, ref.theta, rtol=1e-12, atol=1e-12)


def test_disturbance_mode_uses_the_estimated_step_response() -> None:
    """Plant far from the nominal model: the supervisor switches and the DMC's step response is
    the estimate's, checked against lfilter of the estimated coefficients."""
    nominal = admc.ARXModel.paper()
    cfg = SupervisorConfig(on_threshold=0.05, off_threshold=0.02, confirm=3, dwell=10, warmup=30)
    ctl = AdaptiveDMC(
        nominal, p=10, c=3, r=0.1, solver="daqp", supervisor=cfg, refresh=1, gain_bound=math.inf
    )
    plant = ARXPlant([-1.6, 0.64], [0.02])  # poles 0.8, 0.8; DC gain 0.5 (no gain bound here)
    _loop(ctl, plant, 400, lambda k: 1.0 if (k // 50) % 2 else 0.0)
    assert ctl.mode == DISTURBANCE
    theta = ctl.rls.theta
    n = ctl.dmc.step_response_.size
    expect = lfilter([0.0, theta[2]], [1.0, theta[0], theta[1]], np.ones(n + 1))[1:]
    np.testing.assert_allclose(ctl.dmc.step_response_, expect, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(theta, [-1.6, 0.64, 0.02], rtol=0, atol=1e-6)


def test_unstable_estimates_are_rejected_and_model_kept() -> None:
    nominal = admc.ARXModel.paper()
    ctl = AdaptiveDMC(
        nominal,
        p=10,
        c=3,
        r=0.1,
        solver="daqp",
        supervisor=SupervisorConfig(confirm=1, dwell=0, warmup=0),
    )
    before = ctl.dmc.step_response_.copy()
    assert ctl._valid_poles(np.array([-2.5, 1.5, 0.1])) is None  # poles 1.5 and 1.0
    assert ctl._valid_poles(np.array([np.nan, 0.0, 0.1])) is None
    assert ctl._valid_poles(np.array([-1.8, 0.81, -0.01])) is None  # negative DC gain
    np.testing.assert_array_equal(ctl.dmc.step_response_, before)


def test_noisy_closed_loop_has_no_nan() -> None:
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import admc_loop
    from admc.sim.scenarios import SCENARIOS
    from admc.sim.simulate import simulate

    tr = simulate(Quadrotor(), admc_loop(solver="daqp", variant="rls"), SCENARIOS["noise"], seed=3)
    for name in ("altitude", "command", "thrust", "compute_time"):
        assert np.isfinite(getattr(tr, name)).all(), name
    assert np.isfinite(tr.extra["theta"]).all()
    assert np.isfinite(tr.extra["trace_P"]).all()
    assert (tr.extra["trace_P"] > 0).all()
    assert set(tr.extra["mode"]) <= {NOMINAL, DISTURBANCE}
    assert not any(math.isnan(v) for v in tr.extra["pole_distance"])


def test_paper_scheme_switches_to_its_fixed_model_after_the_force_starts() -> None:
    """The paper's scheme as written (variant "paper"): on every one of 4 dither seeds the
    supervisor stays nominal before the 1 N force starts at 2 s, then switches to the one fixed
    disturbance model, whose step response (checked against lfilter of its coefficients) the
    DMC then uses. It does not come back after the force ends (docs/adaptive.md)."""
    from admc.models.quadrotor import Quadrotor
    from admc.sim.loops import admc_loop, paper_disturbance_model
    from admc.sim.scenarios import SCENARIOS
    from admc.sim.simulate import simulate

    model = paper_disturbance_model(0.025)
    for seed in range(4):
        ctl = admc_loop(solver="daqp", variant="paper", dither_seed=seed)
        tr = simulate(Quadrotor(), ctl, SCENARIOS["disturbance"], seed=1)
        switches = [(k * tr.dt, mode) for k, mode in ctl.outer.switch_times]
        assert switches and switches[0][1] == DISTURBANCE and switches[0][0] > 2.0
        modes = tr.extra["mode"]
        assert all(m == NOMINAL for m in modes[: int(2.0 / tr.dt)])
        assert modes[int(8.0 / tr.dt)] == DISTURBANCE
        n = ctl.outer.dmc.step_response_.size
        expect = lfilter([0.0, *model.b], [1.0, *model.a], np.ones(n + 1))[1:]
        np.testing.assert_allclose(ctl.outer.dmc.step_response_, expect, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    "a", [[-1.811, 0.8147], [-1.9214, 0.9264], [0.5, 0.9], [-0.3], [0.1, -0.2, 0.05], []]
)
def test_polynomial_roots_match_numpy(a: list[float]) -> None:
    from admc.adaptive import polynomial_roots

    got = np.sort_complex(polynomial_roots(a))
    ref = np.sort_complex(np.roots(np.r_[1.0, a]).astype(complex)) if a else np.zeros(0)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_dither_stays_inside_the_limits_and_does_not_accumulate() -> None:
    cons = admc.Constraints(u_min=-1.0, u_max=1.0, du_min=-0.05, du_max=0.05)
    ctl = AdaptiveDMC(
        admc.ARXModel.paper(),
        p=10,
        c=3,
        r=1e6,
        constraints=cons,
        solver="daqp",
        dither=0.02,
        dither_hold=1,
    )
    out, prev = [], 0.0
    for _ in range(300):
        u = ctl.step(0.0, 0.0)  # nothing to do: the output is the dither alone
        ctl.record_applied(u)  # the actuator did exactly that
        out.append(u)
        assert -1.0 <= u <= 1.0 and abs(u - prev) <= 0.05 + 1e-12
        prev = u
    # no stacking through record_applied; the DMC now predicts the dither's effect (a known
    # input) and, at r = 1e6, answers it with moves below 1e-6
    assert max(abs(v) for v in out) <= 0.02 + 1e-6
    assert len({round(v, 5) for v in out}) == 2  # ±0.02


@settings(max_examples=30, deadline=None)
@given(
    ys=st.lists(
        st.one_of(st.floats(-10, 10), st.sampled_from([math.nan, math.inf, -math.inf, 1e308])),
        min_size=1,
        max_size=120,
    ),
    dither=st.sampled_from([0.0, 0.02]),
)
def test_adaptive_step_never_raises(ys: list[float], dither: float) -> None:
    """RLS, supervisor and model swaps on wild data: finite inputs inside the limits, no raise."""
    cons = admc.Constraints(u_min=-2.0, u_max=2.0, du_min=-0.1, du_max=0.1)
    cfg = SupervisorConfig(confirm=1, dwell=0, warmup=0)
    ctl = AdaptiveDMC(
        admc.ARXModel.paper(),
        p=8,
        c=3,
        r=0.01,
        constraints=cons,
        solver="daqp",
        supervisor=cfg,
        refresh=1,
        dither=dither,
    )
    prev = 0.0
    for k, y in enumerate(ys):
        u = ctl.step(y, 1.0 if k % 20 < 10 else -1.0)
        assert math.isfinite(u) and -2.0 <= u <= 2.0 and abs(u - prev) <= 0.1 + 1e-9
        prev = u
    assert np.isfinite(ctl.rls.theta).all()


def test_dither_is_in_the_prediction() -> None:
    """The plant gets the DMC's command plus the dither; the DMC's free response must be the
    model's response to exactly that input, rebuilt here by an explicit sum over the input
    changes (moves and dither changes alike) through the nominal step response."""
    nominal = admc.ARXModel.paper()
    ctl = AdaptiveDMC(
        nominal, p=10, c=3, r=0.1, solver="daqp", adapt=False, dither=0.02, dither_hold=3
    )
    s = ctl.dmc.step_response_
    m = ctl.dmc.free_response.size
    s_ext = np.r_[s, np.full(m - s.size, s[-1])]
    y0 = 0.3
    applied = []
    for k in range(40):
        applied.append(ctl.step(y0, 1.0 if k >= 5 else 0.0))  # the plant output held at y0
    du = np.diff(np.r_[0.0, applied])  # every input change the plant saw, dither included
    n = len(du)
    expect = np.full(m, y0)
    for i in range(m):
        for age in range(n):  # du[n-1-age] was applied `age` samples before the last one
            expect[i] += s_ext[min(i + age, m - 1)] * du[n - 1 - age]
    np.testing.assert_allclose(ctl.dmc.free_response, expect, rtol=0, atol=1e-12)
    assert np.count_nonzero(np.abs(np.diff(applied)) > 1e-3) > 5  # the dither did act


def test_rls_supervisor_warmup_counts_towards_neither_confirm_nor_dwell() -> None:
    """Poles far from the reference from the first sample: with warm-up 10, confirm 3 and
    dwell 5, the first switch happens at sample 10 + max(3, 5) = 15 (1-based), not earlier."""
    from admc.adaptive import Supervisor

    cfg = SupervisorConfig(on_threshold=0.05, off_threshold=0.02, confirm=3, dwell=5, warmup=10)
    sup = Supervisor(np.array([0.9, 0.8]), cfg)
    far = np.array([0.5, 0.4])
    modes = [sup.update(far) for _ in range(20)]
    assert modes[:14] == [NOMINAL] * 14
    assert modes[14] == DISTURBANCE
    assert sup.switches == [(14, DISTURBANCE)]
