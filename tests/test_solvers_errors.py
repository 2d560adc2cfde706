"""Error types and messages: bad QPs, unknown names and settings, wrapped native exceptions."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import solvers
from tests.test_solvers_support import make_qp

GOOD = {"P": np.eye(2), "q": np.ones(2), "A": np.eye(2), "l": -np.ones(2), "u": np.ones(2)}


def with_(**changes: Any) -> dict[str, Any]:
    return {**GOOD, **changes}


@pytest.mark.parametrize(
    ("data", "text"),
    [
        (with_(P=np.array([[1.0, 0.5], [0.0, 1.0]])), "P: not symmetric"),
        (with_(P=np.diag([1.0, -1.0])), "P: not positive semidefinite"),
        (with_(P=np.eye(3)), "P: expected shape"),
        (with_(P=np.array([[np.nan, 0.0], [0.0, 1.0]])), "P: contains non-finite"),
        (with_(q=np.array([np.nan, 1.0])), "q: contains non-finite"),
        (with_(q=np.array([np.inf, 1.0])), "q: contains non-finite"),
        (with_(l=np.array([2.0, -1.0])), "l > u at row 0"),
        (with_(l=np.array([np.inf, -1.0]), u=np.array([np.inf, 1.0])), "l: +inf"),
        (with_(u=np.array([-np.inf, 1.0]), l=np.array([-np.inf, -1.0])), "u: -inf"),
        (with_(l=np.array([np.nan, -1.0])), "l: contains NaN"),
        (with_(A=np.eye(3)), "A: expected 2 columns"),
        (with_(A=np.array([[np.inf, 0.0], [0.0, 1.0]])), "A: contains non-finite"),
        (with_(l=-np.ones(3)), "l: expected shape"),
        (with_(u=np.ones(1)), "u: expected shape"),
        (with_(q=np.ones((2, 1))), "q: expected a 1-d"),
        (with_(q=["a", "b"]), "q: cannot be read"),
    ],
)
def test_bad_qp_names_the_field(data: dict[str, Any], text: str) -> None:
    with pytest.raises(solvers.ProblemError, match=text.replace("+", r"\+")) as info:
        solvers.QP(**data)
    assert isinstance(info.value, ValueError) and isinstance(info.value, solvers.QPError)


def test_unknown_solver_lists_the_available_ones() -> None:
    with pytest.raises(solvers.SolverNotFound) as info:
        solvers.get_solver("nope")
    assert isinstance(info.value, LookupError) and isinstance(info.value, solvers.QPError)
    for name in solvers.available():
        assert repr(name) in str(info.value)
    with pytest.raises(solvers.SolverNotFound):
        solvers.get_solver("qpsolvers:nope")
    with pytest.raises(solvers.SolverNotFound):
        solvers.get_solver("casadi:nlpsol")  # an NLP solver, never offered
    with pytest.raises(solvers.SolverNotFound):
        solvers.get_solver(3)  # type: ignore[arg-type]


SETTINGS_CASES = [
    ("osqp", {"eps_abs": -1.0}, "eps_abs"),
    ("osqp", {"max_iter": 0}, "max_iter"),
    ("osqp", {"polishing": 1}, "polishing"),
    ("osqp", {"alpha": 2.0}, "alpha"),
    ("osqp", {"time_limit": float("nan")}, "time_limit"),
    ("daqp", {"iter_limit": 1.5}, "iter_limit"),
    ("daqp", {"simple_bounds": "yes"}, "simple_bounds"),
    ("daqp", {"primal_tol": 0.0}, "primal_tol"),
    ("unconstrained", {"rank_rtol": -1.0}, "rank_rtol"),
    ("qpsolvers:osqp", {"eps_abs": "tight"}, "eps_abs"),
    ("qpsolvers:clarabel", {"max_iter": 2.5}, "max_iter"),
    ("casadi:qpoases", {"printLevel": 3}, "printLevel"),
]


@pytest.mark.parametrize(
    "name",
    [
        "osqp",
        "daqp",
        "unconstrained",
        "qpsolvers:osqp",
        "qpsolvers:clarabel",
        "qpsolvers:daqp",
        "qpsolvers:highs",
        "qpsolvers:scs",
        "casadi:qpoases",
        "casadi:osqp",
    ],
)
def test_unknown_setting_lists_the_allowed_ones(name: str) -> None:
    if name not in solvers.available(experimental=True):
        pytest.skip(f"{name} not available here")
    with pytest.raises(solvers.ProblemError, match="unknown setting") as info:
        solvers.get_solver(name, definitely_not_a_setting=1)
    assert "definitely_not_a_setting" in str(info.value) and "allowed" in str(info.value)


@pytest.mark.parametrize(("name", "settings", "field"), SETTINGS_CASES)
def test_bad_setting_value_names_it(name: str, settings: dict[str, Any], field: str) -> None:
    if name not in solvers.available():
        pytest.skip(f"{name} not available here")
    with pytest.raises(solvers.ProblemError, match=field):
        solvers.get_solver(name, **settings)


def test_good_settings_are_kept() -> None:
    s = solvers.get_solver("osqp", eps_abs=1e-8, eps_rel=1e-8, max_iter=200)
    assert s.settings.eps_abs == 1e-8 and s.settings.max_iter == 200  # type: ignore[attr-defined]
    assert s.name == "osqp"


@pytest.mark.parametrize("name", solvers.available())
def test_setup_rejects_a_non_qp(name: str) -> None:
    with pytest.raises(solvers.ProblemError, match=r"solvers\.QP"):
        solvers.get_solver(name).setup((np.eye(2), np.ones(2)))  # type: ignore[arg-type]


def test_qpsolvers_native_exceptions_are_wrapped(monkeypatch: pytest.MonkeyPatch) -> None:
    import qpsolvers

    def boom(*args: object, **kwargs: object) -> None:
        raise ValueError("native failure")

    solver = solvers.get_solver("qpsolvers:osqp")
    solver.setup(make_qp(np.random.default_rng(0), 3, 2))
    monkeypatch.setattr(qpsolvers, "solve_problem", boom)
    with pytest.raises(solvers.SolverError, match="native failure") as info:
        solver.solve()
    assert isinstance(info.value.__cause__, ValueError)
    assert isinstance(info.value, solvers.QPError) and not isinstance(info.value, ValueError)


def test_casadi_native_exceptions_are_wrapped() -> None:
    if "casadi:osqp" not in solvers.available():
        pytest.skip("casadi:osqp not available here")
    solver = solvers.get_solver("casadi:osqp", osqp={"not_an_osqp_option": 1})
    with pytest.raises(solvers.QPError) as info:
        solver.setup(make_qp(np.random.default_rng(0), 3, 2))
    assert isinstance(info.value.__cause__, RuntimeError)


@pytest.mark.parametrize("name", solvers.available(experimental=True))
def test_every_backend_has_a_tolerance(name: str) -> None:
    assert 0 < solvers.tolerance(name) <= 1e-3
    assert solvers.TOLERANCES.get(name, solvers.tolerance(name)) == solvers.tolerance(name)


def test_tolerance_of_an_unknown_name() -> None:
    assert solvers.tolerance("qpsolvers:someday") == solvers.TOLERANCES["qpsolvers:*"]
    with pytest.raises(solvers.SolverNotFound):
        solvers.tolerance("nope")


def test_public_api_is_sorted_and_complete() -> None:
    # isort-style (ruff RUF022): CONSTANTS, then Classes, then functions, each alphabetical
    def key(name: str) -> tuple[int, str]:
        return (0 if name.isupper() else 1 if name[0].isupper() else 2, name)

    assert solvers.__all__ == sorted(solvers.__all__, key=key)
    for name in solvers.__all__:
        assert hasattr(solvers, name)
    assert issubclass(solvers.ProblemError, ValueError)
    assert issubclass(solvers.SolverError, RuntimeError)
    assert issubclass(solvers.SolverNotFound, LookupError)
