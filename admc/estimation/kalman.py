r"""A Kalman observer of the vertical force, for the disturbance term of eq. (17).

The term is :math:`\mathbf s^d\Delta d`; here :math:`d` is the estimated force. The altitude
channel at hover is exact in eqs (1)-(2) with zero attitude:
:math:`\ddot h = (u_1 - m g + F)/m`, with :math:`F` every vertical force the thrust does not
explain (a gust, a payload's extra weight :math:`-\Delta m\,g`, a thrust loss
:math:`-(1-\eta)u_1`). With the state :math:`x = [h, \dot h, F]`, the force a random walk and the
*applied* thrust held over each sample (zero-order hold),

.. math::

    x(k+1) = A_d x(k) + B_d \big(u_1(k) - m g\big) + w(k), \qquad y(k) = h(k) + v(k),

    A_d = \begin{bmatrix} 1 & \Delta t & \Delta t^2/2m \\ 0 & 1 & \Delta t/m \\ 0 & 0 & 1
    \end{bmatrix}, \quad
    B_d = \begin{bmatrix} \Delta t^2/2m \\ \Delta t/m \\ 0 \end{bmatrix}, \quad
    C = [1, 0, 0],

with :math:`w \sim N(0, \mathrm{diag}(0, 0, q_F^2))` and :math:`v \sim N(0, \sigma_y^2)`. The
observer is the steady-state Kalman filter in its *current-estimate* form: the prior
:math:`\bar x(k) = A_d \hat x(k-1) + B_d(u_1(k-1) - mg)`, the estimate
:math:`\hat x(k) = \bar x(k) + K\big(y(k) - C\bar x(k)\big)`, with :math:`K = \bar P C^\top (C
\bar P C^\top + \sigma_y^2)^{-1}` and :math:`\bar P` the stabilising solution of the discrete
algebraic Riccati equation (``scipy.linalg.solve_discrete_are``).

:attr:`ForceObserver.force_std` is the standard deviation of :math:`\hat F` when there is no
force and only measurement noise of :math:`\sigma_y`: the stationary covariance of the filter
driven by :math:`v` alone (``scipy.linalg.solve_discrete_lyapunov``). The supervisor compares
:math:`\hat F` with it (:class:`admc.adaptive.DisturbanceSupervisor`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

from .._validate import MAX_MAGNITUDE, MIN_POSITIVE, real
from ..exceptions import ProblemError
from ..models.quadrotor import QuadrotorParams


def _positive(name: str, value: object) -> float:
    return real(name, value, low=MIN_POSITIVE, max_abs=MAX_MAGNITUDE)


def force_model(mass: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The exact ZOH matrices :math:`(A_d, B_d, C)` of the module docstring."""
    m, h = _positive("mass", mass), _positive("dt", dt)
    a = h * h / (2.0 * m)
    A = np.array([[1.0, h, a], [0.0, 1.0, h / m], [0.0, 0.0, 1.0]])
    B = np.array([a, h / m, 0.0])
    C = np.array([1.0, 0.0, 0.0])
    return A, B, C


class ForceObserver:
    r"""Steady-state Kalman observer of :math:`[h, \dot h, F]` from the altitude and the thrust.

    Parameters
    ----------
    params
        The quadrotor; its nominal mass and gravity define the model and the hover thrust.
    dt
        Sampling time (s).
    noise_std
        :math:`\sigma_y`, the altitude measurement noise the filter is designed for (m). Default
        0.02 m, the paper's noise case (Fig. 10) as :data:`admc.SCENARIOS` models it.
    force_rate
        :math:`q_F`, the random-walk step of the force per sample (N). Larger tracks faster and
        is noisier; with the default 0.05 N the estimate of a step force is within 10 % after
        about 0.6 s, overshoots by about 8 % and is within 5 % after about 1 s.

    Notes
    -----
    ``update(y, u_applied)`` never raises: a non-finite measurement or thrust skips the
    correction (the prediction is kept) and is counted in :attr:`n_invalid`.
    """

    def __init__(
        self,
        params: QuadrotorParams | None = None,
        dt: float = 0.025,
        *,
        noise_std: float = 0.02,
        force_rate: float = 0.05,
    ) -> None:
        self.params = QuadrotorParams() if params is None else params
        if not isinstance(self.params, QuadrotorParams):
            raise ProblemError(f"params: expected QuadrotorParams, got {type(params).__name__}")
        self.dt = _positive("dt", dt)
        self.noise_std = _positive("noise_std", noise_std)
        self.force_rate = _positive("force_rate", force_rate)
        self.hover_thrust = self.params.hover_thrust
        A, B, C = force_model(self.params.mass, self.dt)
        self.A, self.B, self.C = A, B, C
        try:
            with np.errstate(all="ignore"):  # checked below
                self._design(A, C)
        except (np.linalg.LinAlgError, ValueError) as err:
            raise ProblemError(
                f"noise_std, force_rate: no observer can be designed for noise_std = "
                f"{self.noise_std!r}, force_rate = {self.force_rate!r} ({err})"
            ) from err
        if not (np.isfinite(self.K).all() and math.isfinite(self.force_std) and self.force_std > 0):
            raise ProblemError(
                f"noise_std, force_rate: the observer design is numerically singular for "
                f"noise_std = {self.noise_std!r}, force_rate = {self.force_rate!r}"
            )
        # the per-sample update is scalar Python arithmetic on these (3 states: faster than
        # numpy's call overhead)
        self._A = [[float(v) for v in row] for row in np.asarray(self.A)]
        self._B = [float(v) for v in np.asarray(self.B).ravel()]
        self._K = [float(v) for v in np.asarray(self.K).ravel()]
        self.reset()

    def _design(self, A: np.ndarray, C: np.ndarray) -> None:
        """The steady-state Kalman gain and the estimate's noise covariance."""
        Q = np.diag([0.0, 0.0, self.force_rate**2])
        R = np.array([[self.noise_std**2]])
        P = solve_discrete_are(A.T, C[:, None], Q, R)
        self.P_prior = 0.5 * (P + P.T)
        s = float(C @ self.P_prior @ C) + self.noise_std**2
        self.K = self.P_prior @ C / s
        # error dynamics of the estimate under measurement noise alone:
        # x̂(k) - x(k) = (I - K C) A (x̂(k-1) - x(k-1)) + K v(k)
        F = (np.eye(3) - np.outer(self.K, C)) @ A
        S = solve_discrete_lyapunov(F, np.outer(self.K, self.K) * self.noise_std**2)
        self.noise_covariance = 0.5 * (S + S.T)
        self.force_std = math.sqrt(max(float(self.noise_covariance[2, 2]), 0.0))

    def reset(self, y: float | None = None) -> None:
        """Start at rest at altitude ``y`` (default: the first measurement), no force."""
        self._x = [0.0, 0.0, 0.0]
        self._started = False
        if y is not None:
            self._x[0] = float(y)
            self._started = True
        self._u_prev = self.hover_thrust
        self.n_invalid = 0

    @property
    def x(self) -> np.ndarray:
        r"""The estimate :math:`[\hat h, \hat{\dot h}, \hat F]` (a copy)."""
        return np.array(self._x)

    @property
    def force(self) -> float:
        r""":math:`\hat F` (N, positive up)."""
        return self._x[2]

    def record_applied(self, u: float) -> None:
        """The thrust the motors applied this sample (used by the next :meth:`update`)."""
        u = float(u)
        if abs(u) < 1e100:
            self._u_prev = u
        else:  # the last thrust is kept
            self.n_invalid += 1

    def update(self, y: float) -> float:
        r"""Take :math:`y(k)`; return :math:`\hat F(k)`. The thrust of sample :math:`k-1` is the
        last one given to :meth:`record_applied` (the hover thrust before any)."""
        y = float(y)
        valid = abs(y) < 1e100  # not NaN, inf, or so large the update would overflow
        if not self._started:
            if not valid:
                self.n_invalid += 1
                return self.force
            self._x = [y, 0.0, 0.0]
            self._started = True
            return 0.0
        x0, x1, x2 = self._x
        du = self._u_prev - self.hover_thrust
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self._A
        b0, b1, b2 = self._B
        p0 = a00 * x0 + a01 * x1 + a02 * x2 + b0 * du  # x⁻ = A x̂ + B (u - u_hover)
        p1 = a10 * x0 + a11 * x1 + a12 * x2 + b1 * du
        p2 = a20 * x0 + a21 * x1 + a22 * x2 + b2 * du
        if valid:  # x̂ = x⁻ + K (y - C x⁻), C = [1, 0, 0]
            k0, k1, k2 = self._K
            innovation = y - p0
            self._x = [p0 + k0 * innovation, p1 + k1 * innovation, p2 + k2 * innovation]
        else:  # no correction: the prediction is kept
            self.n_invalid += 1
            self._x = [p0, p1, p2]
        return self._x[2]
