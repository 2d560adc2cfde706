"""ARXModel: eqs (3)-(7) against python-control and scipy."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from tests.conftest import arx_step_response


def test_paper_model_is_eqs_6_7() -> None:
    m = admc.ARXModel.paper()
    assert m.a == (-1.811, 0.8147)
    assert m.b == (0.0044,)
    assert m.dt == 0.025
    # poles of z^2 - 1.811 z + 0.8147, by the quadratic formula
    disc = np.sqrt(1.811**2 - 4 * 0.8147)
    np.testing.assert_allclose(
        np.sort(m.poles), np.sort([(1.811 - disc) / 2, (1.811 + disc) / 2]), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(m.dc_gain, 0.0044 / (1 - 1.811 + 0.8147), rtol=1e-12, atol=0)


@pytest.mark.parametrize("n", [1, 5, 60, 300])
def test_step_response_matches_python_control(n: int) -> None:
    m = admc.ARXModel.paper()
    t = np.arange(n + 1) * m.dt
    _, y_ref = control.step_response(m.to_tf(), T=t)
    s = m.step_response(n)
    assert s.shape == (n,)
    assert s[0] == pytest.approx(0.0044, abs=1e-15)  # s(1) = b1: one sample after the step
    np.testing.assert_allclose(s, np.ravel(y_ref)[1:], rtol=1e-10, atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(
    a=st.lists(st.floats(-0.6, 0.6), min_size=0, max_size=3),
    b=st.lists(st.floats(-2, 2), min_size=1, max_size=3),
    n=st.integers(1, 80),
)
def test_step_response_any_order_matches_lfilter(a: list[float], b: list[float], n: int) -> None:
    m = admc.ARXModel(a, b, 0.1)
    np.testing.assert_allclose(
        m.step_response(n), arx_step_response(a, b, n), rtol=1e-9, atol=1e-12
    )


def test_step_response_function_reevaluates_with_theta() -> None:
    f = admc.step_response_function(2, 1, 40)
    for theta in ([-1.5, 0.6, 0.1], [-1.811, 0.8147, 0.0044], [0.2, 0.0, 1.0]):
        s = np.asarray(f(theta)).ravel()
        np.testing.assert_allclose(
            s, arx_step_response(theta[:2], theta[2:], 40), rtol=1e-10, atol=1e-14
        )


def test_simulate_matches_python_control_forced_response() -> None:
    m = admc.ARXModel.paper()
    rng = np.random.default_rng(0)
    u = rng.normal(size=200)
    t = np.arange(u.size) * m.dt
    ref = control.forced_response(m.to_tf(), T=t, U=u).outputs
    np.testing.assert_allclose(m.simulate(u), np.ravel(ref), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"a": [np.nan], "b": [1.0], "dt": 0.1}, "a"),
        ({"a": [0.1], "b": [], "dt": 0.1}, "b"),
        ({"a": [0.1], "b": [np.inf], "dt": 0.1}, "b"),
        ({"a": [0.1], "b": [1.0], "dt": 0.0}, "dt"),
        ({"a": [0.1], "b": [1.0], "dt": -1.0}, "dt"),
        ({"a": [0.1], "b": [1.0], "dt": "x"}, "dt"),
    ],
)
def test_bad_arx_raises_naming_field(kwargs: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}:"):
        admc.ARXModel(**kwargs)


def test_bad_step_length() -> None:
    with pytest.raises(admc.ProblemError, match=r"^n:"):
        admc.ARXModel.paper().step_response(0)
    with pytest.raises(ValueError):  # ProblemError is a ValueError
        admc.ARXModel.paper().step_response(2.5)  # type: ignore[arg-type]
