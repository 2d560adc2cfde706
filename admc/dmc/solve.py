"""Solve one DMC instant: the QP through any :mod:`solvers` backend, or the paper's closed form."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

import solvers
from solvers import Status

from .._validate import boolean, instance
from ..exceptions import ProblemError, SolverError, SolverNotFound
from .problem import DMCProblem
from .qp import active_set, build_qp, clip_moves, violation

#: Solver names handled by admc itself rather than by a :mod:`solvers` backend.
CLOSED_FORMS = ("closed-form", "closed-form-clipped")
#: Tolerance on bound activity reported in :attr:`DMCSolution.constraints_active`.
ACTIVE_TOL = 1e-7
#: A closed form whose :math:`H\\mathbf e` violates a bound by more than this is not reported
#: ``optimal`` (:class:`ClosedFormStatus`).
CLOSED_FORM_TOL = 1e-9


class ClosedFormStatus(str, Enum):  # noqa: UP042 - str mix-in, as solvers.Status
    """Statuses of the closed forms when :math:`H\\mathbf e` breaks a bound, and admc's
    ``non_finite`` guard.

    Kept in admc, not in :class:`solvers.Status`: they describe DMC's closed form, which the
    QP layer does not know. Like :class:`solvers.Status` they are ``str`` enums compared by
    ``.value``; neither is ever optimal. When :math:`H\\mathbf e` satisfies every bound (within
    :data:`CLOSED_FORM_TOL`) it is the QP optimum and both closed forms report
    ``solvers.Status.OPTIMAL``.
    """

    #: ``"closed-form"``: eq. (20) evaluated, but the moves break a bound (see ``violation``).
    UNCONSTRAINED_VIOLATES = "unconstrained_violates"
    #: ``"closed-form-clipped"``: clipping changed the moves; feasible, but in general not the
    #: QP optimum (its cost is at or above the QP's).
    INFEASIBLE_CLIPPED = "infeasible_clipped"
    #: Any solver: the result claimed optimal but its ``du``, ``u``, ``y_pred`` or cost is not
    #: finite (the last guard; a validated problem is bounded so that it should not happen).
    NON_FINITE = "non_finite"

    @property
    def is_optimal(self) -> bool:
        """Always False."""
        return False

    def __str__(self) -> str:
        return self.value


@contextmanager
def translate_errors() -> Iterator[None]:
    """Re-raise errors of the :mod:`solvers` layer as admc's own types, chained."""
    try:
        yield
    except solvers.ProblemError as err:
        raise ProblemError(str(err)) from err
    except solvers.SolverNotFound as err:
        raise SolverNotFound(str(err)) from err
    except solvers.QPError as err:
        raise SolverError(str(err)) from err


def available_solvers() -> list[str]:
    """Every name :func:`solve` and :class:`admc.DMC` accept on this machine."""
    return [*CLOSED_FORMS, *solvers.available()]


@dataclass(frozen=True)
class DMCSolution:
    """The result of :func:`solve` for one control instant.

    Attributes
    ----------
    du
        Moves :math:`\\Delta u(k) \\dots \\Delta u(k+c-1)`, shape ``(c,)`` (NaN if no solution).
    u
        Absolute inputs :math:`u(k) \\dots u(k+c-1) = u(k-1) + \\mathrm{cumsum}(\\Delta u)`.
    y_pred
        Predicted outputs :math:`\\hat y(k+1) \\dots \\hat y(k+p)`, eq. (18).
    y_ref
        Reference trajectory of eq. (16).
    cost
        Eq. (15) at ``du``.
    status
        :class:`solvers.Status` for QP backends. For the closed forms: ``optimal`` when
        :math:`H\\mathbf e` satisfies every bound (it is then the QP optimum), otherwise
        :attr:`ClosedFormStatus.UNCONSTRAINED_VIOLATES` (``"closed-form"``) or
        :attr:`ClosedFormStatus.INFEASIBLE_CLIPPED` (``"closed-form-clipped"``). Compare
        statuses by ``.value``.
    solver
        The name asked for.
    build_time, solve_time
        Seconds to build the QP data and to solve it.
    constraints_active
        ``(2c,)`` mask, thrust rows then slew rows, at or beyond a bound within ``ACTIVE_TOL``.
    violation
        Largest bound violation of ``du``.
    fast_path
        True when the unconstrained optimum :math:`H\\mathbf e` satisfied every bound and was
        returned without calling the QP solver (it is then the QP optimum).
    iterations
        Solver iterations (0 on the fast path and for closed forms).
    extras
        Backend-specific information.
    """

    du: np.ndarray
    u: np.ndarray
    y_pred: np.ndarray
    y_ref: np.ndarray
    cost: float
    status: Status | ClosedFormStatus
    solver: str
    build_time: float
    solve_time: float
    constraints_active: np.ndarray
    violation: float
    fast_path: bool = False
    iterations: int = 0
    extras: dict[str, Any] = field(default_factory=dict)

    def to_pandas(self) -> Any:
        """Moves and inputs over the control horizon, predictions over the prediction horizon."""
        import pandas as pd

        p = self.y_pred.size
        c = self.du.size
        pad = np.full(p - c, np.nan)
        return pd.DataFrame(
            {
                "du": np.r_[self.du, pad],
                "u": np.r_[self.u, pad],
                "y_pred": self.y_pred,
                "y_ref": self.y_ref,
            },
            index=pd.RangeIndex(1, p + 1, name="i"),
        )


def _solution(
    problem: DMCProblem,
    du: np.ndarray,
    status: Status | ClosedFormStatus,
    solver: str,
    build: float,
    solve_s: float,
    fast: bool = False,
    iterations: int = 0,
    extras: dict[str, Any] | None = None,
) -> DMCSolution:
    cons = problem.constraints
    has = bool(np.isfinite(du).all())
    with np.errstate(over="ignore", invalid="ignore"):  # checked just below
        u = problem.u_prev + np.cumsum(du)
        y_pred = problem.free_response + problem.G @ du
        cost = problem.cost(du) if has else float("nan")
    if status.is_optimal and not (
        has and np.isfinite(u).all() and np.isfinite(y_pred).all() and math.isfinite(cost)
    ):
        # the last guard: a result that cannot be represented is never reported optimal
        status = ClosedFormStatus.NON_FINITE
    return DMCSolution(
        du=du,
        u=u,
        y_pred=y_pred,
        y_ref=problem.y_ref,
        cost=cost,
        status=status,
        solver=solver,
        build_time=build,
        solve_time=solve_s,
        constraints_active=active_set(du, cons, problem.u_prev, ACTIVE_TOL)
        if has
        else np.zeros(2 * problem.c, dtype=bool),
        violation=violation(du, cons, problem.u_prev) if has else float("nan"),
        fast_path=fast,
        iterations=iterations,
        extras=extras or {},
    )


def solve(
    problem: DMCProblem, solver: str = "osqp", *, fast_path: bool = True, **settings: Any
) -> DMCSolution:
    """Solve one DMC instant.

    Parameters
    ----------
    problem
        The instant's data.
    solver
        A :mod:`solvers` backend name (``"osqp"``, ``"daqp"``, ``"qpsolvers:<name>"``,
        ``"casadi:<plugin>"``, ``"unconstrained"``), ``"auto"`` (:func:`resolve_solver`:
        DAQP if installed, else OSQP), or ``"closed-form"`` (eq. (20),
        :math:`H\\mathbf e`, bounds ignored) or ``"closed-form-clipped"`` (:math:`H\\mathbf e`
        clipped move by move to the bounds). :func:`available_solvers` lists them.
    fast_path
        When the unconstrained optimum :math:`H\\mathbf e` satisfies every bound it *is* the QP
        optimum: return it without calling the backend (``DMCSolution.fast_path`` says so).
        Set False to always call the backend.
    **settings
        Backend settings (for example ``eps_abs`` for OSQP).

    Returns
    -------
    DMCSolution
        A backend that fails on the (validated) data gives status ``error``, NaN moves and
        the backend's message in ``extras["error"]``; a result whose moves, inputs,
        predictions or cost are not finite is never ``optimal`` (``non_finite``).

    Raises
    ------
    ProblemError
        Bad settings (``settings: …``) or a ``problem`` that is not an :class:`DMCProblem`.
    SolverNotFound
        Unknown or uninstalled backend.
    """
    instance("problem", problem, DMCProblem, "an admc.DMCProblem")
    instance("solver", solver, str, "a solver name (str)")
    fast_path = boolean("fast_path", fast_path)
    solver = resolve_solver(solver)
    t0 = time.perf_counter()
    e = problem.error
    H = problem.H
    with np.errstate(over="ignore", invalid="ignore"):  # a non-finite result is a status
        du_unc = H @ e
    t_cf = time.perf_counter() - t0
    if solver in CLOSED_FORMS:
        return _closed_form(problem, solver, du_unc, t_cf)
    return _backend_solve(problem, solver, du_unc, t_cf, fast_path, settings)


def _closed_form(problem: DMCProblem, solver: str, du_unc: np.ndarray, t_cf: float) -> DMCSolution:
    """:func:`solve` with ``"closed-form"`` or ``"closed-form-clipped"``: eq. (20)'s
    :math:`H\\mathbf e` as it is, or clipped move by move."""
    feasible = violation(du_unc, problem.constraints, problem.u_prev) <= CLOSED_FORM_TOL
    if solver == "closed-form":
        status = Status.OPTIMAL if feasible else ClosedFormStatus.UNCONSTRAINED_VIOLATES
        return _solution(problem, du_unc, status, solver, t_cf, 0.0)
    clipped = clip_moves(du_unc, problem.constraints, problem.u_prev)
    status = Status.OPTIMAL if feasible else ClosedFormStatus.INFEASIBLE_CLIPPED
    return _solution(problem, clipped, status, solver, t_cf, 0.0)


def _backend_solve(
    problem: DMCProblem,
    solver: str,
    du_unc: np.ndarray,
    t_cf: float,
    fast_path: bool,
    settings: dict[str, Any],
) -> DMCSolution:
    """:func:`solve` with a :mod:`solvers` backend: the fast path when :math:`H\\mathbf e` is
    feasible, else the QP built and solved once."""
    with translate_errors():
        try:
            backend = solvers.get_solver(solver, **settings)
        except solvers.SolverNotFound as err:  # the closed forms are valid names too
            raise SolverNotFound(_unknown_solver(solver)) from err
        except solvers.ProblemError as err:  # a bad setting: the field is ``settings``
            raise ProblemError(f"settings: {err}") from err
        if fast_path and violation(du_unc, problem.constraints, problem.u_prev) == 0.0:
            return _solution(problem, du_unc, Status.OPTIMAL, solver, t_cf, 0.0, fast=True)
        t1 = time.perf_counter()
        qp = build_qp(problem)  # translates the QP layer's errors itself
        build = time.perf_counter() - t1
        try:
            backend.setup(qp)
            sol = backend.solve()
        except solvers.QPError as err:
            # the data passed validation: a backend that refuses it (DAQP's NONCONVEX on a
            # badly scaled P, a native failure) is a status, not an exception
            return _solution(
                problem,
                np.full(problem.c, np.nan),
                Status.ERROR,
                solver,
                build,
                0.0,
                extras={"error": f"{type(err).__name__}: {err}"},
            )
    du = sol.x if sol.x is not None else np.full(problem.c, np.nan)
    return _solution(
        problem,
        np.asarray(du, dtype=np.float64),
        sol.status,
        solver,
        build,
        sol.solve_time,
        iterations=sol.iterations,
        extras=dict(sol.extras),
    )


#: What ``solver="auto"`` picks, in order: the first one installed. DAQP (dual active set,
#: exact to rounding) is 2-100x faster than OSQP on the condensed DMC QP (dense, c <= 100
#: variables; docs/performance.md), and OSQP takes milliseconds at c = 50.
AUTO_ORDER = ("daqp", "osqp")


def resolve_solver(solver: str) -> str:
    """The backend a name stands for: ``"auto"`` -> the first of :data:`AUTO_ORDER`
    installed; any other name unchanged."""
    if solver != "auto":
        return solver
    names = solvers.available()
    for name in AUTO_ORDER:
        if name in names:
            return name
    raise SolverNotFound(f"solver: 'auto' found none of {AUTO_ORDER} installed")


def check_solver_name(solver: str) -> None:
    """Raise :class:`SolverNotFound` unless ``solver`` is a name :func:`solve` accepts here."""
    if solver in CLOSED_FORMS or solver == "auto":
        return
    names = solvers.available()
    if solver not in names:
        raise SolverNotFound(_unknown_solver(solver))


def _unknown_solver(solver: object) -> str:
    return (
        f"solver: unknown or unavailable {solver!r}; available here: "
        f"{', '.join(available_solvers())}"
    )
