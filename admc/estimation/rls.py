"""Recursive least squares with exponential forgetting and a bounded covariance (paper §3.1).

The paper estimates the ARX parameters of eqs. (3)-(7) online from the regressor form, eq. (8),

.. math::

    y(i) = \\varphi^\\top(i)\\,\\theta ,

by RLS, eqs. (9)-(11), minimising the exponentially weighted cost of eq. (12). With the prior of
eqs. (13)-(14), :math:`\\hat\\theta(0) = \\theta_0`, :math:`P(0) = \\rho I`, the estimate after
:math:`k` samples is exactly

.. math::

    \\hat\\theta_k = \\arg\\min_\\theta \\sum_{i=1}^{k} \\lambda^{k-i}
        \\bigl(y_i - \\varphi_i^\\top\\theta\\bigr)^2
        + \\lambda^k (\\theta - \\theta_0)^\\top P_0^{-1} (\\theta - \\theta_0),
    \\qquad
    P_k = \\Bigl(\\sum_{i=1}^{k} \\lambda^{k-i}\\varphi_i\\varphi_i^\\top
        + \\lambda^k P_0^{-1}\\Bigr)^{-1},

which is what the tests check against. Each step forgets first, then applies the paper's
eq. (10) to the forgotten covariance; this is the same as the textbook forgetting-factor form
:math:`P^+ = [P - P\\varphi\\varphi^\\top P/(\\lambda + \\varphi^\\top P\\varphi)]/\\lambda`:

.. math::

    \\varepsilon &= y - \\varphi^\\top\\hat\\theta                                  && (11) \\\\
    \\bar P &= P / \\lambda_k, \\qquad
        \\lambda_k = \\min\\bigl(1, \\max(\\lambda, \\operatorname{tr}P / T_{\\max})\\bigr) \\\\
    K &= \\bar P\\varphi / (1 + \\varphi^\\top\\bar P\\varphi) \\\\
    P^+ &= \\bar P - K\\varphi^\\top\\bar P                                      && (10) \\\\
    \\hat\\theta^+ &= \\hat\\theta + P^+\\varphi\\,\\varepsilon = \\hat\\theta + K\\varepsilon
        && (9)

:math:`P` is never formed in the update: it is kept as :math:`P = U D U^\\top` (unit upper
triangular :math:`U`, diagonal :math:`D > 0`) and updated by Bierman's UD algorithm (Bierman,
*Factorization Methods for Discrete Sequential Estimation*, 1977), which computes the new
:math:`D` by ratios of positive numbers, without the cancellation in
:math:`\\bar P - K\\varphi^\\top\\bar P`. With :math:`P(0) = 10^6 I` that cancellation costs
the dense (even Joseph) form up to ~1e-9 relative accuracy; the UD form stays at ~1e-13, and
:math:`P` is positive definite by construction.

Safeguard (see ``docs/rls.md``): forgetting is reduced just enough that
:math:`\\operatorname{tr}P \\le T_{\\max}` (``trace_max``). While the data excites every direction
:math:`P` shrinks, :math:`\\lambda_k = \\lambda` and the estimate is the exact weighted least
squares above; under no or one-directional excitation (hover) the textbook update winds
:math:`P` up as :math:`\\lambda^{-k}` until it overflows, whereas here it stops at the bound.
Non-finite samples are rejected (counted in :attr:`RLS.n_rejected`) and leave the state as it was.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import MAX_MAGNITUDE, integer, real, vector
from ..exceptions import ProblemError

__all__ = [
    "PAPER_ARX_THETA0",
    "PAPER_LAMBDA",
    "PAPER_RHO",
    "RLS",
]

#: Forgetting factor tuned in the paper (§3.1).
PAPER_LAMBDA = 0.97
#: Initial covariance scale tuned in the paper, :math:`P(0) = \rho I`, eq. (14).
PAPER_RHO = 1e6
#: Initial estimate of :math:`\theta = [a_1, a_2, b_1]` used in the paper: "initial estimates = 1
#: for the poles (a1 and a2 parameters)"; :math:`b_1` is not stated, so it keeps eq. (13)'s 0.
PAPER_ARX_THETA0 = (1.0, 1.0, 0.0)
#: Default ``trace_max`` is ``n_params * max(TRACE_MAX_FACTOR * rho / lam, TRACE_MAX_FLOOR)``.
TRACE_MAX_FACTOR = 10.0
#: Per-parameter floor of the default ``trace_max``: ten times the paper's :math:`\rho`. Under
#: excitation :math:`P \approx (1-\lambda) R_\varphi^{-1}` with :math:`R_\varphi =
#: E[\varphi\varphi^\top]`, independent of :math:`\rho`, so a bound tied to :math:`\rho` alone
#: would be hit for small :math:`\rho`.
TRACE_MAX_FLOOR = 10.0 * PAPER_RHO

FloatArray = NDArray[np.float64]
#: An accepted estimate has :math:`\lVert\hat\theta\rVert_2 <` ``MAX_MAGNITUDE``.
_MAX_NORM2 = MAX_MAGNITUDE * MAX_MAGNITUDE


#: The largest number of parameters (or ARX order) accepted: the update is O(n²) Python.
#: ``admc.models.arx.MAX_PARAMS`` is the same bound for the regressors (not imported from there:
#: this module loads neither CasADi nor SciPy).
MAX_PARAMS = 10_000


def _positive_int(name: str, value: object, minimum: int) -> int:
    return integer(name, value, low=minimum, high=MAX_PARAMS)


def _real(name: str, value: object) -> float:
    return real(name, value, allow_inf=True)


def _vector(name: str, value: ArrayLike, n: int) -> FloatArray:
    return np.array(vector(name, value, length=n, max_abs=MAX_MAGNITUDE))


_BIERMAN: dict[int, Callable[..., tuple[list[float], list[float], list[float], float, float]]] = {}


def _bierman(n: int) -> Callable[..., tuple[list[float], list[float], list[float], float, float]]:
    """Bierman's UD measurement update for ``n`` parameters as straight-line Python.

    ``f(U, d, theta, h, y, inv_lam) -> (U+, d+, theta+, alpha, tr P+)`` with :math:`P = UDU^\\top`
    (``U`` unit upper triangular, row-major flat list; ``d`` the diagonal of :math:`D`) forgotten
    by ``inv_lam`` first; the loops of the textbook algorithm (f = U'h, v = D f,
    alpha_j = 1 + sum_{i<=j} f_i v_i, the gain b / alpha) are unrolled once per ``n`` and
    compiled, which makes the update about three times faster than the loops for n ~ 3.
    """
    fn = _BIERMAN.get(n)
    if fn is not None:
        return fn
    L: list[str] = ["def _update(U, d, th, h, y, inv_lam):"]
    L += [f"    h{i} = h[{i}]" for i in range(n)]
    L += [f"    d{j} = d[{j}] * inv_lam" for j in range(n)]
    L += [f"    u{i}_{j} = U[{i * n + j}]" for j in range(n) for i in range(j)]
    for j in range(n):  # f = U' h
        L.append(f"    f{j} = h{j}" + "".join(f" + u{i}_{j} * h{i}" for i in range(j)))
    L.append("    a = 1.0")
    for j in range(n):
        L.append(f"    v{j} = d{j} * f{j}")
        L.append(f"    an = a + f{j} * v{j}")
        L.append(f"    d{j} *= a / an")
        if j:
            L.append(f"    pj = -f{j} / a")
        for i in range(j):
            L.append(f"    w = u{i}_{j}")
            L.append(f"    u{i}_{j} = w + b{i} * pj")
            L.append(f"    b{i} += w * v{j}")
        L.append(f"    b{j} = v{j}")
        L.append("    a = an")
    L.append("    g = (y" + "".join(f" - h{i} * th[{i}]" for i in range(n)) + ") / a")
    L.append("    th_new = [" + ", ".join(f"th[{i}] + b{i} * g" for i in range(n)) + "]")
    terms = []
    for j in range(n):
        col = "".join(f" + u{i}_{j} * u{i}_{j}" for i in range(j))
        terms.append(f"d{j} * (1.0{col})" if col else f"d{j}")
    L.append("    tr = " + " + ".join(terms))
    flat = [
        ("1.0" if i == j else f"u{i}_{j}" if i < j else "0.0") for i in range(n) for j in range(n)
    ]
    L.append("    U_new = [" + ", ".join(flat) + "]")
    L.append("    d_new = [" + ", ".join(f"d{j}" for j in range(n)) + "]")
    L.append("    return U_new, d_new, th_new, a, tr")
    namespace: dict[str, object] = {}
    exec(compile("\n".join(L), f"<bierman n={n}>", "exec"), namespace)
    fn = namespace["_update"]  # type: ignore[assignment]
    _BIERMAN[n] = fn  # type: ignore[assignment]
    return fn  # type: ignore[return-value]


class RLS:
    """Recursive least squares with forgetting factor and a bounded covariance trace.

    Parameters
    ----------
    n_params
        Number of parameters :math:`n`, the length of :math:`\\theta` and :math:`\\varphi`.
    lam
        Forgetting factor :math:`\\lambda \\in (0, 1]` of eq. (12); the paper tunes 0.97.
        :math:`\\lambda = 1` is ordinary (growing-memory) RLS, the paper's eq. (10) verbatim.
    rho
        :math:`\\rho > 0` of eq. (14), :math:`P(0) = \\rho I`; the paper tunes :math:`10^6`.
    theta0
        :math:`\\hat\\theta(0)`, shape ``(n,)``; zeros by default, eq. (13). Entries must have
        magnitude below :data:`admc._validate.MAX_MAGNITUDE` (1e100), and an update whose
        estimate's norm would reach that bound is rejected (:attr:`n_rejected`), so that no sum or
        product of the estimate can overflow downstream (pole and gain computations).
    trace_max
        Bound :math:`T_{\\max}` on :math:`\\operatorname{tr} P`, at least
        :math:`\\operatorname{tr}P(0) = n\\rho`. The default,
        :math:`n \\max(10\\rho/\\lambda,\\ 10^7)`, is above :math:`\\operatorname{tr}P(0)/\\lambda`
        and above the steady state :math:`(1-\\lambda)\\operatorname{tr}R_\\varphi^{-1}` of
        exciting data of RMS :math:`\\gtrsim 10^{-4}`, so it is not reached while every
        direction is excited and the estimate then equals the weighted least squares of the
        module docstring. ``math.inf`` disables the safeguard (textbook RLS, for comparisons
        only: under hover it overflows and every later sample is rejected).

    Notes
    -----
    Exactness holds at step :math:`k` as long as :math:`\\operatorname{tr}P_{j} \\le
    \\lambda T_{\\max}` for every earlier step :math:`j`; :attr:`n_bounded` counts the steps where
    the bound was active (it is 0 whenever the estimate is exact). :attr:`theta` and
    :attr:`P` are read-only snapshots: an update builds new arrays and never mutates them.
    The update is scalar Python arithmetic, :math:`O(n^2)`, meant for small :math:`n` (ARX
    models); about 5 µs for :math:`n = 3`.
    """

    __slots__ = (
        "_P",
        "_U",
        "_d",
        "_lam",
        "_n",
        "_n_bounded",
        "_n_rejected",
        "_n_updates",
        "_rho",
        "_theta",
        "_theta_list",
        "_trace",
        "_trace_max",
    )

    def __init__(
        self,
        n_params: int,
        lam: float = PAPER_LAMBDA,
        rho: float = PAPER_RHO,
        theta0: ArrayLike | None = None,
        *,
        trace_max: float | None = None,
    ) -> None:
        n = _positive_int("n_params", n_params, 1)
        lam_f = _real("lam", lam)
        if not (0.0 < lam_f <= 1.0):
            raise ProblemError(f"lam: forgetting factor must lie in (0, 1], got {lam!r}")
        rho_f = real("rho", rho, low=0.0, low_open=True, max_abs=MAX_MAGNITUDE)
        theta = np.zeros(n) if theta0 is None else _vector("theta0", theta0, n)
        trace0 = n * rho_f
        if not math.isfinite(trace0):
            raise ProblemError(f"rho: tr(P(0)) = n_params*rho overflows ({trace0!r})")
        if trace_max is None:
            tmax = n * max(TRACE_MAX_FACTOR * rho_f / lam_f, TRACE_MAX_FLOOR)
        else:
            tmax = _real("trace_max", trace_max)
            if math.isnan(tmax) or tmax < trace0:
                raise ProblemError(
                    f"trace_max: must be >= tr(P(0)) = n_params*rho = {trace0:.6g} "
                    f"(or math.inf), got {trace_max!r}"
                )
        self._n = n
        self._lam = lam_f
        self._rho = rho_f
        self._trace_max = tmax
        # P = U D U' with U unit upper triangular, stored row-major as a flat list of n*n
        # Python floats (the hot path is scalar arithmetic, faster than numpy for n ~ 3).
        self._U = np.eye(n).ravel().tolist()
        self._d = [rho_f] * n
        self._P: FloatArray | None = None  # formed from U, D on demand
        self._theta_list = theta.tolist()
        self._theta: FloatArray | None = theta
        theta.setflags(write=False)
        self._trace = trace0
        self._n_updates = 0
        self._n_rejected = 0
        self._n_bounded = 0

    @classmethod
    def paper_arx(cls, *, trace_max: float | None = None) -> RLS:
        """The paper's estimator for :math:`\\theta = [a_1, a_2, b_1]` of eqs. (6)-(7).

        :math:`\\lambda = 0.97`, :math:`\\rho = 10^6`, :math:`\\hat\\theta(0) = [1, 1, 0]`
        (§3.1: "initial estimates = 1 for the poles"; :math:`b_1(0) = 0` by eq. (13)).
        Use with :class:`admc.models.arx.ARXRegressor` ``(2, 1)``.
        """
        return cls(3, PAPER_LAMBDA, PAPER_RHO, PAPER_ARX_THETA0, trace_max=trace_max)

    # -- state ------------------------------------------------------------------------------

    @property
    def n_params(self) -> int:
        """Number of parameters :math:`n`."""
        return self._n

    @property
    def lam(self) -> float:
        """Forgetting factor :math:`\\lambda`."""
        return self._lam

    @property
    def rho(self) -> float:
        """:math:`\\rho` of :math:`P(0) = \\rho I`."""
        return self._rho

    @property
    def trace_max(self) -> float:
        """Bound :math:`T_{\\max}` on :math:`\\operatorname{tr}P`."""
        return self._trace_max

    @property
    def theta(self) -> FloatArray:
        """Current estimate :math:`\\hat\\theta`, shape ``(n,)`` (read-only snapshot)."""
        theta = self._theta
        if theta is None:
            theta = self._theta = np.array(self._theta_list)
            theta.setflags(write=False)
        return theta

    @property
    def P(self) -> FloatArray:
        """Current covariance :math:`P = UDU^\\top`, shape ``(n, n)`` (read-only snapshot).

        Formed from the factors on first access after an update (a few µs, then cached) and
        symmetrised, so it is exactly symmetric; it is positive definite because :math:`D > 0`.
        """
        if self._P is None:
            n = self._n
            U = np.array(self._U).reshape(n, n)
            P = (U * np.array(self._d)) @ U.T
            P = 0.5 * (P + P.T)
            P.setflags(write=False)
            self._P = P
        return self._P

    @property
    def trace_P(self) -> float:
        """:math:`\\operatorname{tr}P`, cached (cheap enough to log every step)."""
        return self._trace

    @property
    def n_updates(self) -> int:
        """Number of accepted samples."""
        return self._n_updates

    @property
    def n_rejected(self) -> int:
        """Number of samples rejected because ``phi``/``y`` or the result was non-finite."""
        return self._n_rejected

    @property
    def n_bounded(self) -> int:
        """Number of accepted samples where the trace bound reduced forgetting."""
        return self._n_bounded

    # -- hot path ---------------------------------------------------------------------------

    def predict(self, phi: ArrayLike) -> float:
        """One-step prediction :math:`\\varphi^\\top\\hat\\theta`, eq. (8)."""
        return float(np.dot(np.asarray(phi, dtype=np.float64), self.theta))

    def update(self, phi: ArrayLike, y: float) -> FloatArray:
        """Take one sample :math:`(\\varphi, y)` and return the new :math:`\\hat\\theta`.

        Parameters
        ----------
        phi
            Regressor :math:`\\varphi`, shape ``(n,)``.
        y
            Measured output :math:`y`.

        Returns
        -------
        numpy.ndarray
            The new estimate (read-only; later updates never change it). If ``phi`` or ``y``
            is non-finite, or the update would overflow, the sample is counted in
            :attr:`n_rejected` and the unchanged estimate is returned.

        Raises
        ------
        ProblemError
            If ``phi`` does not have shape ``(n,)`` or ``phi``/``y`` are not numbers (wiring
            errors, found on the first call; non-finite data never raises).
        """
        try:
            phi_a = np.asarray(phi, dtype=np.float64)
            y_f = float(y)
        except (TypeError, ValueError) as err:
            raise ProblemError(f"phi, y: not real numbers ({err})") from err
        if phi_a.shape != (self._n,):
            raise ProblemError(f"phi: expected shape ({self._n},), got {phi_a.shape}")
        return self._update(phi_a.tolist(), y_f)

    def _update(self, h: list[float], y_f: float) -> FloatArray:
        """:meth:`update` on a list (the adaptive loop's path); returns the new estimate."""
        self._step(h, y_f)
        return self.theta

    def _step(self, h: list[float], y_f: float) -> bool:
        """One sample on a list ``h``; False if rejected. No array is formed."""
        # Python float arithmetic: overflow gives inf/nan, never an exception or a warning.
        s = y_f
        for x in h:
            s += x * x
        if not math.isfinite(s):  # NaN/inf in phi or y, or |phi|^2 overflowing
            self._n_rejected += 1
            return False
        # Forgetting first, reduced just enough that tr(P / lam_k) <= trace_max.
        lam = self._lam
        ratio = self._trace / self._trace_max
        bounded = ratio > lam
        if bounded:
            lam = min(1.0, ratio)
        U, d, theta_new, alpha, trace = _bierman(self._n)(
            self._U, self._d, self._theta_list, h, y_f, 1.0 / lam
        )
        norm2 = 0.0
        for v in theta_new:
            norm2 += v * v
        if not (math.isfinite(alpha + trace) and norm2 < _MAX_NORM2):
            # NaN/inf, or an estimate beyond MAX_MAGNITUDE whose sums could overflow later
            self._n_rejected += 1
            return False
        self._U = U
        self._d = d
        self._P = None
        self._theta_list = theta_new
        self._theta = None  # the array is formed on demand (the adaptive loop reads the list)
        self._trace = trace
        self._n_updates += 1
        if bounded:
            self._n_bounded += 1
        return True

    def __repr__(self) -> str:
        return (
            f"RLS(n_params={self._n}, lam={self._lam!r}, rho={self._rho!r}, "
            f"trace_max={self._trace_max!r}, n_updates={self._n_updates}, "
            f"n_rejected={self._n_rejected})"
        )
