r"""The physical parameter that payloads and thrust losses change, by RLS (eqs 9-14).

The vertical equation of motion at hover attitude (eq. 1 with :math:`\phi = \theta = 0`), with a
payload (mass :math:`m`) and a rotor efficiency :math:`\eta` (the rotors give :math:`\eta` of the
commanded thrust :math:`u_1`), in units of the commanded thrust:

.. math::

    u_1(k) = M\,\big(\ddot h(k) + g\big) - F_e/\eta, \qquad M = m/\eta ,

so the altitude channel sees one physical parameter, the **effective mass** :math:`M` (the
thrust it takes to accelerate it by 1 m/s²): a 30 % payload is :math:`M = 1.3\,m_0`, a 25 %
thrust loss :math:`M = m_0/0.75`. From altitude data alone :math:`m` and :math:`\eta` cannot be
told apart (only their ratio enters), and at hover a constant external force :math:`F_e`
cannot be told from a change of :math:`M` (both shift the thrust that holds the vehicle). This
estimator attributes the static balance to :math:`M` — the choice that keeps the loop gain
right for payloads and thrust losses, the changes that *scale* the dynamics — and leaves the
rest to the force estimate of the filter (docs/adaptive.md).

The regression is eq. (8) with one parameter, :math:`y = \varphi\theta`:

.. math::

    y(k) = \bar u_1(k), \qquad \varphi(k) = \bar a(k) + g, \qquad \theta = M,

with :math:`\bar u_1`, :math:`\bar a` the applied thrust and the estimated acceleration
(the difference of the filter's rate) through the same first-order low-pass (time constant
``smoothing``), so the regressor's noise stays small against :math:`g`. :class:`admc.RLS`
(forgetting :math:`\lambda`, bounded covariance) solves it; :attr:`trusted` says the estimate
is usable: enough samples since the start, the covariance settled below its prior, the value
within the physical bounds.
"""

from __future__ import annotations

import math

from .._validate import MAX_MAGNITUDE, MIN_POSITIVE, real
from ..exceptions import ProblemError
from .rls import RLS


class EffectiveMassEstimator:
    r"""RLS estimate of the effective mass :math:`M = m/\eta` (module docstring).

    Parameters
    ----------
    nominal_mass
        :math:`m_0` (kg), the prior :math:`\hat\theta(0)` of eq. (13).
    dt
        Sampling time (s).
    g
        Gravity (m/s²).
    lam
        Forgetting factor :math:`\lambda` (default 0.98: a memory of about 50 samples).
    smoothing
        Time constant of the regressor's low-pass (s).
    bounds
        Physical bounds on :math:`M/m_0` (default 0.5-3: a vehicle losing half its weight or
        carrying twice its own; beyond them the estimate is not trusted).
    warmup
        Samples before the estimate can be trusted.
    """

    def __init__(
        self,
        nominal_mass: float,
        dt: float,
        *,
        g: float = 9.81,
        lam: float = 0.98,
        smoothing: float = 0.25,
        bounds: tuple[float, float] = (0.5, 3.0),
        warmup: int = 40,
    ) -> None:
        self.nominal_mass = real("nominal_mass", nominal_mass, low=MIN_POSITIVE, max_abs=1e6)
        self.dt = real("dt", dt, low=MIN_POSITIVE, max_abs=MAX_MAGNITUDE)
        self.g = real("g", g, low=MIN_POSITIVE, max_abs=1e6)
        self.smoothing = real("smoothing", smoothing, low=0.0, max_abs=1e6)
        lo, hi = (real("bounds", b, low=MIN_POSITIVE, max_abs=1e6) for b in bounds)
        if not lo < 1.0 < hi:
            raise ProblemError(f"bounds: need low < 1 < high (ratios to m0), got {bounds!r}")
        self.bounds = (lo, hi)
        self.warmup = int(real("warmup", warmup, low=0.0, max_abs=1e9))
        self._beta = self.dt / (self.dt + self.smoothing)
        self._rho = 1.0  # P(0) of eq. (14): a weak prior (kg² per N² of residual)
        # settled: the covariance near its steady state (1 - λ)/φ² under the regressor g
        self._settled = 10.0 * (1.0 - min(lam, 1.0 - 1e-6)) / self.g**2
        self.rls = RLS(1, lam=lam, rho=self._rho, theta0=[self.nominal_mass])
        self.reset()

    def reset(self) -> None:
        """Back to the prior, :math:`\\hat M = m_0`."""
        self.rls = RLS(1, lam=self.rls.lam, rho=self._rho, theta0=[self.nominal_mass])
        self._u = math.nan
        self._a = 0.0
        self._v_prev = math.nan
        self.n = 0

    @property
    def mass(self) -> float:
        r""":math:`\hat M` (kg)."""
        return float(self.rls.theta[0])

    @property
    def trusted(self) -> bool:
        """Enough data, a settled covariance and a value within the physical bounds."""
        ratio = self.mass / self.nominal_mass
        return (
            self.n >= self.warmup
            and self.rls.trace_P < self._settled
            and self.bounds[0] <= ratio <= self.bounds[1]
        )

    def update(self, thrust: float, rate: float) -> float:
        r"""One sample: the thrust applied over the last sample (N) and the filter's rate
        :math:`\hat{\dot h}` now (m/s); returns :math:`\hat M`. Non-finite inputs are skipped."""
        thrust, rate = float(thrust), float(rate)
        if not (abs(thrust) < MAX_MAGNITUDE and abs(rate) < MAX_MAGNITUDE):
            return self.mass
        if math.isnan(self._u):
            self._u, self._v_prev = thrust, rate
            return self.mass
        accel = (rate - self._v_prev) / self.dt
        self._v_prev = rate
        b = self._beta
        self._u += b * (thrust - self._u)
        self._a += b * (accel - self._a)
        self.rls.update([self._a + self.g], self._u)
        self.n += 1
        return self.mass
