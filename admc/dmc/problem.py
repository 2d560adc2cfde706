"""One DMC control instant: constraints, the dynamic matrix, the gain and the problem data.

The cost is eq. (15),

.. math::

    J = \\sum_{i=1}^{p} \\big(y^{ref}(k+i) - \\hat y(k+i)\\big)^2
        + r \\sum_{i=0}^{c-1} \\Delta u(k+i)^2,

with the prediction of eqs (18)-(19),
:math:`\\hat{\\mathbf y} = \\mathbf f + G\\,\\Delta\\mathbf u`,
and the reference trajectory of eq. (16) started at the measured output.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve, toeplitz

from .._validate import (
    MAX_CONTROL_HORIZON,
    MAX_HORIZON,
    MAX_MAGNITUDE,
    MAX_MODEL_LENGTH,
    instance,
    real,
    size,
    vector,
)
from ..exceptions import ProblemError

#: :math:`G^\top G + rI` whose condition number exceeds this is rejected as numerically singular:
#: the gain :math:`H` of eq. (20) would lose all but ~4 of its 16 digits (and with a
#: rank-deficient :math:`G` and a tiny ``r`` it reaches ~1e300).
MAX_CONDITION = 1e12
__all__ = [
    "MAX_CONDITION",
    "MAX_CONTROL_HORIZON",
    "MAX_HORIZON",
    "MAX_MODEL_LENGTH",
    "Constraints",
    "DMCProblem",
    "OutputConstraint",
    "dynamic_matrix",
    "gain_matrix",
    "reference_trajectory",
]


def _bound(name: str, value: object) -> float:
    """A bound: ``±inf`` (none) or a finite real number below :data:`MAX_MAGNITUDE`."""
    return real(name, value, allow_inf=True, max_abs=MAX_MAGNITUDE)


def _model(name: str, value: object, length: int | None = None) -> np.ndarray:
    """Model or signal data: finite real entries below :data:`MAX_MAGNITUDE`, read-only, at
    most :data:`MAX_MODEL_LENGTH` of them."""
    return vector(
        name,
        value,
        length=length,
        min_length=1,
        max_abs=MAX_MAGNITUDE,
        max_length=MAX_MODEL_LENGTH,
    )


def horizons(p: object, c: object) -> tuple[int, int]:
    """``p`` and ``c`` as ints within the declared limits (:data:`MAX_HORIZON`,
    :data:`MAX_CONTROL_HORIZON`), checked before anything is sized by them."""
    p_i = size("p", p, MAX_HORIZON, "the prediction horizon", low=None)
    c_i = size("c", c, MAX_CONTROL_HORIZON, "the control horizon", low=None)
    return p_i, c_i


def _check_hessian(G: np.ndarray, r: float) -> np.ndarray:
    """:math:`G^\top G + rI`, or :class:`ProblemError` on ``r`` if it is numerically singular."""
    c = G.shape[1]
    hessian = G.T @ G + r * np.eye(c)
    eig = np.linalg.eigvalsh(hessian)
    top = float(eig[-1])
    if not (np.isfinite(eig).all() and eig[0] > 0 and eig[0] * MAX_CONDITION >= top):
        cond = top / float(eig[0]) if eig[0] > 0 else math.inf
        raise ProblemError(
            f"r: G'G + rI is numerically singular (condition number {cond:.3g} > "
            f"{MAX_CONDITION:g}; r = {r!r}, largest eigenvalue of G'G {top:.3g}): increase r "
            "(r = 0 needs G of full column rank)"
        )
    return hessian


@dataclass(frozen=True)
class Constraints:
    """Thrust (input box) and slew (move box) limits.

    .. math::

        u_{min} \\le u(k+i) \\le u_{max}, \\qquad
        \\Delta u_{min} \\le \\Delta u(k+i) \\le \\Delta u_{max}, \\qquad i = 0 \\dots c-1

    Parameters
    ----------
    u_min, u_max
        Bounds on the absolute input; ``-inf``/``+inf`` for none.
    du_min, du_max
        Bounds on each move (per sample); ``du_min <= 0 <= du_max`` so that holding the input
        is always allowed by the slew limit.
    """

    u_min: float = -math.inf
    u_max: float = math.inf
    du_min: float = -math.inf
    du_max: float = math.inf

    def __post_init__(self) -> None:
        for name in ("u_min", "u_max", "du_min", "du_max"):
            object.__setattr__(self, name, _bound(name, getattr(self, name)))
        if self.u_min == math.inf:
            raise ProblemError("u_min: +inf is not a lower bound")
        if self.u_max == -math.inf:
            raise ProblemError("u_max: -inf is not an upper bound")
        if self.u_min > self.u_max:
            raise ProblemError(f"u_min > u_max: {self.u_min} > {self.u_max}")
        if self.du_min > 0:
            raise ProblemError(
                f"du_min: must be <= 0 (holding the input must be allowed), got {self.du_min}"
            )
        if self.du_max < 0:
            raise ProblemError(
                f"du_max: must be >= 0 (holding the input must be allowed), got {self.du_max}"
            )

    @property
    def is_unbounded(self) -> bool:
        """True when every bound is infinite."""
        return (
            self.u_min == -math.inf
            and self.u_max == math.inf
            and self.du_min == -math.inf
            and self.du_max == math.inf
        )


@dataclass(frozen=True)
class OutputConstraint:
    r"""Bounds on an auxiliary output :math:`z` (e.g. the thrust) that the moves drive through a
    known step response, and on its rate.

    .. math::

        z(k+i) = z^{free}(k+i) + \sum_{j=0}^{i} g(i-j)\,\Delta u(k+j),
        \qquad z_{min} \le z(k+i) \le z_{max},
        \qquad \Delta z_{min} \le z(k+i) - z(k+i-1) \le \Delta z_{max},

    for :math:`i = 0 \dots h-1`, with :math:`z(k-1)` the last measured value. ``g[0]`` is the
    *same-sample* response (a PID reacts to its set-point at once), unlike the output's step
    response whose first entry is one sample later.

    Parameters
    ----------
    step_response
        :math:`g(0) \dots g(N-1)` of :math:`z` to a unit step of the manipulated variable.
    lower, upper
        :math:`z_{min}, z_{max}` (infinite for none).
    rate_lower, rate_upper
        :math:`\Delta z_{min}, \Delta z_{max}` per sample (infinite for none).
    horizon
        :math:`h`, the number of future samples constrained (default: the control horizon).
    name
        Label used in messages.
    """

    step_response: np.ndarray
    lower: float = -math.inf
    upper: float = math.inf
    rate_lower: float = -math.inf
    rate_upper: float = math.inf
    horizon: int | None = None
    name: str = "z"

    def __post_init__(self) -> None:
        g = _model("step_response", self.step_response)
        object.__setattr__(self, "step_response", g)
        for field_name in ("lower", "upper", "rate_lower", "rate_upper"):
            object.__setattr__(self, field_name, _bound(field_name, getattr(self, field_name)))
        instance("name", self.name, str, "a str")
        if self.lower > self.upper or self.lower == math.inf or self.upper == -math.inf:
            raise ProblemError(
                f"lower, upper: need -inf <= lower <= upper <= inf, got {self.lower}, {self.upper}"
            )
        if self.rate_lower > 0 or self.rate_upper < 0:
            raise ProblemError(
                f"rate_lower, rate_upper: need rate_lower <= 0 <= rate_upper, got "
                f"{self.rate_lower}, {self.rate_upper}"
            )
        if self.horizon is not None:
            horizon = size("horizon", self.horizon, MAX_HORIZON, "the prediction horizon")
            object.__setattr__(self, "horizon", horizon)

    @property
    def n_rows(self) -> int:
        """Constraint rows per sample: level rows, plus rate rows where a rate bound is finite."""
        return 2 if (math.isfinite(self.rate_lower) or math.isfinite(self.rate_upper)) else 1


def dynamic_matrix(step_response: np.ndarray, p: int, c: int) -> np.ndarray:
    """The ``p x c`` dynamic matrix :math:`G` of eq. (19).

    :math:`G_{ij} = s(i - j + 1)` for :math:`i \\ge j` and 0 above the diagonal, where
    ``step_response[0]`` is :math:`s(1)`.
    """
    s = _model("step_response", step_response)
    p, c = horizons(p, c)
    if not 1 <= c <= p <= s.size:
        raise ProblemError(
            f"p, c: need 1 <= c <= p <= len(step_response); got c={c}, p={p}, len={s.size}"
        )
    return np.asarray(toeplitz(s[:p], np.zeros(c)), dtype=np.float64)


def gain_matrix(step_response: np.ndarray, p: int, c: int, r: float) -> np.ndarray:
    """The closed-form DMC gain :math:`H = (G^\\top G + rI)^{-1} G^\\top` of eq. (20), ``c x p``."""
    G = dynamic_matrix(step_response, p, c)
    r = real("r", r, low=0.0, max_abs=MAX_MAGNITUDE)
    return _gain(G, _check_hessian(G, r))


def _gain(G: np.ndarray, hessian: np.ndarray) -> np.ndarray:
    """:math:`(G^\top G + rI)^{-1} G^\top` from a Hessian already checked by
    :func:`_check_hessian`."""
    try:
        factor = cho_factor(hessian)
    except np.linalg.LinAlgError as err:
        raise ProblemError("r: G'G + rI is singular (r = 0 needs G of full column rank)") from err
    return np.asarray(cho_solve(factor, G.T), dtype=np.float64)


def reference_trajectory(y: float, setpoint: np.ndarray, alpha: float) -> np.ndarray:
    """Eq. (16) started at the measured output.

    .. math::

        y^{ref}(k) = y, \\qquad y^{ref}(k+i) = \\alpha\\, y^{ref}(k+i-1) + (1-\\alpha)\\,y^{sp}(k+i)

    Returns :math:`y^{ref}(k+1) \\dots y^{ref}(k+p)` for ``setpoint`` of length ``p``
    (``1 <= p <=`` :data:`MAX_HORIZON`), ``y`` and the set-points finite and below
    :data:`MAX_MAGNITUDE`, ``0 <= alpha < 1``; otherwise :class:`ProblemError` naming the field.
    """
    y = real("y", y, max_abs=MAX_MAGNITUDE)
    sp = vector("setpoint", setpoint, min_length=1, max_abs=MAX_MAGNITUDE, max_length=MAX_HORIZON)
    alpha = real("alpha", alpha, low=0.0, high=1.0, high_open=True)
    return _reference_trajectory(y, sp, alpha)


def _reference_trajectory(y: float, setpoint: np.ndarray, alpha: float) -> np.ndarray:
    """:func:`reference_trajectory` on validated data (the controller's per-sample path)."""
    from scipy.signal import lfilter

    sp = np.asarray(setpoint, dtype=np.float64)
    if alpha == 0.0:
        return sp.copy()
    out, _ = lfilter([1.0 - alpha], [1.0, -alpha], sp, zi=[alpha * y])
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class DMCProblem:
    """The data of one DMC control instant :math:`k`.

    Parameters
    ----------
    step_response
        :math:`s(1) \\dots s(N)`; ``step_response[0]`` is the output one sample after a unit step.
    p, c
        Prediction and control horizons, ``1 <= c <= p <= N``.
    r
        Move-suppression weight of eq. (15), ``r >= 0`` (``r = 0`` only if :math:`G` has full
        column rank).
    y
        Measured output :math:`y(k)`, the start of the reference trajectory.
    free_response
        :math:`f(k+1|k) \\dots f(k+p|k)`, the prediction with no further moves, feedback
        correction of eq. (19) included (the :math:`\\mathbf y^p` of eq. 18).
    setpoint
        :math:`y^{sp}(k+1) \\dots y^{sp}(k+p)`: a scalar or a length-``p`` array.
    u_prev
        :math:`u(k-1)`, the input applied last; it may lie outside ``[u_min, u_max]`` (the
        plant may start there), in which case the QP may be infeasible.
    alpha
        Reference-trajectory factor of eq. (16), ``0 <= alpha < 1`` (0: the set-point itself).
    constraints
        :class:`Constraints`.
    """

    step_response: np.ndarray
    p: int
    c: int
    r: float
    y: float
    free_response: np.ndarray
    setpoint: np.ndarray | float
    u_prev: float
    alpha: float = 0.0
    constraints: Constraints = field(default_factory=Constraints)

    def __post_init__(self) -> None:
        s = _model("step_response", self.step_response)
        p, c = horizons(self.p, self.c)
        if not 1 <= c <= p <= s.size:
            raise ProblemError(
                f"p, c: need 1 <= c <= p <= len(step_response); got c={c}, p={p}, len={s.size}"
            )
        r = real("r", self.r, low=0.0, max_abs=MAX_MAGNITUDE)
        _check_hessian(dynamic_matrix(s, p, c), r)
        alpha = real("alpha", self.alpha, low=0.0, high=1.0, high_open=True)
        y = real("y", self.y, max_abs=MAX_MAGNITUDE)
        u_prev = real("u_prev", self.u_prev, max_abs=MAX_MAGNITUDE)
        f = _model("free_response", self.free_response, p)
        raw_sp = self.setpoint
        if isinstance(raw_sp, list | tuple) or (isinstance(raw_sp, np.ndarray) and raw_sp.ndim):
            sp = _model("setpoint", raw_sp, p)
        else:
            sp = np.full(p, real("setpoint", raw_sp, max_abs=MAX_MAGNITUDE))
            sp.setflags(write=False)
        instance("constraints", self.constraints, Constraints, "admc.Constraints")
        for name, value in (
            ("step_response", s),
            ("p", p),
            ("c", c),
            ("r", r),
            ("y", y),
            ("u_prev", u_prev),
            ("free_response", f),
            ("setpoint", sp),
            ("alpha", alpha),
        ):
            object.__setattr__(self, name, value)

    @property
    def G(self) -> np.ndarray:
        """The dynamic matrix, :func:`dynamic_matrix`."""
        return dynamic_matrix(self.step_response, self.p, self.c)

    @property
    def H(self) -> np.ndarray:
        """The closed-form gain of eq. (20), :func:`gain_matrix` (checked at construction)."""
        G = self.G
        return _gain(G, G.T @ G + self.r * np.eye(self.c))

    @property
    def y_ref(self) -> np.ndarray:
        """Reference trajectory :math:`y^{ref}(k+1) \\dots y^{ref}(k+p)`, eq. (16)."""
        return _reference_trajectory(self.y, np.asarray(self.setpoint), self.alpha)

    @property
    def error(self) -> np.ndarray:
        """:math:`\\mathbf e = \\mathbf y^{ref} - \\mathbf f` (eq. 20's :math:`\\mathbf e`)."""
        return self.y_ref - self.free_response

    def cost(self, du: np.ndarray) -> float:
        """Eq. (15) at the moves ``du``."""
        du = np.asarray(du, dtype=np.float64)
        resid = self.error - self.G @ du
        return float(resid @ resid + self.r * du @ du)
