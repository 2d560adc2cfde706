"""The §4 test cases as data: set-point, force disturbance, gust, noise, mass and thrust profiles.

Every scenario starts at hover at ``h0`` and is a frozen, validated :class:`Scenario`; the
simulator asks it for the set-point, the disturbance force, the noise level, the mass and the
rotor efficiency at each sample, and for the whole gust sequence once (:meth:`Scenario.gust_force`).
:data:`SCENARIOS` holds the paper's cases (Figs 7-10) and the cases where the plant really changes,
which it leaves out (payloads, a thrust loss, a random gust); the sampling-time observation of §4
is any of them run at another ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from .._validate import MAX_MAGNITUDE, choice, instance, integer, real
from ..exceptions import ProblemError

Reference = Literal["hold", "step", "ramp", "sinusoid"]
SensorFault = Literal["none", "stuck", "spike", "nan", "dropout", "bias", "drift"]
#: The altimeter faults :class:`Scenario` can inject (``sensor_fault``).
SENSOR_FAULTS = ("none", "stuck", "spike", "nan", "dropout", "bias", "drift")


@dataclass(frozen=True)
class Scenario:
    r"""One closed-loop test case.

    Parameters
    ----------
    name
        Label used in traces and reports.
    reference
        ``"hold"`` (stay at ``h0``), ``"step"`` (to ``h0 + amplitude`` at ``t_ref``), ``"ramp"``
        (slope ``amplitude`` m/s from ``t_ref`` until ``t_ref + ramp_duration``, then hold), or
        ``"sinusoid"`` (``h0 + amplitude·sin(2π·frequency·(t − t_ref))`` after ``t_ref``).
    amplitude
        Step size (m), ramp slope (m/s) or sine amplitude (m).
    t_ref
        When the reference starts to move (s).
    frequency
        Sine frequency (Hz).
    ramp_duration
        How long the ramp climbs (s).
    disturbance
        Step force (N, positive up) applied from ``t_dist`` for ``dist_duration`` seconds.
    noise_std
        Standard deviation of white Gaussian measurement noise on the altitude (m).
    mass_change
        The mass (kg) after ``t_mass`` (a payload picked up or dropped); ``None`` for none.
    thrust_efficiency
        Rotor efficiency :math:`\eta \in (0, 1]` after ``t_thrust``: every rotor then gives
        :math:`\eta` of the thrust it is commanded (:meth:`admc.Quadrotor.set_thrust_efficiency`);
        ``None`` for none.
    gust_std
        Stationary standard deviation :math:`\sigma_g` (N) of a random vertical gust force,
        active from ``t_gust`` for ``gust_duration`` seconds (:meth:`gust_force`); 0 for none.
    gust_tau
        Correlation time :math:`\tau_g` (s) of the gust (its low-pass time constant).
    sensor_fault
        An altimeter fault from ``t_fault`` for ``fault_duration`` seconds: ``"stuck"`` (the
        reading freezes at its last value), ``"spike"`` (one sample off by ``fault_size`` m,
        at ``t_fault``), ``"nan"`` (no number: NaN), ``"dropout"`` (the reading is 0 m),
        ``"bias"`` (``fault_size`` m added), ``"drift"`` (``fault_size`` m/s of growing
        offset); ``"none"`` (default).
    t_fault, fault_duration, fault_size
        Onset (s), length (s) and size (m, or m/s for a drift) of the fault.
    h0
        Initial and base altitude (m).
    t_end
        Duration (s).
    """

    name: str
    reference: Reference = "hold"
    amplitude: float = 0.0
    t_ref: float = 1.0
    frequency: float = 0.1
    ramp_duration: float = math.inf
    disturbance: float = 0.0
    t_dist: float = 0.0
    dist_duration: float = math.inf
    noise_std: float = 0.0
    mass_change: float | None = None
    t_mass: float = 0.0
    thrust_efficiency: float | None = None
    t_thrust: float = 0.0
    gust_std: float = 0.0
    gust_tau: float = 1.0
    t_gust: float = 0.0
    gust_duration: float = math.inf
    sensor_fault: SensorFault = "none"
    t_fault: float = 5.0
    fault_duration: float = 0.0
    fault_size: float = 0.0
    h0: float = 1.0
    t_end: float = 20.0

    def __post_init__(self) -> None:
        instance("name", self.name, str, "a str")
        choice("reference", self.reference, ("hold", "step", "ramp", "sinusoid"))
        choice("sensor_fault", self.sensor_fault, SENSOR_FAULTS)
        for name in (
            "amplitude",
            "t_ref",
            "frequency",
            "disturbance",
            "t_dist",
            "noise_std",
            "t_mass",
            "t_thrust",
            "gust_std",
            "gust_tau",
            "t_gust",
            "t_fault",
            "fault_size",
            "h0",
            "t_end",
        ):
            v = real(name, getattr(self, name), max_abs=MAX_MAGNITUDE)
            object.__setattr__(self, name, v)
        for name in ("ramp_duration", "dist_duration", "gust_duration", "fault_duration"):
            v = real(name, getattr(self, name), low=0.0, allow_inf=True, max_abs=MAX_MAGNITUDE)
            object.__setattr__(self, name, v)
        if self.t_end <= 0:
            raise ProblemError(f"t_end: must be > 0, got {self.t_end}")
        if self.noise_std < 0:
            raise ProblemError(f"noise_std: must be >= 0, got {self.noise_std}")
        if self.frequency <= 0:
            raise ProblemError(f"frequency: must be > 0, got {self.frequency}")
        if self.gust_std < 0:
            raise ProblemError(f"gust_std: must be >= 0, got {self.gust_std}")
        if self.gust_tau <= 0:
            raise ProblemError(f"gust_tau: must be > 0, got {self.gust_tau}")
        if self.mass_change is not None:
            m = real("mass_change", self.mass_change, low=0.0, low_open=True, max_abs=1e100)
            object.__setattr__(self, "mass_change", m)
        if self.thrust_efficiency is not None:
            eta = real(
                "thrust_efficiency", self.thrust_efficiency, low=0.0, low_open=True, high=1.0
            )
            object.__setattr__(self, "thrust_efficiency", eta)

    @property
    def onset(self) -> float | None:
        """When the plant is first disturbed: the step force, the payload, the thrust loss or
        the gust (the earliest of those present); ``None`` for an undisturbed case."""
        times = []
        if self.disturbance:
            times.append(self.t_dist)
        if self.mass_change is not None:
            times.append(self.t_mass)
        if self.thrust_efficiency is not None:
            times.append(self.t_thrust)
        if self.gust_std:
            times.append(self.t_gust)
        return min(times) if times else None

    def sensor_faults(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The fault at the sample times ``t``: ``(offset, replace, hold)``.

        The reading is ``y + offset`` (NaN during a ``"nan"`` fault) where ``replace`` is NaN,
        else ``replace`` (0 during a ``"dropout"``); where ``hold`` is true it is the last
        reading before the fault instead (``"stuck"``).
        """
        offset = np.zeros(t.size)
        replace = np.full(t.size, math.nan)
        hold = np.zeros(t.size, dtype=bool)
        kind = self.sensor_fault
        if kind == "none":
            return offset, replace, hold
        window = (t >= self.t_fault) & (t < self.t_fault + self.fault_duration)
        if kind == "spike":
            first = np.flatnonzero(t >= self.t_fault)[:1]
            offset[first] = self.fault_size
        elif kind == "bias":
            offset[window] = self.fault_size
        elif kind == "drift":
            offset[window] = self.fault_size * (t[window] - self.t_fault)
        elif kind == "nan":
            offset[window] = math.nan
        elif kind == "dropout":
            replace[window] = 0.0
        else:  # stuck
            hold[window] = True
        return offset, replace, hold

    def setpoint(self, t: float) -> float:
        """Altitude set-point :math:`h^{sp}(t)` (m)."""
        if self.reference == "hold" or t < self.t_ref:
            return self.h0
        tau = t - self.t_ref
        if self.reference == "step":
            return self.h0 + self.amplitude
        if self.reference == "ramp":
            return self.h0 + self.amplitude * min(tau, self.ramp_duration)
        return self.h0 + self.amplitude * math.sin(2 * math.pi * self.frequency * tau)

    def disturbance_force(self, t: float) -> float:
        """External vertical force (N, positive up) at ``t``."""
        if self.disturbance and self.t_dist <= t < self.t_dist + self.dist_duration:
            return self.disturbance
        return 0.0

    def mass(self, t: float, nominal: float) -> float:
        """Vehicle mass at ``t``."""
        if self.mass_change is not None and t >= self.t_mass:
            return self.mass_change
        return nominal

    def efficiency(self, t: float) -> float:
        r"""Rotor efficiency :math:`\eta` at ``t`` (1 before ``t_thrust`` or without a loss)."""
        if self.thrust_efficiency is not None and t >= self.t_thrust:
            return self.thrust_efficiency
        return 1.0

    def setpoints(self, t: np.ndarray) -> np.ndarray:
        """:meth:`setpoint` at every element of ``t`` (any shape), bitwise the scalar values.

        ``hold``, ``step`` and ``ramp`` are the scalar method's operations elementwise (the
        same IEEE roundings); a ``sinusoid`` asks :meth:`setpoint` once per distinct time
        (``math.sin``, not numpy's, which may differ in the last bit), and so does a subclass
        that overrides :meth:`setpoint`.
        """
        t = np.asarray(t, dtype=np.float64)
        if self.reference == "sinusoid" or type(self).setpoint is not Scenario.setpoint:
            distinct, where = np.unique(t, return_inverse=True)
            values = np.array([self.setpoint(v) for v in distinct.tolist()], dtype=np.float64)
            return values[where.reshape(t.shape)]
        out = np.full(t.shape, self.h0)
        moved = ~(t < self.t_ref)
        if self.reference == "step":
            out[moved] = self.h0 + self.amplitude
        elif self.reference == "ramp":
            tau = t[moved] - self.t_ref
            out[moved] = self.h0 + self.amplitude * np.minimum(tau, self.ramp_duration)
        return out

    def profiles(self, t: np.ndarray, nominal: float) -> tuple[np.ndarray, ...]:
        """:meth:`disturbance_force`, :meth:`mass` and :meth:`efficiency` at the times ``t``
        (1-D), bitwise the scalar methods' values: ``(force, mass, efficiency)`` (a subclass
        overriding any of them is asked per time, as the simulation loop used to)."""
        t = np.asarray(t, dtype=np.float64)
        cls = type(self)
        if (
            cls.disturbance_force is not Scenario.disturbance_force
            or cls.mass is not Scenario.mass
            or cls.efficiency is not Scenario.efficiency
        ):
            times = t.tolist()
            return (
                np.array([self.disturbance_force(v) for v in times], dtype=np.float64),
                np.array([self.mass(v, nominal) for v in times], dtype=np.float64),
                np.array([self.efficiency(v) for v in times], dtype=np.float64),
            )
        force = np.zeros(t.shape)
        if self.disturbance:
            force[(self.t_dist <= t) & (t < self.t_dist + self.dist_duration)] = self.disturbance
        mass = np.full(t.shape, float(nominal))
        if self.mass_change is not None:
            mass[t >= self.t_mass] = self.mass_change
        eta = np.ones(t.shape)
        if self.thrust_efficiency is not None:
            eta[t >= self.t_thrust] = self.thrust_efficiency
        return force, mass, eta

    def gust_force(self, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
        r"""The random gust force (N, positive up) at the samples :math:`t_k = k\,dt`, k < n.

        A vertical force that is an Ornstein-Uhlenbeck process (white noise through a
        first-order low-pass of time constant :math:`\tau_g`), sampled exactly at
        :math:`t_k` and held over each sample like the step disturbance:

        .. math::

            g_0 = \sigma_g\, w_0, \qquad
            g_j = a\,g_{j-1} + \sigma_g \sqrt{1 - a^2}\; w_j, \qquad
            a = e^{-dt/\tau_g}, \qquad w_j \sim \mathcal N(0, 1),

        over the samples :math:`j = 0, 1, \dots` of the window
        :math:`t_{gust} \le t_k < t_{gust} + T_{gust}` (``t_gust``, ``gust_duration``), and 0
        outside it. This is the exact discretisation of
        :math:`\tau_g \dot g = -g + \sigma_g \sqrt{2\tau_g}\,\xi(t)` with :math:`\xi` white.
        It starts from the **stationary** distribution,
        :math:`g_0 \sim \mathcal N(0, \sigma_g^2)`, so every sample of the window has standard
        deviation :math:`\sigma_g` and lag-1 correlation :math:`a` (no onset transient; the
        force may jump at both ends of the window). Draws one normal per sample of the window
        from ``rng`` and none when ``gust_std`` is 0 (:func:`admc.simulate` passes a stream
        independent of the measurement noise).

        Parameters
        ----------
        n
            Number of samples.
        dt
            Sampling time (s), > 0.
        rng
            Source of the innovations :math:`w_j`.
        """
        n = integer("n", n, low=0)
        dt = real("dt", dt, low=0.0, low_open=True)
        out = np.zeros(n)
        if self.gust_std == 0.0:
            return out
        t = np.arange(int(n)) * dt
        window = np.flatnonzero((t >= self.t_gust) & (t < self.t_gust + self.gust_duration))
        if window.size == 0:
            return out
        a = math.exp(-dt / self.gust_tau)
        w = rng.standard_normal(window.size)
        g = np.empty(window.size)
        g[0] = self.gust_std * w[0]
        b = self.gust_std * math.sqrt(1.0 - a * a)
        for j in range(1, window.size):
            g[j] = a * g[j - 1] + b * w[j]
        out[window] = g
        return out

    def with_(self, **changes: object) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


#: The paper's §4 cases and the cases where the plant really changes, which it leaves out.
SCENARIOS: dict[str, Scenario] = {
    "step": Scenario("step", reference="step", amplitude=1.0, t_ref=1.0, t_end=15.0),
    # Fig. 7: a ramp reference
    "ramp": Scenario(
        "ramp", reference="ramp", amplitude=0.2, t_ref=1.0, ramp_duration=10.0, t_end=20.0
    ),
    # Fig. 8: a sinusoidal reference
    "sinusoid": Scenario(
        "sinusoid", reference="sinusoid", amplitude=0.5, frequency=0.1, t_ref=1.0, t_end=25.0
    ),
    # Fig. 9: a step force disturbance at hover (a downward gust of 1 N, 19 % of the weight)
    "disturbance": Scenario(
        "disturbance", disturbance=-1.0, t_dist=2.0, dist_duration=8.0, t_end=20.0
    ),
    # Fig. 10: measurement noise at hover, then a step
    "noise": Scenario(
        "noise", reference="step", amplitude=1.0, t_ref=2.0, noise_std=0.02, t_end=15.0
    ),
    # not in the paper: a 30 % payload picked up at hover
    "payload": Scenario("payload", mass_change=0.55 * 1.3, t_mass=2.0, t_end=20.0),
    # not in the paper: a 50 % payload picked up at hover (hover thrust 75 % of T_max)
    "payload50": Scenario("payload50", mass_change=0.55 * 1.5, t_mass=2.0, t_end=20.0),
    # not in the paper: every rotor loses 25 % of its thrust at hover (trim m g / 0.75)
    "thrust_loss": Scenario("thrust_loss", thrust_efficiency=0.75, t_thrust=2.0, t_end=20.0),
    # not in the paper: a random vertical gust, sigma 0.4 N (7 % of the weight), tau 1 s
    "gust": Scenario(
        "gust", gust_std=0.4, gust_tau=1.0, t_gust=2.0, gust_duration=10.0, t_end=20.0
    ),
    # not in the paper: 30 s of undisturbed hover with Fig. 10's sensor noise (false switches)
    "hover": Scenario("hover", noise_std=0.02, t_end=30.0),
    # not in the paper: an 80 % payload (hover thrust 90 % of T_max; +100 % would need all of it)
    "payload80": Scenario("payload80", mass_change=0.55 * 1.8, t_mass=2.0, t_end=20.0),
    # not in the paper: every rotor loses 40 % of its thrust at hover (trim m g / 0.6)
    "thrust_loss40": Scenario("thrust_loss40", thrust_efficiency=0.6, t_thrust=2.0, t_end=20.0),
    # not in the paper: altimeter faults at hover (docs/adaptive.md, "Sensor faults")
    "stuck": Scenario("stuck", sensor_fault="stuck", t_fault=5.0, fault_duration=5.0, t_end=25.0),
    "spike": Scenario("spike", sensor_fault="spike", t_fault=5.0, fault_size=1e6, t_end=15.0),
    "nan_burst": Scenario(
        "nan_burst", sensor_fault="nan", t_fault=5.0, fault_duration=3.0, t_end=20.0
    ),
    "dropout": Scenario(
        "dropout", sensor_fault="dropout", t_fault=5.0, fault_duration=1.0, t_end=20.0
    ),
    "bias_step": Scenario(
        "bias_step",
        sensor_fault="bias",
        t_fault=5.0,
        fault_size=0.3,
        fault_duration=10.0,
        t_end=25.0,
    ),
    "drift": Scenario(
        "drift",
        sensor_fault="drift",
        t_fault=5.0,
        fault_size=0.02,
        fault_duration=10.0,
        t_end=25.0,
    ),
}

#: The plant-change cases of the adaptive benchmark (docs/adaptive.md).
PLANT_CHANGE_CASES = (
    "disturbance",
    "payload",
    "payload50",
    "payload80",
    "thrust_loss",
    "thrust_loss40",
    "gust",
)
#: The cases where nothing about the plant changes.
NO_CHANGE_CASES = ("step", "ramp", "sinusoid", "hover")
#: The sensor-fault cases.
SENSOR_FAULT_CASES = ("stuck", "spike", "nan_burst", "dropout", "bias_step", "drift")

#: §4's sampling-time observation: the same case at these sampling times (s).
SAMPLING_TIMES = (0.1, 0.025, 1e-4)
