"""Building a :class:`admc.DMC`: its constructor's arguments validated, and its warm-started
:mod:`solvers` backend set up on the QP of eqs (15)-(20)."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

import solvers

from .._validate import (
    MAX_MAGNITUDE,
    MAX_MODEL_LENGTH,
    boolean,
    instance,
    integer,
    real,
    settings,
    vector,
)
from ..exceptions import ProblemError
from .problem import Constraints, DMCProblem, OutputConstraint, horizons
from .solve import check_solver_name, resolve_solver, translate_errors


class ControllerArgs(NamedTuple):
    """The validated arguments of :class:`admc.DMC` (``proto`` holds p, c, r, alpha, s)."""

    proto: DMCProblem
    constraints: Constraints
    solver: str
    fast_path: bool
    solver_settings: dict[str, Any]
    u0: float


def check_arguments(
    step_response: np.ndarray,
    p: int,
    c: int,
    r: float,
    alpha: float,
    constraints: Constraints | None,
    solver: str,
    n_model: int | None,
    u0: float,
    fast_path: bool,
    solver_settings: dict[str, Any] | None,
    output_constraint: OutputConstraint | None,
) -> ControllerArgs:
    """Validate :class:`admc.DMC`'s arguments, in the order the errors are reported.

    Raises
    ------
    ProblemError
        A field out of range or of the wrong type (the message names it).
    SolverNotFound
        An unknown or uninstalled ``solver``.
    """
    constraints = Constraints() if constraints is None else constraints
    instance("constraints", constraints, Constraints, "admc.Constraints or None")
    if output_constraint is not None:
        instance("output_constraint", output_constraint, OutputConstraint, "OutputConstraint")
    u0 = real("u0", u0, max_abs=MAX_MAGNITUDE)
    p, c = horizons(p, c)  # before any array is sized by them
    s_full = vector(
        "step_response",
        step_response,
        min_length=1,
        max_abs=MAX_MAGNITUDE,
        max_length=MAX_MODEL_LENGTH,
    )
    instance("solver", solver, str, "a solver name (str)")
    fast_path = boolean("fast_path", fast_path)
    solver_settings = settings("solver_settings", solver_settings)
    if p < 1:
        raise ProblemError(f"p, c: need 1 <= c <= p <= len(step_response); got p={p}")
    if n_model is not None:
        n_model = integer("n_model", n_model)
        if not p <= n_model <= s_full.size:
            raise ProblemError(
                f"n_model: need p <= n_model <= len(step_response); got n_model={n_model}, "
                f"p={p}, len={s_full.size}"
            )
        s_full = s_full[: int(n_model)]
    # DMCProblem validates every field once; the loop then only checks finiteness.
    proto = DMCProblem(s_full, p, c, r, 0.0, np.zeros(p), 0.0, u0, alpha, constraints)
    check_solver_name(solver)
    solver = resolve_solver(solver)
    return ControllerArgs(proto, constraints, solver, fast_path, solver_settings, u0)


def make_backend(
    solver: str,
    solver_settings: dict[str, Any],
    P: np.ndarray,
    A: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
) -> solvers.Solver:
    """A backend set up on :math:`P`, :math:`q = 0` and the rows ``lower <= A du <= upper``.

    Raises
    ------
    ProblemError
        A bad ``solver_settings`` field, or data the backend refuses (the message says so).
    SolverNotFound, SolverError
        The QP layer's errors, translated (:func:`admc.dmc.solve.translate_errors`).
    """
    with translate_errors():
        try:
            backend = solvers.get_solver(solver, **solver_settings)
        except solvers.ProblemError as err:  # name the field: solver_settings
            raise ProblemError(f"solver_settings: {err}") from err
        try:
            qp = solvers.QP(P, np.zeros(P.shape[0]), A, lower, upper)
            backend.setup(qp)
        except solvers.ProblemError as err:  # validated data the backend refuses
            raise ProblemError(
                f"solver: {solver!r} refuses this model ({err}); try another backend "
                "or rescale the step response"
            ) from err
    return backend
