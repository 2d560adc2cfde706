r"""The Kalman filter of the vertical channel in the feedback path, with sensor-fault handling.

The state and model are :func:`admc.estimation.kalman.force_model`'s,
:math:`x = [h, \dot h, F]` with the *applied* thrust held over each sample,

.. math::

    x(k+1) = A_d x(k) + B_d\big(u_1(k) - m g\big) + w(k), \qquad y(k) = h(k) + v(k),

:math:`w \sim N(0, \mathrm{diag}(0, 0, q_F^2))`, :math:`v \sim N(0, \sigma_y^2)` with
:math:`\sigma_y` the **declared** sensor noise. The filter is the steady-state Kalman filter in
current-estimate form (the DARE gain), as the force observer, but here its estimate
:math:`\hat h(k)` *replaces* the raw measurement in the feedback path: in eq. (19)'s correction
:math:`y(k) - f(k|k)` of the DMC and in the PID (offset-free MPC in the sense of Muske & Badgwell
2002 and Pannocchia & Rawlings 2003: the disturbance state :math:`F` makes the estimate unbiased
under a constant force, so the loop is offset-free on :math:`\hat h`).

**Sensor faults.** Each measurement goes through three checks before the correction:

- *invalid*: NaN, ±inf or :math:`|y| \ge 10^{100}` (a dropout);
- *stuck*: ``stuck_samples`` identical readings in a row, bitwise, away from the prediction
  by more than ``stuck_tolerance`` (a frozen sensor: a sensor with noise never repeats itself;
  a noise-free one on a vehicle at rest repeats itself where the model predicts it, and is not
  flagged);
- *outlier*: the innovation :math:`\nu = y - \hat h^-` outside the gate
  :math:`|\nu| > \nu_{max} = \max(g\sqrt{S}, \nu_{min})`, :math:`S = \bar P_{hh} +
  \sigma_y^2` (a spike): the correction uses the clipped innovation
  :math:`\mathrm{sat}_{\nu_{max}}(\nu)` (Huber's robust update), so a spike of any size moves
  the estimate by at most :math:`K\nu_{max}`.

An invalid or stuck measurement leaves the prediction as the estimate (the cascade "flies on its
model"). A run of outliers starts either with a *jump* — :math:`|\nu| > 2\nu_{max}`, or the
innovation moved by more than the whole gate in one sample, :math:`|\nu(k) - \nu(k-1)| >
\nu_{max}` (a bias step, a drift's end: no force moves the vehicle a gate's width in one
sample) — and the prediction is the estimate, or with a gradual crossing (the plant changed),
and the clipped innovation keeps following it. After ``resync_samples`` consecutive outliers
(the vehicle really is elsewhere, or a bias stepped in) the filter believes the sensor again:
the altitude state is reset to :math:`y` and the rate and force kept; :attr:`resync_shift`
is that sample's jump :math:`y - \hat h^-`, which the cascade uses to re-reference the loop
(:meth:`admc.sim.cascade.Cascade.step`). :attr:`fault` names the last sample's check; counts
are kept. Nothing here raises once constructed.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .._validate import MAX_MAGNITUDE, MIN_POSITIVE, integer, real
from ..exceptions import ProblemError
from ..models.quadrotor import QuadrotorParams
from .kalman import force_model
from .riccati import filter_riccati

#: The fault names of :attr:`VerticalKalman.fault`, in the trace's ``sensor_fault`` column.
FAULTS = ("ok", "invalid", "stuck", "outlier", "resync")
#: The fault names of a sample whose reading the filter took (:attr:`VerticalKalman.faulty`
#: is the others).
ACCEPTED = ("ok", "resync")


class VerticalKalman:
    r"""Kalman filter of altitude, rate and vertical force for the feedback path.

    Parameters
    ----------
    params
        The quadrotor (nominal mass and gravity: the model and the hover thrust).
    dt
        Sampling time (s).
    sigma_y
        :math:`\sigma_y`, the declared standard deviation of the altimeter noise (m), > 0.
    force_rate
        :math:`q_F`, the random-walk step of the force per sample (N, > 0): the filter's
        bandwidth. Larger follows a force faster and passes more noise.
    force_rate_fast
        :math:`q_F` of the *fast* gain, used while :attr:`fast` is set (a supervisor sets it
        when it detects a change, :class:`admc.adaptive.ChangeSupervisor`); >= ``force_rate``.
    rate_noise
        :math:`q_v`, a random-walk step of the rate per sample (m/s, >= 0; default 0): the
        loop-transfer-recovery knob — larger trusts the sensor more at the loop's crossover,
        restoring the margins at the sensor break at the cost of more noise
        (docs/adaptive.md, "Margins").
    gate
        :math:`g`, the innovation gate in standard deviations of the innovation.
    min_gate
        :math:`\nu_{min}` (m): no innovation smaller than this is an outlier.
    stuck_samples
        Identical readings in a row that make the sensor *stuck*.
    stuck_tolerance
        How far (m) a repeated reading must be from the prediction to count as stuck.
    resync_samples
        Consecutive outliers after which the sensor is believed again.

    Raises
    ------
    ProblemError
        Naming the field: a non-positive or non-finite ``sigma_y``, ``force_rate`` or ``dt``.
    """

    def __init__(
        self,
        params: QuadrotorParams | None = None,
        dt: float = 0.025,
        *,
        sigma_y: float = 0.02,
        force_rate: float = 0.05,
        force_rate_fast: float = 0.4,
        rate_noise: float = 0.0,
        gate: float = 5.0,
        min_gate: float = 0.05,
        stuck_samples: int = 3,
        stuck_tolerance: float = 1e-4,
        resync_samples: int = 8,
    ) -> None:
        self.params = QuadrotorParams() if params is None else params
        if not isinstance(self.params, QuadrotorParams):
            raise ProblemError(f"params: expected QuadrotorParams, got {type(params).__name__}")
        self.dt = real("dt", dt, low=MIN_POSITIVE, max_abs=MAX_MAGNITUDE)
        self.sigma_y = real("sigma_y", sigma_y, low=MIN_POSITIVE, max_abs=1e3)
        self.force_rate = real("force_rate", force_rate, low=MIN_POSITIVE, max_abs=1e6)
        self.gate = real("gate", gate, low=1.0, max_abs=1e6)
        self.min_gate = real("min_gate", min_gate, low=0.0, max_abs=MAX_MAGNITUDE)
        self.stuck_samples = integer("stuck_samples", stuck_samples, low=2, high=10**6)
        self.stuck_tolerance = real("stuck_tolerance", stuck_tolerance, low=0.0, max_abs=1e6)
        self.resync_samples = integer("resync_samples", resync_samples, low=1, high=10**6)
        self.rate_noise = real("rate_noise", rate_noise, low=0.0, max_abs=1e6)
        self.force_rate_fast = real(
            "force_rate_fast", force_rate_fast, low=self.force_rate, max_abs=1e6
        )
        self.hover_thrust = self.params.hover_thrust
        A, B, C = force_model(self.params.mass, self.dt)
        self.A, self.B, self.C = A, B, C
        # scalar Python per sample: 3 states are cheaper than numpy's call overhead (and the
        # Riccati design takes the same rows)
        self._A = [[float(v) for v in row] for row in A]
        self.P_prior, self.K, S = self._design(self.force_rate)
        _, self.K_fast, S_fast = self._design(self.force_rate_fast)
        self.innovation_std = math.sqrt(S)
        self.threshold = max(self.gate * self.innovation_std, self.min_gate)
        self.threshold_fast = max(self.gate * math.sqrt(S_fast), self.min_gate)
        self._B = [float(v) for v in B]
        self._gains = ([float(v) for v in self.K], [float(v) for v in self.K_fast])
        self._thresholds = (self.threshold, self.threshold_fast)
        self._scales = (self.innovation_std, math.sqrt(S_fast))
        self._smooth = self.dt / (self.dt + 1.0)  # 1 s averages of the rate and the force
        self.reset()

    def _design(self, force_rate: float) -> tuple[np.ndarray, np.ndarray, float]:
        """The DARE prior covariance, the gain and the innovation variance for one :math:`q_F`
        (:func:`admc.estimation.riccati.filter_riccati`: the doubling algorithm the C ADMC
        repeats bitwise for its refreshes)."""
        r = self.sigma_y * self.sigma_y  # products, not **: C repeats them bitwise
        q = (0.0, self.rate_noise * self.rate_noise, force_rate * force_rate)
        P_rows = filter_riccati(self._A, q, r)
        if P_rows is None:
            raise ProblemError(
                f"sigma_y, force_rate: no filter for sigma_y = {self.sigma_y!r}, "
                f"force_rate = {force_rate!r} (the Riccati equation did not converge)"
            )
        S = P_rows[0][0] + r
        K = np.array([P_rows[i][0] / S for i in range(3)])
        if not (np.isfinite(K).all() and S > 0 and math.isfinite(S)):
            raise ProblemError("sigma_y, force_rate: the filter design is numerically singular")
        return np.array(P_rows), K, S

    def with_mass(self, mass: float) -> VerticalKalman:
        r"""The same filter re-derived for a model mass ``mass`` (a refreshed effective mass),
        carrying the state over: the force state becomes the residual of the new model,
        :math:`F' = F + (m' - m)g` (the same thrust balance), so nothing jumps. Pure: ``self``
        is unchanged; the caller swaps the result in (it costs two DAREs, ~1 ms)."""
        return self.redesigned(mass=mass)

    def redesigned(
        self,
        *,
        mass: float | None = None,
        sigma_y: float | None = None,
        force_rate: float | None = None,
    ) -> VerticalKalman:
        r"""The same filter re-derived for a model mass, a sensor noise :math:`\sigma_y` and a
        force random walk :math:`q_F` (each ``None``: as it is), the state carried over as
        :meth:`with_mass` does. ``force_rate_fast`` stays, raised to ``force_rate`` if below.
        Pure; two DAREs."""
        m = self.params.mass if mass is None else mass
        params = replace(self.params, mass=real("mass", m, low=MIN_POSITIVE, max_abs=1e6))
        rate = self.force_rate if force_rate is None else force_rate
        new = VerticalKalman(
            params,
            self.dt,
            sigma_y=self.sigma_y if sigma_y is None else sigma_y,
            force_rate=rate,
            force_rate_fast=max(self.force_rate_fast, rate),
            rate_noise=self.rate_noise,
            gate=self.gate,
            min_gate=self.min_gate,
            stuck_samples=self.stuck_samples,
            stuck_tolerance=self.stuck_tolerance,
            resync_samples=self.resync_samples,
        )
        h, v, f = self._x
        new._x = [h, v, f + (params.mass - self.params.mass) * self.params.gravity]
        new._started = self._started
        new._u_prev = self._u_prev
        new._last_y, new._repeats, new._outliers = self._last_y, self._repeats, self._outliers
        new.fault, new.fast, new.innovation = self.fault, self.fast, self.innovation
        new._jump, new._nu_prev, new._v_avg = self._jump, self._nu_prev, self._v_avg
        new.resync_shift = self.resync_shift
        new._f_avg = self._f_avg + (params.mass - self.params.mass) * self.params.gravity
        new.counts = dict(self.counts)
        return new

    @property
    def measurement(self) -> float:
        """The last reading the filter took as valid (NaN before the first)."""
        return self._last_y

    def reset(self, y: float | None = None) -> None:
        """At rest at altitude ``y`` (default: the first valid measurement), no force."""
        self._x = [0.0 if y is None else float(y), 0.0, 0.0]
        self._started = y is not None
        self._u_prev = self.hover_thrust
        self._last_y = math.nan
        self._repeats = 0
        self._outliers = 0
        self.fault = "ok"
        self.counts = dict.fromkeys(FAULTS, 0)
        self.fast = False
        self.innovation = 0.0
        self.resync_shift = 0.0
        self._jump = False
        self._nu_prev = math.nan  # the last sample's raw innovation (NaN: none to compare)
        self._v_avg = 0.0
        self._f_avg = 0.0

    @property
    def x(self) -> np.ndarray:
        r""":math:`[\hat h, \hat{\dot h}, \hat F]` (a copy)."""
        return np.array(self._x)

    @property
    def altitude(self) -> float:
        r""":math:`\hat h` (m)."""
        return self._x[0]

    @property
    def rate(self) -> float:
        r""":math:`\hat{\dot h}` (m/s)."""
        return self._x[1]

    @property
    def force(self) -> float:
        r""":math:`\hat F` (N, up)."""
        return self._x[2]

    @property
    def faulty(self) -> bool:
        """Whether the last measurement was rejected or clipped (integrators should hold)."""
        return self.fault not in ACCEPTED

    def record_applied(self, u: float) -> None:
        """The thrust the motors applied this sample (the next prediction's input)."""
        u = float(u)
        if abs(u) < MAX_MAGNITUDE:
            self._u_prev = u

    def update(self, y: float) -> float:
        r"""Take :math:`y(k)`; return :math:`\hat h(k)`."""
        y = float(y)
        self.resync_shift = 0.0
        nu_prev, self._nu_prev = self._nu_prev, math.nan
        if not self._started:
            if abs(y) < MAX_MAGNITUDE:
                self._x = [y, 0.0, 0.0]
                self._started = True
                self._last_y = y
                self._mark("ok")
            else:
                self._mark("invalid")
            return self._x[0]
        x0, x1, x2 = self._x
        du = self._u_prev - self.hover_thrust
        (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = self._A
        b0, b1, b2 = self._B
        p0 = a00 * x0 + a01 * x1 + a02 * x2 + b0 * du  # x⁻ = A x̂ + B (u - m g)
        p1 = a10 * x0 + a11 * x1 + a12 * x2 + b1 * du
        p2 = a20 * x0 + a21 * x1 + a22 * x2 + b2 * du
        if not abs(y) < MAX_MAGNITUDE:  # NaN fails too
            return self._predict(p0, p1, p2, "invalid")
        if y == self._last_y:
            self._repeats += 1
        else:
            self._repeats, self._last_y = 0, y
        if self._repeats >= self.stuck_samples - 1 and abs(y - p0) > self.stuck_tolerance:
            return self._predict(p0, p1, p2, "stuck")
        nu = y - p0
        fast = 1 if self.fast else 0
        threshold = self._thresholds[fast]
        self.innovation = nu / self._scales[fast]  # N(0, 1) while the model holds
        fault = "ok"
        if abs(nu) > threshold:
            if self._outliers == 0:  # a run of outliers starts: a jump, or a drift across?
                # (NaN after a rejected sample or at the start: the comparison is False)
                self._jump = abs(nu) > 2.0 * threshold or abs(nu - nu_prev) > threshold
            self._outliers += 1
            if self._outliers >= self.resync_samples:  # the sensor believed again
                self._x = [y, p1, p2]
                self._outliers = 0
                self.resync_shift = nu
                self._mark("resync")
                return y
            if self._jump:  # the reading jumped: a sensor fault, fly on the model
                return self._predict(p0, p1, p2, "outlier")
            # the innovation grew across the gate: the plant changed; Huber's clipped
            # innovation keeps following it at the gate's rate, and a lone spike that
            # crossed the gate gradually still moves the estimate by at most K·threshold
            self._nu_prev = nu
            nu = threshold if nu > 0 else -threshold
            fault = "outlier"
        else:
            self._outliers = 0
            self._nu_prev = nu
        k0, k1, k2 = self._gains[fast]
        x0, x1, x2 = p0 + k0 * nu, p1 + k1 * nu, p2 + k2 * nu
        self._x = [x0, x1, x2]
        if fault == "ok":  # the slow averages the prediction falls back on
            b = self._smooth
            self._v_avg += b * (x1 - self._v_avg)
            self._f_avg += b * (x2 - self._f_avg)
        self._mark(fault)
        return x0

    def _predict(self, p0: float, p1: float, p2: float, fault: str) -> float:
        """No correction: the prediction is the estimate. On entering an invalid or stuck
        fault (which can last seconds) the rate and the force restart from their slow
        averages, so dead reckoning does not integrate the last sample's noise (a 0.1 N force
        error is 2 m after 5 s). A jump's run of outliers lasts at most ``resync_samples``
        samples and keeps them: over 0.2 s the vehicle's momentum matters more than their
        noise (a drift's end at 1 cm, the worst of 16 seeds: 4.0 cm beyond the PID alone's
        peak with the averages, 1.9 cm with the estimates; docs/adaptive.md item 2)."""
        if fault != "outlier" and self.fault not in ("invalid", "stuck"):
            p1, p2 = self._v_avg, self._f_avg
        self._x = [p0, p1, p2]
        self._mark(fault)
        return p0

    def _mark(self, fault: str) -> None:
        self.fault = fault
        self.counts[fault] += 1
