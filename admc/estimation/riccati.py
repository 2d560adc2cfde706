r"""The vertical filter's discrete Riccati equation, by the structure-preserving doubling
algorithm, in scalar arithmetic that C repeats operation for operation.

The steady-state Kalman filter of :class:`admc.estimation.vertical.VerticalKalman` needs the
prior covariance :math:`P` solving the filter's DARE

.. math::

    P = A P A^\top - A P C^\top (C P C^\top + r)^{-1} C P A^\top + Q,

with :math:`C = [1, 0, 0]` (the altimeter reads the altitude), :math:`Q =
\mathrm{diag}(q_0, q_1, q_2)` and :math:`r = \sigma_y^2`. It is the control DARE of
:math:`(A^\top, C^\top)`, which the doubling algorithm of Chu, Fan & Lin (2005) and Lin & Xu
(2006, "Convergence analysis of structure-preserving doubling algorithms for Riccati-type
matrix equations", SIAM J. Matrix Anal. Appl. 28(1)) solves by

.. math::

    A_0 = A^\top,\quad G_0 = C^\top r^{-1} C,\quad H_0 = Q,\qquad W_k = I + G_k H_k,

    A_{k+1} = A_k W_k^{-1} A_k,\quad G_{k+1} = G_k + A_k W_k^{-1} G_k A_k^\top,\quad
    H_{k+1} = H_k + A_k^\top H_k W_k^{-1} A_k,

:math:`H_k \to P` quadratically where the filter's closed loop is stable (after about
:math:`\log_2` of the closed loop's time constant in samples, plus a few: measured 13-15
iterations at :math:`dt = 10^{-4}`, 8-10 at 25 ms). Each :math:`W_k` has its eigenvalues at
or above 1 (:math:`G_k, H_k \succeq 0`), so Gaussian elimination with partial pivoting solves
it safely.

Why not SciPy's ``solve_discrete_are``: the default ADMC refreshes its filter inside the C step
(``admc_adapt_design``, admc/codegen/c/admc_adapt.c), which must equal the Python ADMC bitwise.
This module is written as that C is: the same loops, the same order of every sum (no
``numpy``), so compiled with ``-ffp-contract=off`` the two give the same bits; SciPy's
Schur-based solver is the independent reference in the tests (tests/test_riccati.py).
"""

from __future__ import annotations

import math

#: The iterations after which the doubling gives up (None): the designs of the toolkit's range
#: take 7-15 (dt 0.05 s to 1e-4 s).
MAX_ITERATIONS = 100
#: Converged when no entry of :math:`H` moved by more than this, relative to its largest.
TOLERANCE = 1e-14

Matrix = list[list[float]]


def filter_riccati(A: Matrix, q: tuple[float, float, float], r: float) -> Matrix | None:
    r"""The prior covariance :math:`P` of the filter DARE above (3 states, the first measured).

    Parameters
    ----------
    A
        :math:`A`, 3 × 3 (rows).
    q
        The diagonal of :math:`Q` (each >= 0).
    r
        :math:`r = \sigma_y^2 > 0`.

    Returns
    -------
    The symmetric :math:`P` (rows), or ``None`` when the doubling does not converge to a
    finite solution within :data:`MAX_ITERATIONS` (no filter for this model). Never raises.
    """
    a = [[A[j][i] for j in range(3)] for i in range(3)]  # A_0 = A^T
    g = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    g[0][0] = 1.0 / r
    h = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    for i in range(3):
        h[i][i] = q[i]
    for _ in range(MAX_ITERATIONS):
        # W = I + G H, and [M1 | M2] = W^{-1} [A | G]
        w = [[0.0] * 9 for _ in range(3)]
        for i in range(3):
            for j in range(3):
                s = 0.0
                for k in range(3):
                    s += g[i][k] * h[k][j]
                w[i][j] = s + 1.0 if i == j else s
            for j in range(3):
                w[i][3 + j] = a[i][j]
                w[i][6 + j] = g[i][j]
        if not _solve3(w):
            return None
        m1 = [[w[i][3 + j] for j in range(3)] for i in range(3)]
        m2 = [[w[i][6 + j] for j in range(3)] for i in range(3)]
        a_next = _mul(a, m1)
        g_next = _sym_add(g, _mul(_mul(a, m2), _transpose(a)))
        h_next = _sym_add(h, _mul(_mul(_transpose(a), h), m1))
        change = 0.0
        size = 0.0
        for i in range(3):
            for j in range(3):
                d = abs(h_next[i][j] - h[i][j])
                if d > change:
                    change = d
                e = abs(h_next[i][j])
                if not e < math.inf:  # NaN or inf: no solution
                    return None
                if e > size:
                    size = e
        a, g, h = a_next, g_next, h_next
        if change <= TOLERANCE * size:
            return h
    return None


def _solve3(w: Matrix) -> bool:
    """Gaussian elimination with partial pivoting on the 3 × 9 ``w = [W | B]`` in place:
    ``w[:, 3:]`` becomes :math:`W^{-1} B`. False where a pivot is zero or not finite."""
    for col in range(3):
        pivot = col
        for i in range(col + 1, 3):
            if abs(w[i][col]) > abs(w[pivot][col]):
                pivot = i
        if pivot != col:
            w[col], w[pivot] = w[pivot], w[col]
        p = w[col][col]
        if not (p != 0.0 and math.isfinite(p)):
            return False
        for i in range(col + 1, 3):
            f = w[i][col] / p
            for j in range(col, 9):
                w[i][j] = w[i][j] - f * w[col][j]
    for col in range(2, -1, -1):
        p = w[col][col]
        for j in range(3, 9):
            s = w[col][j]
            for k in range(col + 1, 3):
                s = s - w[col][k] * w[k][j]
            w[col][j] = s / p
    return True


def _mul(x: Matrix, y: Matrix) -> Matrix:
    out = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += x[i][k] * y[k][j]
            out[i][j] = s
    return out


def _transpose(x: Matrix) -> Matrix:
    return [[x[j][i] for j in range(3)] for i in range(3)]


def _sym_add(x: Matrix, y: Matrix) -> Matrix:
    """:math:`X + (Y + Y^\\top)/2` (the update kept exactly symmetric)."""
    out = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    for i in range(3):
        for j in range(3):
            out[i][j] = x[i][j] + 0.5 * (y[i][j] + y[j][i])
    return out
