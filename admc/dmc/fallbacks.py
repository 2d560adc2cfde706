"""What a :class:`admc.DMC` applies when the QP gives no usable solution.

In order (:data:`FALLBACKS`): the previous plan shifted by one sample if it still satisfies
every bound, the closed form :math:`H\\mathbf e` of eq. (20) clipped to the bounds, and holding
the input; :func:`fallback_moves` picks one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .problem import Constraints
from .qp import clip_moves

#: A max_iter/time_limit iterate is used if it violates no bound by more than this.
ITERATE_TOL = 1e-6

#: Fallback names, in the order they are tried when the QP gives no usable solution.
FALLBACKS = ("shifted-plan", "clipped-closed-form", "hold")


def fallback_moves(
    plan: np.ndarray,
    du_unc: np.ndarray,
    violation: Callable[[np.ndarray], float],
    constraints: Constraints,
    u_prev: float,
    c: int,
) -> tuple[np.ndarray, str]:
    """The moves of the first fallback that applies, and its name (:data:`FALLBACKS`).

    Parameters
    ----------
    plan
        The last planned moves; shifted by one sample (a zero appended).
    du_unc
        The unconstrained moves :math:`H\\mathbf e` of eq. (20).
    violation
        The controller's bound check of a move sequence from ``u_prev``.
    constraints, u_prev, c
        The bounds, the input applied at :math:`k-1` and the control horizon.
    """
    shifted = np.r_[plan[1:], 0.0]
    if np.isfinite(shifted).all() and violation(shifted) <= ITERATE_TOL:
        return shifted, FALLBACKS[0]
    if np.isfinite(du_unc).all():
        return clip_moves(du_unc, constraints, u_prev), FALLBACKS[1]
    return np.zeros(c), FALLBACKS[2]
