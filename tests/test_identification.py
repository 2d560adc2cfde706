"""ARX identification (§2.2) and resampling, against known models and python-control."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc.models.identification import (
    excitation,
    fit_percent,
    identify_arx,
    identify_plant,
    run_experiment,
    select_order,
)
from admc.models.pid import altitude_closed_loop, tune_altitude_pid


@settings(max_examples=25, deadline=None)
@given(
    r=st.floats(0.2, 0.97),
    angle=st.floats(0.0, 1.2),
    b=st.lists(st.floats(-2, 2).filter(lambda v: abs(v) > 0.05), min_size=1, max_size=3),
    seed=st.integers(0, 2**16),
)
def test_identify_recovers_known_arx_exactly_from_noise_free_data(r, angle, b, seed) -> None:
    a = [-2 * r * np.cos(angle), r**2]
    true = admc.ARXModel(a, b, 0.1)
    u = np.random.default_rng(seed).normal(size=400)
    y = true.simulate(u)
    est = identify_arx(u, y, 2, len(b), 0.1)
    np.testing.assert_allclose(est.theta, true.theta, rtol=0, atol=1e-8)
    assert fit_percent(est, u, y) == pytest.approx(100.0, abs=1e-6)


def test_fit_percent_by_hand() -> None:
    m = admc.ARXModel([], [1.0], 1.0)  # y(k) = u(k-1)
    u = np.array([1.0, -1.0, 1.0, -1.0, 0.0])
    y = m.simulate(u)
    # an output off by a constant 0.5 everywhere: fit = 100 (1 - ||0.5|| / ||y - mean y||)
    y_off = y + 0.5
    expected = 100 * (1 - np.linalg.norm(np.full(5, 0.5)) / np.linalg.norm(y_off - y_off.mean()))
    assert fit_percent(m, u, y_off) == pytest.approx(expected, rel=1e-12)


def test_prbs_is_binary_and_seeded() -> None:
    u1 = excitation("prbs", 1000, amplitude=0.3, hold=10, seed=1)
    u2 = excitation("prbs", 1000, amplitude=0.3, hold=10, seed=2)
    assert set(np.unique(u1)) == {-0.3, 0.3}
    assert not np.array_equal(u1, u2)
    np.testing.assert_array_equal(u1, excitation("prbs", 1000, amplitude=0.3, hold=10, seed=1))


def test_identified_plant_is_stable_and_fits_held_out_data() -> None:
    model, fit = identify_plant(t_end=40.0, na=2, nb=1)
    assert (model.na, model.nb) == (2, 1)
    assert model.is_stable
    assert fit["fit_validation"] > 70.0
    assert 0.8 < model.dc_gain < 1.3  # the PID loop has unit DC gain; ARX(2,1) approximates it


def _saturated_from_params(exp, params: admc.QuadrotorParams) -> np.ndarray:
    """The samples the plant clipped, from the recorded thrusts and the params' limits alone."""
    limit = params.thrust_slew_rate * exp.dt
    previous = np.r_[params.mass * params.gravity, exp.thrust[:-1]]  # reset() starts at hover
    demand = exp.thrust_demand
    return (demand < 0) | (demand > params.max_thrust) | (np.abs(demand - previous) > limit)


def test_small_prbs_never_saturates_and_the_old_half_metre_one_does() -> None:
    params = admc.QuadrotorParams()
    small = run_experiment()  # the default amplitude
    big = run_experiment(amplitude=0.5)
    for exp in (small, big):
        mask = _saturated_from_params(exp, params)
        assert exp.n_saturated == int(mask.sum())
        # a second count: the plant changed the thrust the PID asked for (beyond rounding)
        clipped = np.abs(exp.thrust - exp.thrust_demand) > 1e-9
        np.testing.assert_array_equal(clipped, mask)
    assert small.n_saturated == 0
    assert big.n_saturated > 0.05 * big.u.size


def test_identify_plant_refuses_a_saturated_experiment() -> None:
    with pytest.raises(admc.ProblemError, match=r"^amplitude"):
        identify_plant(amplitude=0.5, t_end=20.0)
    _, fit = identify_plant(amplitude=0.5, t_end=20.0, na=2, nb=1, allow_saturation=True)
    assert fit["n_saturated"] > 0
    with pytest.raises(admc.ProblemError, match=r"^na, nb"):
        identify_plant(na=2)


def _loop_tf():
    params = admc.QuadrotorParams()
    return altitude_closed_loop(tune_altitude_pid(params, 0.025), params)


def test_small_amplitude_identification_recovers_the_linear_loop() -> None:
    """The unsaturated record is exact samples of the linear loop (RK4 integrates the hover
    double integrator with a held thrust exactly; the PID is linear while unclamped), so the
    selected ARX(4, 4) equals ``altitude_closed_loop`` up to float64 rounding amplified by the
    regression's conditioning (cond(Phi) ~ 3e4): 1e-8 on a unit step leaves a wide margin and
    is six orders below the ARX(2, 1)'s error."""
    import control

    model, fit = identify_plant()
    assert (fit["na"], fit["nb"], fit["n_saturated"]) == (4, 4, 0)
    tf = _loop_tf()
    n = 400  # 10 s: the slowest pole (0.976) has decayed to 6e-5
    _, y_ref = control.step_response(tf, T=np.arange(n + 1) * 0.025)
    np.testing.assert_allclose(model.step_response(n), np.ravel(y_ref)[1:], rtol=0, atol=1e-8)
    ref_poles = np.roots(np.ravel(tf.den[0][0]))
    assert ref_poles.size == model.poles.size == 4
    for pole in ref_poles:  # each reference pole has an identified one next to it
        assert np.min(np.abs(model.poles - pole)) < 1e-8
    np.testing.assert_allclose(model.dc_gain, 1.0, rtol=0, atol=1e-8)  # integral action


def test_order_criterion_picks_four_on_the_fourth_order_loop() -> None:
    train, val = run_experiment(seed=0), run_experiment(seed=1)
    sel = select_order(train.u, train.y, val.u, val.y, 0.025)
    assert sel.orders == tuple((n, n) for n in range(1, 7))
    assert sel.order == (4, 4)
    # no lower order is within tol of the best: the choice is not a tie-break accident
    assert max(sel.fit_validation[:3]) < max(sel.fit_validation) - 5 * sel.tol


def test_order_criterion_picks_two_on_a_known_arx21() -> None:
    from scipy.signal import lfilter

    rng = np.random.default_rng(7)
    a, b = [1.0, -1.5, 0.7], [0.0, 0.4]  # y(k) = 1.5 y(k-1) - 0.7 y(k-2) + 0.4 u(k-1)
    u, u_val = rng.normal(size=600), rng.normal(size=600)
    y, y_val = lfilter(b, a, u), lfilter(b, a, u_val)
    assert select_order(u, y, u_val, y_val, 0.1).order == (2, 2)
    pairs = [(na, nb) for na in range(1, 4) for nb in range(1, 4)]
    sel = select_order(u, y, u_val, y_val, 0.1, orders=pairs)
    assert sel.order == (2, 1)
    np.testing.assert_allclose(sel.model.theta, [-1.5, 0.7, 0.4], rtol=0, atol=1e-10)


@pytest.mark.parametrize(("na", "nb"), [(2, 1), (4, 4), (3, 5)])
def test_identify_arx_is_exact_least_squares(na: int, nb: int) -> None:
    exp = run_experiment(t_end=20.0)
    u, y = exp.u, exp.y
    m = max(na, nb)
    rows = [
        [-y[k - i] for i in range(1, na + 1)] + [u[k - j] for j in range(1, nb + 1)]
        for k in range(m, y.size)
    ]
    theta, *_ = np.linalg.lstsq(np.array(rows), y[m:], rcond=None)
    est = identify_arx(u, y, na, nb, exp.dt)
    np.testing.assert_allclose(est.theta, theta, rtol=1e-10, atol=0)


def test_identified_model_stays_the_papers_arx21() -> None:
    from admc.sim.loops import identified_model

    model = identified_model(0.025)
    assert (model.na, model.nb) == (2, 1)
    assert model.is_stable


def test_experiment_is_in_deviation_variables() -> None:
    exp = run_experiment("step", t_end=5.0, amplitude=0.2, h0=3.0)
    assert exp.y[0] == pytest.approx(0.0, abs=1e-12)
    assert exp.u[0] == 0.0 and exp.u[-1] == 0.2


@pytest.mark.parametrize("factor", [2, 5])
def test_resample_keeps_step_response_at_common_instants(factor: int) -> None:
    """ZOH equivalents of one continuous system share step-response samples exactly."""
    m = admc.ARXModel.paper()
    fine = m.resample(m.dt / factor)
    np.testing.assert_allclose(
        fine.step_response(60 * factor)[factor - 1 :: factor],
        m.step_response(60),
        rtol=1e-8,
        atol=1e-12,
    )
    back = fine.resample(m.dt)
    np.testing.assert_allclose(back.step_response(60), m.step_response(60), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("factor", [2, 3])
def test_resample_with_more_input_than_output_lags_keeps_the_step_response(factor: int) -> None:
    """nb > na (an input delay beyond the poles): coarser sampling gives, at every common
    instant, the original model's own simulated step response (and no warning escapes)."""
    import warnings

    m = admc.ARXModel((-0.9,), (0.1, 0.05), 0.025)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        coarse = m.resample(m.dt * factor)
    fine = m.simulate(np.ones(40 * factor))
    np.testing.assert_allclose(coarse.simulate(np.ones(40)), fine[::factor], rtol=1e-9, atol=1e-12)


def test_resample_matches_python_control_continuous_equivalent() -> None:
    """Coarser sampling of the paper model equals python-control's ZOH of the continuous model
    obtained independently by scipy's matrix logarithm of a 1st-order section."""
    m = admc.ARXModel([-0.9], [0.1], 0.1)  # y(k) = 0.9 y(k-1) + 0.1 u(k-1): a = -ln(0.9)/0.1
    import control

    a = -np.log(0.9) / 0.1
    sys_c = control.tf([a], [1, a])  # unit DC gain, as the ARX model
    sys_d = control.sample_system(sys_c, 0.3, method="zoh")
    coarse = m.resample(0.3)
    _, y_ref = control.step_response(sys_d, T=np.arange(21) * 0.3)
    np.testing.assert_allclose(coarse.step_response(20), np.ravel(y_ref)[1:], rtol=1e-9, atol=1e-12)


def test_bad_identification_input() -> None:
    with pytest.raises(admc.ProblemError):
        identify_arx(np.ones(3), np.ones(3), 2, 1, 0.1)
    with pytest.raises(admc.ProblemError, match=r"^kind"):
        excitation("sine", 10)  # type: ignore[arg-type]
    with pytest.raises(admc.ProblemError, match=r"^dt"):
        admc.ARXModel.paper().resample(0.0)
    u = np.random.default_rng(0).normal(size=50)
    with pytest.raises(admc.ProblemError, match=r"^tol"):
        select_order(u, u, u, u, 0.1, tol=-1.0)
    with pytest.raises(admc.ProblemError, match=r"^orders"):
        select_order(u, u, u, u, 0.1, orders=())
