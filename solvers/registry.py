"""Backend registry: names -> solver classes, and what works here.

Adding a backend costs one module, one line in :data:`BACKENDS` (or :data:`FAMILIES`) and one
row in :data:`solvers.tolerances.TOLERANCES`. Modules are imported lazily, so a missing native
package only removes its backends from :func:`available`.
"""

from __future__ import annotations

import functools
import importlib
from collections.abc import Callable
from typing import Any

import numpy as np

from .base import Solver
from .exceptions import QPError, SolverNotFound
from .native import quiet
from .problem import QP
from .tolerances import tolerance

#: Fixed names -> (module, class).
BACKENDS: dict[str, tuple[str, str]] = {
    "osqp": ("solvers.osqp_", "OSQPSolver"),
    "daqp": ("solvers.daqp_", "DAQPSolver"),
    "unconstrained": ("solvers.unconstrained", "UnconstrainedSolver"),
}
#: Name prefixes -> (module, class); the module's ``names()`` lists the candidate names.
FAMILIES: dict[str, tuple[str, str]] = {
    "qpsolvers": ("solvers.qpsolvers_", "QPSolversSolver"),
    "casadi": ("solvers.casadi_", "CasadiSolver"),
}


def _factory(name: str) -> Callable[..., Solver]:
    if name in BACKENDS:
        module, cls = BACKENDS[name]
    else:
        module, cls = FAMILIES[name.split(":", 1)[0]]
    return getattr(importlib.import_module(module), cls)


#: Smoke QPs with their minimisers: one-sided and infinite rows; an equality and a coupled row.
_SMOKE = (
    (
        QP(
            np.eye(2),
            -np.ones(2),
            np.array([[1.0, 1.0], [0.0, 1.0]]),
            np.array([-np.inf, -0.25]),
            np.array([1.0, np.inf]),
        ),
        [0.5, 0.5],
        [1.0, 1.0],
    ),
    (
        QP(
            np.array([[4.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]]),
            np.array([1.0, 1.0, -1.0]),
            np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]]),
            np.array([1.0, -np.inf]),
            np.array([1.0, 0.5]),
        ),
        [0.5, 0.5, 0.0],
        None,
    ),
)


def _smoke(name: str) -> bool:
    """True when the backend solves the :data:`_SMOKE` QPs without raising.

    Accuracy required: ``max(1e-4, 10 * tolerance(name))`` on ``x``.
    """
    atol = max(1e-4, 10 * tolerance(name))
    try:
        with quiet():
            for qp, x_qp, x_free in _SMOKE:
                solver = _factory(name)(name)
                solver.setup(qp)
                sol = solver.solve()
                expected = x_free if name == "unconstrained" else x_qp
                if expected is None:
                    continue
                if sol.x is None or not np.allclose(sol.x, expected, rtol=0.0, atol=atol):
                    return False
    except (QPError, ImportError, RuntimeError, ValueError, TypeError, AttributeError):
        return False
    return True


def _candidates(experimental: bool) -> list[str]:
    out = list(BACKENDS)
    for module, _cls in FAMILIES.values():
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        out.extend(mod.names(experimental=experimental))
    return out


@functools.cache
def _available(experimental: bool) -> tuple[str, ...]:
    return tuple(name for name in _candidates(experimental) if _smoke(name))


def available(experimental: bool = False) -> list[str]:
    """Backend names that work here: their module imports and a tiny QP solves (cached).

    Parameters
    ----------
    experimental
        Also list backends marked experimental (measured unreliable here: ``qpsolvers:highs``,
        ``casadi:highs``, ``casadi:proxqp``, ``casadi:qrqp``; see their modules).
    """
    return list(_available(bool(experimental)))


def get_solver(name: str, **settings: Any) -> Solver:
    """A new, not yet set-up backend.

    Parameters
    ----------
    name
        One of :func:`available` (experimental names are accepted too).
    **settings
        Backend settings, validated by the backend.

    Raises
    ------
    SolverNotFound
        Unknown or unavailable ``name``; the message lists :func:`available`.
    ProblemError
        Unknown setting name (the message lists the allowed ones) or a bad value.
    """
    if not isinstance(name, str) or name not in _available(True):
        raise SolverNotFound(
            f"unknown or unavailable solver {name!r}; available here: {available()}"
        )
    return _factory(name)(name, **settings)
