"""DMCProblem, Constraints, G, H and eq. (16): against explicit loops and textbook formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
from tests.conftest import arx_step_response, loop_dynamic_matrix, loop_reference


@settings(max_examples=40, deadline=None)
@given(p=st.integers(1, 30), data=st.data())
def test_dynamic_matrix_is_eq_19(p: int, data: st.DataObject) -> None:
    c = data.draw(st.integers(1, p))
    s = arx_step_response([-1.2, 0.4], [0.3], p + 5)
    np.testing.assert_array_equal(admc.dynamic_matrix(s, p, c), loop_dynamic_matrix(s, p, c))


@settings(max_examples=40, deadline=None)
@given(p=st.integers(1, 25), r=st.floats(1e-4, 100.0), data=st.data())
def test_gain_matrix_is_eq_20(p: int, r: float, data: st.DataObject) -> None:
    c = data.draw(st.integers(1, p))
    s = arx_step_response([-1.811, 0.8147], [0.0044], p)
    G = loop_dynamic_matrix(s, p, c)
    H_ref = np.linalg.inv(G.T @ G + r * np.eye(c)) @ G.T
    np.testing.assert_allclose(admc.gain_matrix(s, p, c, r), H_ref, rtol=1e-8, atol=1e-10)


@settings(max_examples=40, deadline=None)
@given(
    alpha=st.floats(0.0, 0.99), y=st.floats(-10, 10), sp=st.floats(-10, 10), p=st.integers(1, 30)
)
def test_reference_trajectory_is_eq_16(alpha: float, y: float, sp: float, p: int) -> None:
    got = admc.reference_trajectory(y, np.full(p, sp), alpha)
    np.testing.assert_allclose(
        got, loop_reference(y, np.full(p, sp), alpha), rtol=1e-12, atol=1e-12
    )
    # the closed form of the recursion for a constant set-point
    i = np.arange(1, p + 1)
    np.testing.assert_allclose(got, alpha**i * y + (1 - alpha**i) * sp, rtol=1e-10, atol=1e-10)


def _kwargs(**over):
    s = arx_step_response([-1.811, 0.8147], [0.0044], 60)
    base = dict(
        step_response=s, p=5, c=3, r=0.1, y=0.0, free_response=np.zeros(5), setpoint=1.0, u_prev=0.0
    )
    base.update(over)
    return base


def test_problem_error_and_setpoint_broadcast() -> None:
    prob = admc.DMCProblem(**_kwargs())
    np.testing.assert_array_equal(prob.setpoint, np.ones(5))
    e = prob.error
    np.testing.assert_array_equal(e, np.ones(5))
    du = np.array([0.3, -0.1, 0.2])
    G = loop_dynamic_matrix(prob.step_response, 5, 3)
    assert prob.cost(du) == pytest.approx(
        np.sum((e - G @ du) ** 2) + 0.1 * np.sum(du**2), rel=1e-12
    )


@pytest.mark.parametrize(
    ("over", "field"),
    [
        ({"p": 0}, "p, c"),
        ({"c": 6}, "p, c"),
        ({"p": 61}, "p, c"),
        ({"p": 2.5}, "p"),
        ({"c": "3"}, "c"),
        ({"r": -1.0}, "r"),
        ({"r": math.inf}, "r"),
        ({"r": 0.0, "c": 5, "step_response": np.r_[0.0, np.ones(59)]}, "r"),
        ({"alpha": 1.0}, "alpha"),
        ({"alpha": -0.1}, "alpha"),
        ({"y": math.nan}, "y"),
        ({"y": math.inf}, "y"),
        ({"u_prev": math.inf}, "u_prev"),
        ({"free_response": np.zeros(4)}, "free_response"),
        ({"free_response": np.r_[np.zeros(4), np.nan]}, "free_response"),
        ({"setpoint": np.zeros(3)}, "setpoint"),
        ({"setpoint": math.inf}, "setpoint"),
        ({"step_response": np.r_[np.ones(59), np.inf]}, "step_response"),
        ({"constraints": (0, 1)}, "constraints"),
    ],
)
def test_bad_problem_raises_naming_field(over: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}[: ]"):
        admc.DMCProblem(**_kwargs(**over))


def test_r_zero_allowed_with_full_column_rank() -> None:
    prob = admc.DMCProblem(**_kwargs(r=0.0))
    assert prob.r == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"u_min": 1.0, "u_max": 0.0}, "u_min > u_max"),
        ({"u_min": math.inf}, "u_min"),
        ({"u_max": -math.inf}, "u_max"),
        ({"du_min": 0.1}, "du_min"),
        ({"du_max": -0.1}, "du_max"),
        ({"u_min": math.nan}, "u_min"),
        ({"du_max": "a"}, "du_max"),
    ],
)
def test_bad_constraints_raise_naming_field(kwargs: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}"):
        admc.Constraints(**kwargs)


def test_errors_are_value_errors() -> None:
    assert issubclass(admc.ProblemError, ValueError)
    assert issubclass(admc.ProblemError, admc.AdmcError)
