"""Solver-independent results: :class:`Status` and :class:`QPSolution`."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np


class Status(str, Enum):  # noqa: UP042 - str mix-in kept: its behaviour is part of the API
    """One status vocabulary for every backend.

    Backends map their native statuses to these *by name* (OSQP renumbered its codes between
    0.6 and 1.x, so numbers are never compared).
    """

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    MAX_ITER = "max_iter"
    TIME_LIMIT = "time_limit"
    ERROR = "error"

    @property
    def is_optimal(self) -> bool:
        """True for ``OPTIMAL`` and ``OPTIMAL_INACCURATE``."""
        return self in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE)

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, slots=True)
class QPSolution:
    """What a backend returns from :meth:`solve`.

    Attributes
    ----------
    x
        Primal solution of shape ``(n,)``, or ``None`` when the backend has no usable iterate
        (infeasible, OSQP's 2.14e9 "no solution" value, non-finite output). For ``MAX_ITER`` and
        ``TIME_LIMIT`` a finite last iterate is kept: check ``status`` before trusting it.
    status
        One of :class:`Status`.
    y
        Multipliers of ``l <= A x <= u`` in OSQP's sign convention (positive where the upper
        bound is active, negative where the lower one is), or ``None`` if unavailable.
    iterations
        Iterations the backend reports (0 where it has no such notion).
    objective
        ``0.5 x'Px + q'x`` at ``x`` (``nan`` when ``x`` is ``None``).
    primal_residual
        ``max(0, max(l - A x, A x - u))`` at ``x`` (``nan`` when ``x`` is ``None``).
    setup_time, solve_time
        Seconds spent in the last setup/update and in the solve itself.
    solver
        Backend name as passed to :func:`solvers.get_solver`.
    extras
        Backend-specific information (native status string, rho, polish status...).
    """

    x: np.ndarray | None
    status: Status
    solver: str
    y: np.ndarray | None = None
    iterations: int = 0
    objective: float = float("nan")
    primal_residual: float = float("nan")
    setup_time: float = 0.0
    solve_time: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        """True when the status is optimal (possibly inaccurate) and ``x`` is usable."""
        return self.x is not None and self.status.is_optimal
