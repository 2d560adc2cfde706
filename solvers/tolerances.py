"""Comparison tolerances of the backends: how close a backend's answer is to the exact one.

Read by :meth:`solvers.base.Solver._feasibility_tolerance` at setup and by the registry's smoke
test (:func:`solvers.registry.available`); a new backend adds one row to :data:`TOLERANCES`.
"""

from __future__ import annotations

from .exceptions import SolverNotFound

#: Recommended tolerance when comparing a backend's ``x`` and objective with an exact reference
#: on well-scaled problems (data of order 1, P's eigenvalues >= 0.1): what the default settings
#: deliver, measured on 6000 random QPs (max errors seen: osqp 3e-6, clarabel 1e-6, scs 2e-6,
#: piqp 2e-7, active-set solvers at the 1e-13 level of their KKT residuals). Experimental rows
#: are nominal. ``"<family>:*"`` rows cover names not listed.
TOLERANCES: dict[str, float] = {
    "osqp": 1e-5,
    "daqp": 1e-9,
    "unconstrained": 1e-9,
    "qpsolvers:clarabel": 1e-5,
    "qpsolvers:daqp": 1e-9,
    "qpsolvers:highs": 1e-5,
    "qpsolvers:osqp": 1e-5,
    "qpsolvers:scs": 1e-5,
    "casadi:daqp": 1e-9,
    "casadi:highs": 1e-5,
    "casadi:osqp": 1e-5,
    "casadi:piqp": 1e-6,
    "casadi:qpoases": 1e-9,
    "casadi:qrqp": 1e-9,
    "casadi:proxqp": 1e-3,
    "qpsolvers:*": 1e-4,
    "casadi:*": 1e-4,
}


def tolerance(name: str) -> float:
    """The comparison tolerance of a backend name (:data:`TOLERANCES`, then its family row)."""
    if name in TOLERANCES:
        return TOLERANCES[name]
    family = name.split(":", 1)[0] + ":*"
    if family in TOLERANCES:
        return TOLERANCES[family]
    raise SolverNotFound(f"no tolerance for {name!r}; known: {sorted(TOLERANCES)}")
