"""Fuzz: one control instant (Constraints, OutputConstraint, DMCProblem, G, H, build_qp, solve).

Property (tests/fuzz_strategies.py): a valid object or admc's own ValueError naming a field;
a solution reported optimal is finite and no worse than holding the input (an independent
bound: Δu = 0 is feasible whenever u_prev lies in the thrust box). The examples of issue 11
are explicit regression tests at the end.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import admc
import solvers
from admc.dmc.solve import ClosedFormStatus
from tests.conftest import arx_step_response
from tests.fuzz_strategies import (
    check_contract,
    examples,
    integer_field,
    number,
    vector_field,
)

S20 = arx_step_response([-1.811, 0.8147], [0.0044], 20)
SMALL = st.floats(-5.0, 5.0)
BOUND = st.one_of(st.floats(-5.0, 5.0), st.just(math.inf), st.just(-math.inf))
CONSTRAINT_FIELDS = ("u_min", "u_max", "du_min", "du_max")
PROBLEM_FIELDS = ("step_response", "p", "c", "r", "y", "free_response", "setpoint", "u_prev",
                  "alpha", "constraints")  # fmt: skip


@settings(max_examples=examples(150))
@given(values=st.tuples(*(number(BOUND) for _ in range(4))))
def test_constraints_fuzz(values: tuple) -> None:
    out = check_contract(CONSTRAINT_FIELDS, lambda: admc.Constraints(*values))
    if out is not None:
        for name in CONSTRAINT_FIELDS:
            v = getattr(out, name)
            assert type(v) is float and not math.isnan(v)
            assert math.isinf(v) or abs(v) < admc._validate.MAX_MAGNITUDE
        assert out.u_min <= out.u_max and out.du_min <= 0.0 <= out.du_max


@settings(max_examples=examples(100))
@given(
    g=vector_field(st.lists(SMALL, min_size=1, max_size=8)),
    bounds=st.tuples(*(number(BOUND) for _ in range(4))),
    horizon=st.one_of(st.none(), integer_field(st.integers(1, 10))),
    name=st.one_of(st.just("thrust"), st.sampled_from([3, None, b"z"])),
)
def test_output_constraint_fuzz(g: object, bounds: tuple, horizon: object, name: object) -> None:
    fields = ("step_response", "lower", "upper", "rate_lower", "rate_upper", "horizon", "name")
    out = check_contract(
        fields, lambda: admc.OutputConstraint(g, *bounds, horizon=horizon, name=name)
    )
    if out is not None:
        assert out.step_response.dtype == np.float64 and np.isfinite(out.step_response).all()
        assert out.horizon is None or (type(out.horizon) is int and out.horizon >= 1)


def _problem_kwargs(draw: st.DrawFn, awkward: bool) -> dict:
    p = draw(st.integers(1, 10))
    c = draw(st.integers(1, p))
    good = {
        "step_response": S20,
        "p": p,
        "c": c,
        "r": draw(st.floats(1e-3, 10.0)),
        "y": draw(SMALL),
        "free_response": np.array(draw(st.lists(SMALL, min_size=p, max_size=p))),
        "setpoint": draw(SMALL),
        "u_prev": draw(st.floats(-1.0, 1.0)),
        "alpha": draw(st.floats(0.0, 0.95)),
        "constraints": admc.Constraints(-2.0, 2.0, -0.5, 0.5),
    }
    if awkward:
        name = draw(st.sampled_from(sorted(good)))
        if name in ("p", "c"):
            good[name] = draw(integer_field())
        elif name in ("step_response", "free_response"):
            good[name] = draw(vector_field())
        elif name == "setpoint":
            good[name] = draw(st.one_of(number(), vector_field()))
        elif name == "constraints":
            good[name] = draw(st.sampled_from([None, (0, 1), {"u_min": 0}, "box", 3.0]))
        else:
            good[name] = draw(number())
    return good


@st.composite
def problem_kwargs(draw: st.DrawFn) -> dict:
    return _problem_kwargs(draw, awkward=draw(st.booleans()))


@settings(max_examples=examples(150))
@given(kw=problem_kwargs())
def test_problem_fuzz(kw: dict) -> None:
    out = check_contract(PROBLEM_FIELDS, lambda: admc.DMCProblem(**kw))
    if out is not None:
        for name in ("step_response", "free_response", "setpoint"):
            arr = getattr(out, name)
            assert arr.dtype == np.float64 and np.isfinite(arr).all()
        assert type(out.p) is int and type(out.c) is int and type(out.r) is float


@st.composite
def extreme_problem(draw: st.DrawFn) -> admc.DMCProblem | None:
    """Valid-typed data across the whole representable range (tiny to huge magnitudes)."""
    mag = st.sampled_from([1e-300, 1e-150, 1e-50, 1e-8, 1.0, 1e8, 1e50, 1e99, 1e150, 1e300])
    p = draw(st.integers(1, 8))
    c = draw(st.integers(1, p))
    s = S20 * draw(mag) * draw(st.sampled_from([1.0, -1.0]))
    if draw(st.booleans()):
        s = np.r_[0.0, s[:-1]]  # s(1) = 0: G loses rank when c = p
    f = np.full(p, draw(mag)) * draw(st.sampled_from([1.0, -1.0]))
    kw = {
        "step_response": s,
        "p": p,
        "c": c,
        "r": draw(st.sampled_from([0.0, 1e-300, 1e-100, 1e-12, 0.01, 1.0, 1e50, 1e99])),
        "y": draw(st.sampled_from([0.0, 1.0, -1e99])),
        "free_response": f,
        "setpoint": draw(mag) * draw(st.sampled_from([1.0, -1.0])),
        "u_prev": 0.0,
        "constraints": draw(
            st.sampled_from([admc.Constraints(), admc.Constraints(-1.0, 1.0, -0.2, 0.2)])
        ),
    }
    return check_contract(PROBLEM_FIELDS, lambda: admc.DMCProblem(**kw))


def _check_solution(problem: admc.DMCProblem, sol: admc.DMCSolution) -> None:
    assert sol.du.shape == (problem.c,) and sol.y_pred.shape == (problem.p,)
    if sol.status.is_optimal:
        # the issue's contract: an optimal result is finite
        assert np.isfinite(sol.du).all() and np.isfinite(sol.u).all()
        assert np.isfinite(sol.y_pred).all() and math.isfinite(sol.cost)
        cons = problem.constraints
        if cons.u_min <= problem.u_prev <= cons.u_max:  # holding is feasible: J(du) <= J(0)
            hold = problem.cost(np.zeros(problem.c))
            assert sol.cost <= hold * (1 + 1e-3) + 1e-9 * (1 + abs(hold))


@pytest.mark.parametrize("solver", ["closed-form", "closed-form-clipped", "daqp", "osqp"])
@settings(max_examples=examples(40))
@given(problem=extreme_problem())
def test_solve_extreme_is_finite_or_not_optimal(problem: object, solver: str) -> None:
    if problem is None:
        return
    assert isinstance(problem, admc.DMCProblem)
    sol = check_contract(("solver", "problem"), lambda: admc.solve(problem, solver))
    if sol is not None:
        _check_solution(problem, sol)


@st.composite
def solve_args(draw: st.DrawFn) -> tuple:
    problem = admc.DMCProblem(**_problem_kwargs(draw, awkward=False))
    solver = draw(
        st.one_of(
            st.sampled_from(["osqp", "daqp", "closed-form", "closed-form-clipped"]),
            st.sampled_from(["nope", "", 3, None, b"osqp"]),
        )
    )
    settings_ = draw(
        st.sampled_from(
            [{}, {"eps_abs": 1e-8}, {"eps_abs": "x"}, {"nonsense": 1}, {"max_iter": -1}]
        )
    )
    fast = draw(st.sampled_from([True, False, 1, "no", None]))
    target = draw(st.sampled_from([problem, problem, "abc", None, 3.0, problem.constraints]))
    return target, solver, fast, settings_


@settings(max_examples=examples(100))
@given(args=solve_args())
def test_solve_fuzz(args: tuple) -> None:
    target, solver, fast, settings_ = args
    fields = ("problem", "solver", "fast_path", "settings")
    sol = check_contract(fields, lambda: admc.solve(target, solver, fast_path=fast, **settings_))
    if sol is not None:
        _check_solution(target, sol)


@settings(max_examples=examples(60))
@given(
    s=vector_field(st.just(S20)),
    p=integer_field(st.integers(1, 20)),
    c=integer_field(st.integers(1, 5)),
    r=number(st.floats(0.0, 10.0)),
)
def test_dynamic_and_gain_matrix_fuzz(s: object, p: object, c: object, r: object) -> None:
    G = check_contract(("step_response", "p", "c"), lambda: admc.dynamic_matrix(s, p, c))
    if G is not None:
        assert np.isfinite(G).all()
    H = check_contract(("step_response", "p", "c", "r"), lambda: admc.gain_matrix(s, p, c, r))
    if H is not None:
        assert np.isfinite(H).all()


@settings(max_examples=examples(40))
@given(target=st.sampled_from(["abc", None, 1.0, admc.Constraints()]))
def test_build_qp_rejects_non_problems(target: object) -> None:
    with pytest.raises(admc.InputTypeError, match=r"^problem: "):
        admc.build_qp(target)  # type: ignore[arg-type]


# -- the examples of issue 11 (admc side), one regression test each ---------------------------


def _base(**over: object) -> dict:
    kw = {"step_response": S20, "p": 5, "c": 2, "r": 0.1, "y": 0.0,
          "free_response": np.zeros(5), "setpoint": 1.0, "u_prev": 0.0}  # fmt: skip
    kw.update(over)
    return kw


def test_issue11_free_response_1e300_is_rejected_not_optimal_inf() -> None:
    # was: status optimal with cost = inf
    with pytest.raises(admc.ProblemError, match=r"^free_response: .*magnitude"):
        admc.DMCProblem(**_base(free_response=np.full(5, -1e300), setpoint=1e300))
    with pytest.raises(admc.ProblemError, match=r"^setpoint: .*magnitude"):
        admc.DMCProblem(**_base(setpoint=1e300))


def test_issue11_tiny_r_on_rank_deficient_g_is_rejected() -> None:
    # was: "optimal" with |du| ~ 3e134 (the issue saw 2e302 on another case) from the closed
    # form with r = 1e-300 on a G whose last columns are nearly dependent (s(1) = 1e-150)
    s = np.r_[1e-150, 0.0, S20[:-2]]
    kw = _base(step_response=s, p=5, c=5, r=1e-300)
    with pytest.raises(admc.ProblemError, match=r"^r: G'G \+ rI is numerically singular"):
        admc.DMCProblem(**kw)
    # the reason is the conditioning, checked independently with numpy's eigenvalues
    G = np.array([[s[i - j] if i >= j else 0.0 for j in range(5)] for i in range(5)])
    eig = np.linalg.eigvalsh(G.T @ G + 1e-300 * np.eye(5))
    assert eig[0] * admc.dmc.problem.MAX_CONDITION < eig[-1]
    # a moderate r makes the same model usable
    admc.DMCProblem(**{**kw, "r": 1e-3})


def test_issue11_step_response_1e300_does_not_reach_cho_factor() -> None:
    with pytest.raises(admc.ProblemError, match=r"^step_response: .*magnitude"):
        admc.DMCProblem(**_base(step_response=np.full(20, 1e300)))
    with pytest.raises(admc.ProblemError, match=r"^step_response: "):
        admc.gain_matrix(np.full(20, 1e300), 5, 2, 0.1)


def test_issue11_build_qp_translates_the_qp_layers_error(monkeypatch: pytest.MonkeyPatch) -> None:
    problem = admc.DMCProblem(**_base())

    def broken(*args: object, **kwargs: object) -> None:
        raise solvers.ProblemError("P: not symmetric (test)")

    monkeypatch.setattr(solvers, "QP", broken)
    with pytest.raises(admc.ProblemError, match=r"^P: not symmetric \(test\)$") as info:
        admc.build_qp(problem)
    assert isinstance(info.value.__cause__, solvers.ProblemError)
    assert not isinstance(info.value, solvers.ProblemError)


@pytest.mark.parametrize(
    ("over", "field"),
    [
        ({"r": 10**400}, "r"),
        ({"y": 10**400}, "y"),
        ({"p": 10**400}, "p"),
        ({"r": "0.1"}, "r"),  # was: silently accepted
        ({"step_response": S20 + 1e-3j}, "step_response"),  # was: imaginary part dropped
        ({"setpoint": [[1.0], [1.0, 2.0]]}, "setpoint"),
        ({"alpha": True}, "alpha"),
    ],
)
def test_issue11_conversions(over: dict, field: str) -> None:
    with pytest.raises(admc.ProblemError, match=rf"^{field}: "):
        admc.DMCProblem(**_base(**over))


def test_issue11_big_int_in_constraints_and_strings_are_type_errors() -> None:
    with pytest.raises(admc.ProblemError, match=r"^u_max: .*too large"):
        admc.Constraints(u_max=10**400)
    with pytest.raises(admc.InputTypeError, match=r"^u_min: .*'0' \(str\)") as info:
        admc.Constraints(u_min="0")
    assert isinstance(info.value, TypeError) and isinstance(info.value, ValueError)


def test_issue11_solve_abc() -> None:
    # was: AttributeError
    with pytest.raises(admc.InputTypeError, match=r"^problem: expected an admc.DMCProblem"):
        admc.solve("abc")  # type: ignore[arg-type]


def test_non_finite_guard_names_its_status() -> None:
    # finite inputs whose cost overflows: |du| ~ 1e190, r |du|^2 ~ 1e380
    problem = admc.DMCProblem(
        **_base(step_response=np.full(20, 1e-90), r=1e-12, setpoint=1e99, free_response=np.zeros(5))
    )
    sol = admc.solve(problem, "closed-form")
    assert not math.isfinite(problem.cost(sol.du)) or math.isfinite(sol.cost)
    if not math.isfinite(sol.cost):
        assert sol.status is ClosedFormStatus.NON_FINITE and not sol.status.is_optimal


def test_backend_refusing_validated_data_is_a_status_not_an_exception() -> None:
    # found by the long fuzz profile: DAQP reports NONCONVEX at setup for P ~ 1e97
    # (s ~ 1e48, r = 0), which reached the caller as a ProblemError naming no field
    problem = admc.DMCProblem(
        **_base(
            step_response=S20 * 1e50, p=2, c=2, r=0.0, free_response=[1e50, 1e50],
            setpoint=1e-300, constraints=admc.Constraints(-1.0, 1.0, -0.2, 0.2),
        )
    )  # fmt: skip
    sol = admc.solve(problem, "daqp", fast_path=False)
    assert sol.status is solvers.Status.ERROR and not sol.status.is_optimal
    assert np.isnan(sol.du).all() and "NONCONVEX" in sol.extras["error"]
