"""The "unconstrained" backend: ``P x = -q``, ignoring ``l <= A x <= u``.

A reference and a fallback, not a QP solver: the constraints are kept only to report
``primal_residual``, so a caller sees how far the unconstrained minimiser violates them.

``P`` is factorised once per setup or ``P`` update: Cholesky when ``P`` is positive definite,
otherwise an eigendecomposition. For a singular ``P`` the minimiser exists iff ``q`` is in the
range of ``P``; then the minimum-norm one is returned (``optimal``), else the objective is
unbounded below (``dual_infeasible``, ``x = None``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from time import perf_counter
from typing import Any

import numpy as np
import scipy.linalg as sla

from ._settings import build_settings, require_float
from .base import Solver
from .exceptions import SolverError
from .solution import QPSolution, Status


@dataclass(frozen=True)
class UnconstrainedSettings:
    """Settings of :class:`UnconstrainedSolver`.

    Attributes
    ----------
    rank_rtol
        Eigenvalues below ``rank_rtol * max(1, max |eig|)`` count as zero when ``P`` is not
        positive definite.
    range_rtol
        ``q`` is in the range of ``P`` when ``|P x + q|_inf <= range_rtol * max(1, |q|_inf)``.
    """

    rank_rtol: float = 1e-10
    range_rtol: float = 1e-9

    def __post_init__(self) -> None:
        require_float("rank_rtol", self.rank_rtol, 0.0)
        require_float("range_rtol", self.range_rtol, 0.0)


class UnconstrainedSolver(Solver):
    """Minimiser of ``½ x'Px + q'x`` with the constraints ignored (``"unconstrained"``).

    Parameters
    ----------
    name
        Registry name (``"unconstrained"``).
    **settings
        See :class:`UnconstrainedSettings`.
    """

    def __init__(self, name: str = "unconstrained", **settings: Any) -> None:
        super().__init__(name)
        self.settings = build_settings(UnconstrainedSettings, settings, name)

    def _feasibility_tolerance(self) -> float:
        """Infinite: the constraints are ignored by definition, only reported."""
        return math.inf

    def _factor(self, P: np.ndarray) -> None:
        try:
            self._cho: Any = sla.cho_factor(P, lower=True, check_finite=False)
            self._pinv = None
            return
        except (np.linalg.LinAlgError, sla.LinAlgError):
            self._cho = None
        w, V = np.linalg.eigh(P)
        keep = w > self.settings.rank_rtol * max(1.0, float(np.abs(w).max(initial=0.0)))
        self._pinv = (V[:, keep] / w[keep]) @ V[:, keep].T

    def _setup_native(self) -> None:
        self._factor(self._P)

    def _update_native(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        if P is not None:
            self._factor(P)

    def solve(self) -> QPSolution:
        """``x = -P⁻¹ q`` (or the minimum-norm minimiser); see :class:`~solvers.base.Solver`."""
        if not self._ready:
            raise SolverError(f"{self.name}: solve() called before setup(qp)")
        t0 = perf_counter()
        q = self._q
        x: np.ndarray | None
        if self._cho is not None:
            x = sla.cho_solve(self._cho, -q, check_finite=False)
        else:
            x = -(self._pinv @ q)
        # P x = -q checked on every answer: a Cholesky of a nearly singular P (r = 1e-300
        # next to entries of order 1) returns garbage or overflow without a word
        with np.errstate(all="ignore"):
            px = self._P @ x
            gap = float(np.abs(px + q).max(initial=0.0))
            size = float(np.abs(self._P).max(initial=0.0)) * float(np.abs(x).max(initial=0.0))
            scale = max(1.0, float(np.abs(q).max(initial=0.0)), size)  # |P||x| bounds rounding
        if math.isfinite(gap) and gap <= self.settings.range_rtol * scale:
            status = Status.OPTIMAL
        elif self._cho is None and math.isfinite(gap):
            x, status = None, Status.DUAL_INFEASIBLE  # q is not in the range of P
        else:
            x, status = None, Status.ERROR  # the factorisation could not resolve P x = -q
        elapsed = perf_counter() - t0
        extras = {
            "factorization": "cholesky" if self._cho is not None else "eigh",
            "stationarity": gap,
        }
        return self._solution(x, status, None, 0, elapsed, extras)
