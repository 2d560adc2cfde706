"""Native status vocabularies mapped onto :class:`~solvers.solution.Status`, by name.

Kept free of native imports so that the qpsolvers and CasADi backends can map DAQP's exit flags
or a status string without importing the native package themselves.
"""

from __future__ import annotations

import re

from .solution import Status

#: DAQP exit flag (``daqp.h``, ``DAQP_EXIT_*``) -> (name without the prefix, :class:`Status`).
DAQP_EXITFLAGS: dict[int, tuple[str, Status]] = {
    2: ("SOFT_OPTIMAL", Status.OPTIMAL_INACCURATE),  # soft constraints violated (none set here)
    1: ("OPTIMAL", Status.OPTIMAL),
    -1: ("INFEASIBLE", Status.PRIMAL_INFEASIBLE),
    -2: ("CYCLE", Status.ERROR),
    -3: ("UNBOUNDED", Status.DUAL_INFEASIBLE),
    -4: ("ITERLIMIT", Status.MAX_ITER),
    -5: ("NONCONVEX", Status.ERROR),  # P is checked PSD before: this is a numerical failure
    -6: ("OVERDETERMINED_INITIAL", Status.ERROR),
    -7: ("TIMELIMIT", Status.TIME_LIMIT),
    -8: ("UNSUPPORTED", Status.ERROR),
}

#: Statuses whose ``x`` is an iterate worth returning (if finite).
KEEPS_X = frozenset((Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.MAX_ITER, Status.TIME_LIMIT))

_CAMEL = re.compile(r"(?<=[a-z])(?=[A-Z])")
_EXACT_OPTIMAL = frozenset(
    ("solved", "optimal", "success", "successful return.", "successful return", "proxqp solved")
)


def daqp_status(exitflag: int) -> tuple[Status, str]:
    """``(status, name)`` of a DAQP exit flag; unknown flags are ``ERROR``."""
    name, status = DAQP_EXITFLAGS.get(int(exitflag), ("UNKNOWN", Status.ERROR))
    return status, name


def classify(text: object) -> Status | None:
    """Map a native status *string* onto :class:`Status` by its words, ``None`` if unknown.

    Handles the vocabularies met here: OSQP ("primal infeasible inaccurate"), Clarabel
    ("AlmostDualInfeasible", "MaxIterations"), SCS ("solved (inaccurate - ...)"), HiGHS
    ("Infeasible", "Unbounded", "Time limit reached"), qpOASES ("Initial QP could not be
    solved due to infeasibility!"), PIQP and ProxQP ("max iterations reached").
    """
    if text is None:
        return None
    t = _CAMEL.sub(" ", str(text)).lower().replace("_", " ").strip()
    if "infeasible or unbounded" in t or "unbounded or infeasible" in t:
        return Status.ERROR  # ambiguous: neither certificate
    if "dual infeasib" in t or "unbounded" in t:
        return Status.DUAL_INFEASIBLE
    if "infeasib" in t:
        return Status.PRIMAL_INFEASIBLE
    if "solved" in t and ("inaccurate" in t or "almost" in t):
        return Status.OPTIMAL_INACCURATE
    if "time" in t and ("limit" in t or "max" in t):
        return Status.TIME_LIMIT
    if (
        ("max" in t and "iter" in t)
        or "iteration limit" in t
        or "nwsr" in t
        or ("working set recalculations" in t)
    ):
        return Status.MAX_ITER
    if t in _EXACT_OPTIMAL:
        return Status.OPTIMAL
    return None
