"""DMC as a QP in OSQP form (pure numpy; needs no solver).

With :math:`\\mathbf e = \\mathbf y^{ref} - \\mathbf f` the cost of eq. (15) is

.. math::

    J = \\lVert \\mathbf e - G\\Delta\\mathbf u \\rVert^2 + r\\lVert\\Delta\\mathbf u\\rVert^2
      = 2\\big(\\tfrac12 \\Delta\\mathbf u^\\top P \\Delta\\mathbf u
          + q^\\top\\Delta\\mathbf u\\big)
        + \\mathbf e^\\top\\mathbf e,
    \\qquad P = G^\\top G + rI, \\quad q = -G^\\top\\mathbf e,

and the constraints stack the thrust rows (a lower-triangular matrix of ones :math:`L`, so that
:math:`u(k+i) = u(k-1) + \\sum_{j \\le i}\\Delta u(k+j)`) over the slew rows (identity):

.. math::

    \\begin{bmatrix} u_{min} - u(k-1) \\\\ \\Delta u_{min} \\end{bmatrix}
    \\le \\begin{bmatrix} L \\\\ I \\end{bmatrix} \\Delta\\mathbf u \\le
    \\begin{bmatrix} u_{max} - u(k-1) \\\\ \\Delta u_{max} \\end{bmatrix}.

The unconstrained minimiser is eq. (20), :math:`\\Delta\\mathbf u = H\\mathbf e`.
"""

from __future__ import annotations

import numpy as np

import solvers

from .._validate import instance
from ..exceptions import ProblemError
from .problem import Constraints, DMCProblem


def constraint_matrix(c: int) -> np.ndarray:
    """``(2c, c)`` matrix :math:`[L; I]`: thrust rows, then slew rows."""
    return np.vstack([np.tril(np.ones((c, c))), np.eye(c)])


def constraint_bounds(
    constraints: Constraints, u_prev: float, c: int
) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds ``(l, u)`` of :func:`constraint_matrix`'s rows."""
    lower = np.empty(2 * c)
    upper = np.empty(2 * c)
    lower[:c] = constraints.u_min - u_prev
    upper[:c] = constraints.u_max - u_prev
    lower[c:] = constraints.du_min
    upper[c:] = constraints.du_max
    return lower, upper


def box_center_radius(constraints: Constraints, c: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-width of :func:`constraint_matrix`'s rows in absolute terms.

    The rows ``w = A du`` (plus :math:`u(k-1)` on the thrust rows) must lie in
    ``[mid - half, mid + half]``; infinite bounds are clipped to 1e30 so ``mid``, ``half`` stay
    finite (:meth:`admc.DMC.step`'s feasibility test).
    """
    big = 1e30
    lo = np.clip(
        np.r_[np.full(c, constraints.u_min), np.full(c, constraints.du_min)],
        -big,
        big,
    )
    hi = np.clip(
        np.r_[np.full(c, constraints.u_max), np.full(c, constraints.du_max)],
        -big,
        big,
    )
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def build_qp(problem: DMCProblem) -> solvers.QP:
    """The QP whose minimiser is the constrained DMC move sequence :math:`\\Delta\\mathbf u`.

    Pure: builds :class:`solvers.QP` data and calls no solver. Its objective relates to eq. (15)
    as :math:`J = 2\\,\\mathrm{obj} + \\mathbf e^\\top\\mathbf e`.

    Raises
    ------
    ProblemError
        ``problem`` is not an :class:`admc.DMCProblem`, or the QP layer rejects the data (its
        message kept, the error chained).
    """
    instance("problem", problem, DMCProblem, "an admc.DMCProblem")
    G = problem.G
    P = G.T @ G + problem.r * np.eye(problem.c)
    P = 0.5 * (P + P.T)
    q = -G.T @ problem.error
    lower, upper = constraint_bounds(problem.constraints, problem.u_prev, problem.c)
    try:
        return solvers.QP(P=P, q=q, A=constraint_matrix(problem.c), l=lower, u=upper)
    except solvers.ProblemError as err:  # admc's callers see admc's exceptions only
        raise ProblemError(str(err)) from err


def violation(du: np.ndarray, constraints: Constraints, u_prev: float) -> float:
    """Largest violation of the thrust and slew bounds by the moves ``du`` (0 if none)."""
    if not np.isfinite(du).all():
        return float("inf")  # max(0.0, nan) would report a NaN sequence as feasible
    u = u_prev + np.cumsum(du)
    return float(
        max(
            0.0,
            np.max(constraints.u_min - u),
            np.max(u - constraints.u_max),
            np.max(constraints.du_min - du),
            np.max(du - constraints.du_max),
        )
    )


def active_set(du: np.ndarray, constraints: Constraints, u_prev: float, tol: float) -> np.ndarray:
    """Boolean ``(2c,)`` mask of rows at (within ``tol``) or beyond a bound.

    Thrust rows first, then slew rows.
    """
    c = du.size
    lower, upper = constraint_bounds(constraints, u_prev, c)
    rows = constraint_matrix(c) @ du
    return np.asarray((rows <= lower + tol) | (rows >= upper - tol))


def clip_moves(du: np.ndarray, constraints: Constraints, u_prev: float) -> np.ndarray:
    """Clip a move sequence to the bounds, move by move, as practitioners do.

    Each move is clipped to the slew box and then to the thrust box relative to the input
    reached so far. Where both cannot hold (the input starts outside the thrust box further than
    one slew move), the slew limit wins and the move heads towards the thrust box.
    """
    out = np.empty_like(du)
    u = u_prev
    for i, move in enumerate(du):
        lo = max(constraints.du_min, constraints.u_min - u)
        hi = min(constraints.du_max, constraints.u_max - u)
        if lo <= hi:
            step = min(max(move, lo), hi)
        else:  # thrust box out of reach within one slew move
            step = constraints.du_max if u < constraints.u_min else constraints.du_min
        out[i] = step
        u += step
    return out
