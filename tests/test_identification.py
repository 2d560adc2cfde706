"""ARX identification (§2.2) and resampling, against known models and python-control."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from admc.identification import (
    excitation,
    fit_percent,
    identify_arx,
    identify_plant,
    run_experiment,
)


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
    model, fit = identify_plant(t_end=40.0)
    assert model.is_stable
    assert fit["fit_validation"] > 70.0
    assert 0.8 < model.dc_gain < 1.3  # the PID loop has unit DC gain; ARX(2,1) approximates it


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
