"""The QP in OSQP form and its validation.

.. math::

    \\min_x \\tfrac12 x^\\top P x + q^\\top x \\quad \\text{s.t.} \\quad l \\le A x \\le u
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .exceptions import ProblemError

#: Relative tolerance on ``|P - P'|`` and on the most negative eigenvalue of ``P``.
SYMMETRY_RTOL = 1e-10
PSD_RTOL = 1e-9


def _as_float_array(name: str, value: object, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: cannot be read as a float64 array ({err})") from err
    if ndim == 1 and arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != ndim:
        raise ProblemError(f"{name}: expected a {ndim}-d array, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def check_bounds(l: np.ndarray, u: np.ndarray, m: int, prefix: str = "") -> None:  # noqa: E741
    """Raise :class:`ProblemError` unless ``l``, ``u`` are valid bounds for ``m`` rows.

    Valid means shape ``(m,)``, no NaN, ``+inf`` never in ``l``, ``-inf`` never in ``u``, and
    ``l <= u`` element-wise. Backends call this before every ``update`` because OSQP silently
    ignores an update with ``l > u`` (see PITFALLS).
    """
    if l.shape != (m,):
        raise ProblemError(f"{prefix}l: expected shape ({m},), got {l.shape}")
    if u.shape != (m,):
        raise ProblemError(f"{prefix}u: expected shape ({m},), got {u.shape}")
    if np.isnan(l).any():
        raise ProblemError(f"{prefix}l: contains NaN")
    if np.isnan(u).any():
        raise ProblemError(f"{prefix}u: contains NaN")
    if np.isposinf(l).any():
        raise ProblemError(f"{prefix}l: +inf is not a lower bound (only -inf may be infinite)")
    if np.isneginf(u).any():
        raise ProblemError(f"{prefix}u: -inf is not an upper bound (only +inf may be infinite)")
    bad = np.flatnonzero(l > u)
    if bad.size:
        i = int(bad[0])
        raise ProblemError(
            f"{prefix}l > u at row {i}: l[{i}]={float(l[i])!r} > u[{i}]={float(u[i])!r}"
        )


def check_hessian(P: np.ndarray, n: int, prefix: str = "") -> None:
    """Raise :class:`ProblemError` unless ``P`` is finite, ``(n, n)``, symmetric and PSD."""
    if P.shape != (n, n):
        raise ProblemError(f"{prefix}P: expected shape ({n}, {n}), got {P.shape}")
    if not np.isfinite(P).all():
        raise ProblemError(f"{prefix}P: contains non-finite values")
    scale = max(1.0, float(np.abs(P).max(initial=0.0)))
    asym = float(np.abs(P - P.T).max(initial=0.0))
    if asym > SYMMETRY_RTOL * scale:
        if not np.tril(P, -1).any():  # OSQP's convention: only the upper triangle is stored
            raise ProblemError(
                f"{prefix}P: not symmetric (max |P - P'| = {asym:.3g}): it holds only its "
                "upper triangle (OSQP's convention); give the full symmetric P, "
                "P + P.T - diag(diag(P))"
            )
        raise ProblemError(f"{prefix}P: not symmetric (max |P - P'| = {asym:.3g})")
    if n:
        lam_min = float(np.linalg.eigvalsh(P).min())
        if lam_min < -PSD_RTOL * scale:
            raise ProblemError(
                f"{prefix}P: not positive semidefinite (smallest eigenvalue {lam_min:.3g})"
            )


@dataclass(frozen=True)
class QP:
    """A convex QP ``min ½x'Px + q'x  s.t.  l <= Ax <= u`` with dense data.

    Parameters
    ----------
    P
        ``(n, n)`` symmetric positive semidefinite Hessian (symmetry within
        ``SYMMETRY_RTOL`` and eigenvalues above ``-PSD_RTOL`` relative to ``max |P|``).
        The *full* matrix: an upper triangle alone (OSQP's own convention) is rejected with
        a message that says so, never symmetrised silently (a triangular ``P`` may as well be
        a mistake; ``P + P.T - np.diag(np.diag(P))`` makes the full one).
    q
        ``(n,)`` linear term.
    A
        ``(m, n)`` constraint matrix; ``m`` may be 0.
    l, u
        ``(m,)`` bounds; ``-inf`` allowed in ``l`` and ``+inf`` in ``u`` only.

    All arrays are copied to read-only float64 arrays; every check runs on construction and
    raises :class:`~solvers.exceptions.ProblemError` naming the field.
    """

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    l: np.ndarray  # noqa: E741
    u: np.ndarray

    def __post_init__(self) -> None:
        P = _as_float_array("P", self.P, 2)
        q = _as_float_array("q", self.q, 1)
        n = q.shape[0]
        A = _as_float_array("A", self.A, 2) if np.size(self.A) else np.zeros((0, n))
        l = _as_float_array("l", self.l, 1) if np.size(self.l) else np.zeros(0)  # noqa: E741
        u = _as_float_array("u", self.u, 1) if np.size(self.u) else np.zeros(0)
        if n == 0:
            raise ProblemError("q: the QP has no variables")
        if not np.isfinite(q).all():
            raise ProblemError("q: contains non-finite values")
        check_hessian(P, n)
        if A.shape[1] != n:
            raise ProblemError(f"A: expected {n} columns, got shape {A.shape}")
        if not np.isfinite(A).all():
            raise ProblemError("A: contains non-finite values")
        check_bounds(l, u, A.shape[0])
        for name, arr in (("P", P), ("q", q), ("A", A), ("l", l), ("u", u)):
            object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.shape[0])

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])

    def objective(self, x: np.ndarray) -> float:
        """``½ x'Px + q'x``."""
        return float(0.5 * x @ self.P @ x + self.q @ x)

    def primal_residual(self, x: np.ndarray) -> float:
        """Largest bound violation ``max(0, l - Ax, Ax - u)``."""
        if self.m == 0:
            return 0.0
        ax = self.A @ x
        return float(max(0.0, np.max(self.l - ax), np.max(ax - self.u)))
