"""Poles of the estimated ARX model and their distance to the nominal poles (the supervisor's
signal in §4: "switching models based on value of the parameters (poles in this case)")."""

from __future__ import annotations

import cmath
import math

import numpy as np


def polynomial_roots(a: list[float]) -> np.ndarray:
    """Roots of :math:`z^n + a_1 z^{n-1} + \\dots + a_n` (the poles of :math:`A(z)`).

    Closed form for orders 1 and 2 (the paper's model; ``numpy.roots`` costs ~15 µs a call),
    ``numpy.roots`` above.
    """
    return np.array(_roots_list(list(a)), dtype=complex)


def _roots_list(a: list[float]) -> list[complex]:
    """:func:`polynomial_roots` as a list (the supervisor's per-sample path: no array)."""
    if len(a) == 0:
        return []
    if len(a) == 1:
        return [complex(-a[0])]
    if len(a) == 2:
        half = -0.5 * a[0]
        root = cmath.sqrt(half * half - a[1])
        return [half + root, half - root]
    return [complex(z) for z in np.roots(np.r_[1.0, a])]


def _hausdorff(p: list[complex], q: list[complex]) -> float:
    """:func:`pole_distance` on lists (the supervisor's per-sample path)."""
    if not p or not q:
        return 0.0 if len(p) == len(q) else math.inf
    worst = 0.0
    for a, b in ((p, q), (q, p)):
        for x in a:
            nearest = math.inf
            for z in b:
                dist = abs(x - z)
                if dist < nearest:
                    nearest = dist
            if nearest > worst or nearest != nearest:  # NaN propagates
                worst = nearest
    return worst


def pole_distance(poles: np.ndarray, reference: np.ndarray) -> float:
    """Hausdorff distance between two pole sets in the complex plane.

    .. math:: d = \\max\\big(\\max_i \\min_j |p_i - q_j|,\\; \\max_j \\min_i |p_i - q_j|\\big)

    Zero iff the sets coincide; invariant to ordering, so no pole matching is needed.
    """
    p = np.asarray(poles, dtype=complex).ravel().tolist()
    q = np.asarray(reference, dtype=complex).ravel().tolist()
    return _hausdorff(p, q)
