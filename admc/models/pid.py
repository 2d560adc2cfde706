r"""Discrete PID with filtered derivative and back-calculation anti-windup; altitude tuning.

The paper stabilises the altitude loop with a PID (§2.2) before identifying the closed-loop
ARX of eqs. (6)-(7), and uses it as the baseline of §4. Here, with :math:`e = r - y`,

.. math::

    v_k &= u_0 + k_p (\beta r_k - y_k) + I_k + D_k, \qquad
    u_k = \mathrm{sat}_{[u_{min}, u_{max}]}(v_k) \\
    D_k &= \frac{T_f}{T_f + \Delta t} D_{k-1} - \frac{k_d}{T_f + \Delta t}(y_k - y_{k-1}) \\
    I_{k+1} &= I_k + k_i \Delta t\, e_k + \frac{\Delta t}{T_t}(u_k - v_k)

- set-point weight :math:`\beta` on the proportional term (default 1: plain error feedback,
  :math:`k_p e_k`; :math:`\beta = 0` is I-PD, which removes the set-point zero);
- derivative on the measurement (no kick on set-point steps) through the first-order filter
  :math:`-k_d s / (1 + T_f s)`, discretised by backward Euler (stable for every
  :math:`T_f \ge 0`);
- forward-Euler integral, updated after the output (so :math:`u_k` does not wait for it);
- anti-windup by back-calculation (Åström & Hägglund): the integral is pulled towards the
  value that makes :math:`v = u` with tracking time :math:`T_t` (default
  :math:`\sqrt{T_i T_d} = \sqrt{k_d / k_i}`).

As transfer functions (used for the loop analysis) :math:`U = C_r(z) R - C_y(z) Y` with

.. math::

    C_r(z) = \beta k_p + \frac{k_i \Delta t}{z - 1}, \qquad
    C_y(z) = k_p + \frac{k_i \Delta t}{z - 1} + \frac{k_d (z - 1)}{(T_f + \Delta t) z - T_f}.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported where used: python-control costs ~1 s to import
    import control
import numpy as np
import numpy.typing as npt

from .._validate import MAX_MAGNITUDE, boolean, instance, real
from ..exceptions import ProblemError
from .quadrotor import QuadrotorParams

FloatArray = npt.NDArray[np.float64]


def _real(name: str, value: float, *, lo: float = -math.inf, strict: bool = False) -> float:
    return real(name, value, low=lo, low_open=strict, allow_inf=True)


@dataclass(frozen=True)
class PIDGains:
    r"""Gains, limits and sample time of :class:`PID`.

    Parameters
    ----------
    kp, ki, kd
        Proportional (per unit of :math:`y`), integral (per unit·s) and derivative (per unit/s)
        gains, all :math:`\ge 0` and finite: the loop is direct-acting (more output raises
        :math:`y`).
    tf
        Derivative filter time constant :math:`T_f \ge 0` (s); :math:`T_f = T_d / N` with
        :math:`T_d = k_d / k_p`. 0 gives a backward difference.
    u_min, u_max
        Output limits, :math:`u_{min} < u_{max}` (infinite allowed).
    dt
        Sample time :math:`\Delta t > 0` (s); default the paper's 0.025 s (§4).
    u_offset
        Feed-forward :math:`u_0` added to the PID sum (the hover thrust :math:`m g` here).
    tt
        Back-calculation tracking time :math:`T_t \ge \Delta t` (s); ``None`` picks
        :attr:`tracking_time`'s default.
    anti_windup
        ``False`` disables back-calculation (plain integration, output still clamped); for
        comparisons.
    setpoint_weight
        :math:`\beta \in [0, 1]` on the set-point in the proportional term; 1 (default) is
        the textbook :math:`k_p e`.

    Raises
    ------
    ProblemError
        Naming the field, for negative, non-finite or inconsistent values.
    """

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    tf: float = 0.0
    u_min: float = -math.inf
    u_max: float = math.inf
    dt: float = 0.025
    u_offset: float = 0.0
    tt: float | None = None
    anti_windup: bool = True
    setpoint_weight: float = 1.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "tf", "u_offset"):
            v = _real(name, getattr(self, name), lo=-math.inf if name == "u_offset" else 0.0)
            if not abs(v) < MAX_MAGNITUDE:
                raise ProblemError(f"{name}: must be finite, of magnitude < 1e100, got {v!r}")
            object.__setattr__(self, name, v)
        object.__setattr__(self, "dt", _real("dt", self.dt, lo=0.0, strict=True))
        if not math.isfinite(self.dt):
            raise ProblemError(f"dt: must be finite, got {self.dt!r}")
        u_min, u_max = _real("u_min", self.u_min), _real("u_max", self.u_max)
        if u_min == math.inf:
            raise ProblemError("u_min: +inf is not a lower limit")
        if u_max == -math.inf:
            raise ProblemError("u_max: -inf is not an upper limit")
        if not u_min < u_max:
            raise ProblemError(f"u_min, u_max: need u_min < u_max, got {u_min!r} >= {u_max!r}")
        object.__setattr__(self, "u_min", u_min)
        object.__setattr__(self, "u_max", u_max)
        if self.tt is not None:
            tt = _real("tt", self.tt, lo=self.dt)
            if not math.isfinite(tt):
                raise ProblemError(f"tt: must be finite, got {tt!r}")
            object.__setattr__(self, "tt", tt)
        beta = _real("setpoint_weight", self.setpoint_weight, lo=0.0)
        if beta > 1.0:
            raise ProblemError(f"setpoint_weight: must lie in [0, 1], got {beta!r}")
        object.__setattr__(self, "setpoint_weight", beta)
        object.__setattr__(self, "anti_windup", boolean("anti_windup", self.anti_windup))

    @property
    def tracking_time(self) -> float:
        r""":math:`T_t`: ``tt`` if given, else :math:`\sqrt{T_i T_d} = \sqrt{k_d/k_i}`, else
        :math:`T_i = k_p/k_i` (PI), never below :math:`\Delta t`."""
        if self.tt is not None:
            return self.tt
        if self.ki > 0.0 and self.kd > 0.0:
            return max(math.sqrt(self.kd / self.ki), self.dt)
        if self.ki > 0.0 and self.kp > 0.0:
            return max(self.kp / self.ki, self.dt)
        return self.dt

    @property
    def filter_n(self) -> float:
        r""":math:`N = T_d / T_f = k_d / (k_p T_f)` (``inf`` without filter or P)."""
        if self.tf == 0.0 or self.kp == 0.0:
            return math.inf
        return self.kd / (self.kp * self.tf)


class PID:
    """Discrete PID of the module docstring: ``u = pid.step(y, setpoint)``.

    Parameters
    ----------
    gains
        Validated gains and limits.

    Notes
    -----
    The first sample initialises :math:`y_{k-1} = y_k`, so starting never kicks. A non-finite
    ``y`` or ``setpoint``, or one of magnitude at least ``MAX_MAGNITUDE`` (1e100), does not
    raise inside the loop: the last output is held and the state is left unchanged
    (``last_held`` says so).
    """

    def __init__(self, gains: PIDGains) -> None:
        if not isinstance(gains, PIDGains):
            raise ProblemError(f"gains: expected PIDGains, got {type(gains).__name__}")
        self.gains = gains
        self._k_t = gains.dt / gains.tracking_time
        self.reset()

    def reset(self) -> None:
        """Forget the integral, derivative and previous measurement; the feed-forward back to
        the gains' :math:`u_0`, the gains and the derivative filter to the nominal ones,
        integration on."""
        g = self.gains
        self._a_d = g.tf / (g.tf + g.dt)
        self._b_d = g.kd / (g.tf + g.dt)
        self.offset = g.u_offset
        self.gain_scale = 1.0
        self.filter_scale = 1.0
        self.integrate = True
        self.integral = 0.0
        self.derivative = 0.0
        self._y_prev: float | None = None
        self.last_unsaturated = self.gains.u_offset
        self.last_output = min(max(self.gains.u_offset, self.gains.u_min), self.gains.u_max)
        self.last_held = False

    def step(self, y: float, setpoint: float) -> float:
        """One sample: measurement ``y`` and ``setpoint`` in, clamped output ``u`` out."""
        g = self.gains
        y, r = float(y), float(setpoint)
        if not (abs(y) < MAX_MAGNITUDE and abs(r) < MAX_MAGNITUDE):  # NaN fails too
            # y = 1e308 made v = -inf and the back-calculated integral NaN for ever after
            self.last_held = True
            return self.last_output
        self.last_held = False
        e = r - y
        y_prev = y if self._y_prev is None else self._y_prev
        s = self.gain_scale
        self.derivative = self._a_d * self.derivative - s * self._b_d * (y - y_prev)
        v = self.offset + s * g.kp * (g.setpoint_weight * r - y) + self.integral + self.derivative
        u = min(max(v, g.u_min), g.u_max)
        if self.integrate:
            self.integral += s * g.ki * g.dt * e
        if g.anti_windup and self.integrate:
            self.integral += self._k_t * (u - v)
        self._y_prev = y
        self.last_unsaturated = v
        self.last_output = u
        return u

    def set_gain_scale(self, scale: float) -> None:
        r"""Scale :math:`k_p, k_i, k_d` by ``scale`` (> 0) from now on, bumplessly (the integral
        and the filtered derivative keep their values). The altitude gains of
        :func:`tune_altitude_pid` are proportional to the mass, so ``scale`` = :math:`\hat m /
        m` re-derives them for an estimated mass. Non-finite or non-positive values are
        ignored."""
        scale = float(scale)
        if 0.0 < scale < MAX_MAGNITUDE:
            self.gain_scale = scale

    def set_filter_scale(self, scale: float) -> None:
        r"""The derivative filter's time constant :math:`T_f` times ``scale`` (> 0) from now on,
        bumplessly (the filtered derivative keeps its value): :math:`N` becomes
        :math:`N/\text{scale}`. With :meth:`set_gain_scale`'s same ``scale`` the derivative's
        high-frequency gain :math:`k_d/T_f = N k_p` — the controller's high-frequency gain is
        :math:`k_p(1 + N)`, the gain at which the measurement noise reaches the output
        (Åström & Hägglund, *Advanced PID Control*, ISA 2006, ch. 3, on filtering the
        derivative) — stays the nominal design's. Non-finite or non-positive values are
        ignored."""
        scale = float(scale)
        if 0.0 < scale < MAX_MAGNITUDE:
            g = self.gains
            tf = g.tf * scale
            self._a_d = tf / (tf + g.dt)
            self._b_d = g.kd / (tf + g.dt)
            self.filter_scale = scale

    def shift_origin(self, delta: float) -> None:
        r"""The measurement's origin moved by ``delta`` (a re-referenced sensor, with the
        set-point moved by the same amount by whoever gives it): the filtered derivative, on the
        measurement, must not see the jump, so the previous measurement moves with it. With
        :math:`\beta = 1` the PID is then translation invariant: ``step(y + δ, r + δ)`` gives
        what ``step(y, r)`` would have. Non-finite values are ignored."""
        delta = float(delta)
        if abs(delta) < MAX_MAGNITUDE and self._y_prev is not None:
            self._y_prev += delta

    def set_feed_forward(self, u0: float) -> None:
        r"""Set the feed-forward :math:`u_0` of the PID sum (default the gains' ``u_offset``,
        the nominal hover thrust); an estimated force or hover thrust enters here, so the clamp
        and the anti-windup act on the total. Non-finite values are ignored."""
        u0 = float(u0)
        if abs(u0) < MAX_MAGNITUDE:
            self.offset = u0

    def record_applied(self, u: float) -> None:
        r"""Track the input the actuator really applied at the last step (e.g. slew-limited).

        With anti-windup the back-calculation then uses :math:`u^{applied}_k - v_k` instead
        of :math:`u_k - v_k`: the integral is corrected by
        :math:`\frac{\Delta t}{T_t}(u^{applied}_k - u_k)`. Non-finite values are ignored.
        """
        u = float(u)
        if not math.isfinite(u):
            return
        if self.gains.anti_windup and self.integrate:
            self.integral += self._k_t * (u - self.last_output)
        self.last_output = u


# --------------------------------------------------------------------------- altitude loop


def tune_altitude_pid(
    params: QuadrotorParams | None = None,
    dt: float = 0.025,
    *,
    omega: float = 3.0,
    zeta: float = 1.0,
    real_pole: float = 0.9,
    n_filter: float = 20.0,
) -> PIDGains:
    r"""Altitude PID by pole placement on the hover altitude channel :math:`1/(m s^2)`.

    With :math:`u_1 = m g + \text{PID}(h_{ref} - h)` and the ideal PID, the closed loop's
    characteristic polynomial is :math:`m s^3 + k_d s^2 + k_p s + k_i`; matching it to
    :math:`m (s + a)(s^2 + 2\zeta\omega s + \omega^2)` gives

    .. math::

        k_d = m(a + 2\zeta\omega), \qquad k_p = m(\omega^2 + 2\zeta\omega a), \qquad
        k_i = m a \omega^2, \qquad T_f = \frac{k_d}{N k_p}.

    The default :math:`a = 0.9` rad/s puts the slow pole at :math:`e^{-a\Delta t} = 0.978`,
    the dominant pole of the paper's identified closed loop (eq. (6)); :math:`\omega = 3`
    rad/s, :math:`\zeta = 1`, :math:`N = 20` keep the discrete loop (ZOH plant, filtered
    derivative) at :math:`\ge 50°` phase margin and :math:`\ge 6` dB gain margin on both sides
    (check with :func:`altitude_loop_margins`). Output limits are :math:`[0, T_{max}]`,
    feed-forward :math:`m g` (nominal mass).
    """
    p = QuadrotorParams() if params is None else params
    instance("params", p, QuadrotorParams, "admc.QuadrotorParams or None")
    for name, v in (
        ("dt", dt),
        ("omega", omega),
        ("zeta", zeta),
        ("real_pole", real_pole),
        ("n_filter", n_filter),
    ):
        x = _real(name, v, lo=0.0, strict=True)
        if not math.isfinite(x):
            raise ProblemError(f"{name}: must be finite, got {x!r}")
    m, a, w = p.mass, float(real_pole), float(omega)
    kd = m * (a + 2.0 * zeta * w)
    kp = m * (w * w + 2.0 * zeta * w * a)
    ki = m * a * w * w
    return PIDGains(
        kp=kp,
        ki=ki,
        kd=kd,
        tf=kd / (n_filter * kp),
        u_min=0.0,
        u_max=p.max_thrust,
        dt=float(dt),
        u_offset=p.hover_thrust,
    )


def pid_transfer_functions(
    gains: PIDGains,
) -> tuple[control.TransferFunction, control.TransferFunction]:
    r"""The unsaturated PID as :math:`(C_r(z), C_y(z))`, :math:`U = C_r R - C_y Y` (no offset)."""
    import control

    num_r, num_y, den = _pid_polynomials(gains)
    return control.tf(num_r, den, gains.dt), control.tf(num_y, den, gains.dt)


def altitude_plant_tf(params: QuadrotorParams, dt: float) -> control.TransferFunction:
    r"""ZOH altitude channel :math:`G(z) = \frac{\Delta t^2}{2m}\frac{z + 1}{(z - 1)^2}`."""
    import control

    num, den = _plant_polynomials(params, dt)
    return control.tf(num, den, dt)


def altitude_loop(gains: PIDGains, params: QuadrotorParams) -> control.TransferFunction:
    r"""Loop transfer function :math:`L(z) = C_y(z) G(z)` of the altitude loop at hover."""
    import control

    _, num_y, den_c = _pid_polynomials(gains)
    num_g, den_g = _plant_polynomials(params, gains.dt)
    return control.tf(np.polymul(num_y, num_g), np.polymul(den_c, den_g), gains.dt)


def altitude_closed_loop(gains: PIDGains, params: QuadrotorParams) -> control.TransferFunction:
    r""":math:`h_{ref} \to h`: :math:`T(z) = C_r G / (1 + C_y G)`, unsaturated, at hover.

    Built from the polynomials directly, so no pole-zero pair needs cancelling.
    """
    import control

    num_r, _, _, num_g, _, den = _closed_loop_polynomials(gains, params)
    return control.tf(np.polymul(num_r, num_g), den, gains.dt)


def command_to_thrust(gains: PIDGains, params: QuadrotorParams) -> control.TransferFunction:
    r""":math:`h_{ref} \to u_1`: :math:`C_r / (1 + C_y G)`, unsaturated, at hover (thrust
    deviation from the hover thrust). Its step response is what a DMC on the altitude command
    needs to predict the thrust the PID will ask for."""
    import control

    num_r, _, _, _, den_g, den = _closed_loop_polynomials(gains, params)
    return control.tf(np.polymul(num_r, den_g), den, gains.dt)


@dataclass(frozen=True)
class LoopMargins:
    r"""Stability margins of the discrete altitude loop (python-control ``stability_margins``).

    The loop has three poles at :math:`z = 1` (double integrator and PI), so its phase starts
    at -270° and it is *conditionally* stable: there is an upper gain margin (how much the gain
    may grow) and a lower one (how much it may shrink). ``control.margin`` reports whichever is
    nearer 0 dB; both are given here.

    Attributes
    ----------
    gain_margin, gain_margin_db
        Upper gain margin (> 1) and in dB; ``inf`` if the phase never crosses -180° above
        the crossover.
    lower_gain_margin, lower_gain_margin_db
        Lower gain margin (< 1) and in dB (negative); 0 / ``-inf`` if none.
    phase_margin
        Degrees, at the gain crossover.
    crossover_frequency
        Gain crossover :math:`\omega_c` (rad/s).
    phase_crossover_frequencies
        Frequencies (rad/s) where the phase crosses -180°.
    stability_margin
        :math:`\min_\omega |1 + L|` (inverse of the peak sensitivity).
    """

    gain_margin: float
    gain_margin_db: float
    lower_gain_margin: float
    lower_gain_margin_db: float
    phase_margin: float
    crossover_frequency: float
    phase_crossover_frequencies: tuple[float, ...]
    stability_margin: float


def altitude_loop_margins(gains: PIDGains, params: QuadrotorParams) -> LoopMargins:
    """Gain, phase and stability margins and crossover of :func:`altitude_loop`.

    Crossings that the polynomial root finder reports at loop gains above 1e6 (frequencies
    where :math:`(z-1)^3` is below rounding) are numerical artefacts and are dropped.
    """
    import control

    loop = altitude_loop(gains, params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        gm, pm, sm, w180, wc, _ = control.stability_margins(loop, returnall=True, method="poly")
    gm, pm, sm = np.atleast_1d(gm), np.atleast_1d(pm), np.atleast_1d(sm)
    w180, wc = np.atleast_1d(w180), np.atleast_1d(wc)
    keep = (gm > 1e-6) & (gm < 1e6)
    gm, w180 = gm[keep], w180[keep]
    upper = gm[gm > 1.0]
    lower = gm[gm < 1.0]
    gm_up = float(upper.min()) if upper.size else math.inf
    gm_lo = float(lower.max()) if lower.size else 0.0
    if pm.size:
        i = int(np.argmin(np.abs(pm)))
        pm_deg, w_c = float(pm[i]), float(wc[i])
    else:
        pm_deg, w_c = math.inf, math.nan
    with np.errstate(divide="ignore"):
        return LoopMargins(
            gain_margin=gm_up,
            gain_margin_db=float(20.0 * np.log10(gm_up)),
            lower_gain_margin=gm_lo,
            lower_gain_margin_db=float(20.0 * np.log10(gm_lo)),
            phase_margin=pm_deg,
            crossover_frequency=w_c,
            phase_crossover_frequencies=tuple(float(w) for w in np.sort(w180)),
            stability_margin=float(sm.min()) if sm.size else math.nan,
        )


def altitude_pid(params: QuadrotorParams | None = None, dt: float = 0.025, **tuning: float) -> PID:
    """A :class:`PID` with :func:`tune_altitude_pid` gains (keyword arguments passed on)."""
    return PID(tune_altitude_pid(params, dt, **tuning))


# --------------------------------------------------------------------------- polynomials


def _pid_polynomials(g: PIDGains) -> tuple[FloatArray, FloatArray, FloatArray]:
    # common denominator (z - 1)((Tf + dt) z - Tf), numerators in descending powers of z
    filt = np.array([g.tf + g.dt, -g.tf])
    den = np.polymul([1.0, -1.0], filt)
    num_i = g.ki * g.dt * filt
    num_r = np.polyadd(g.setpoint_weight * g.kp * den, num_i)
    num_y = np.polyadd(np.polyadd(g.kp * den, num_i), g.kd * np.polymul([1.0, -1.0], [1.0, -1.0]))
    return (
        np.asarray(num_r, dtype=np.float64),
        np.asarray(num_y, dtype=np.float64),
        np.asarray(den, dtype=np.float64),
    )


def _closed_loop_polynomials(
    gains: PIDGains, params: QuadrotorParams
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(num_r, num_y, den_c, num_g, den_g, den)``: the PID's and the plant's polynomials and
    the closed loop's characteristic polynomial :math:`den_c den_g + num_y num_g`."""
    num_r, num_y, den_c = _pid_polynomials(gains)
    num_g, den_g = _plant_polynomials(params, gains.dt)
    den = np.asarray(np.polyadd(np.polymul(den_c, den_g), np.polymul(num_y, num_g)), dtype=float)
    return num_r, num_y, den_c, num_g, den_g, den


def _plant_polynomials(params: QuadrotorParams, dt: float) -> tuple[FloatArray, FloatArray]:
    c = dt * dt / (2.0 * params.mass)
    return np.array([c, c]), np.array([1.0, -2.0, 1.0])
