"""The §4 test cases as data: set-point, force disturbance, noise and mass profiles.

Every scenario starts at hover at ``h0`` and is a frozen, validated :class:`Scenario`; the
simulator asks it for the set-point, the disturbance force, the noise level and the mass at each
sample. :data:`SCENARIOS` holds the paper's cases (Figs 7-10) and the payload change it leaves
out; the sampling-time observation of §4 is any of them run at another ``dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

from .exceptions import ProblemError

Reference = Literal["hold", "step", "ramp", "sinusoid"]


@dataclass(frozen=True)
class Scenario:
    """One closed-loop test case.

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
    h0: float = 1.0
    t_end: float = 20.0

    def __post_init__(self) -> None:
        if self.reference not in ("hold", "step", "ramp", "sinusoid"):
            raise ProblemError(
                f"reference: must be hold, step, ramp or sinusoid, got {self.reference!r}"
            )
        for name in (
            "amplitude",
            "t_ref",
            "frequency",
            "disturbance",
            "t_dist",
            "noise_std",
            "t_mass",
            "h0",
            "t_end",
        ):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ProblemError(f"{name}: must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("ramp_duration", "dist_duration"):
            v = float(getattr(self, name))
            if math.isnan(v) or v < 0:
                raise ProblemError(f"{name}: must be >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        if self.t_end <= 0:
            raise ProblemError(f"t_end: must be > 0, got {self.t_end}")
        if self.noise_std < 0:
            raise ProblemError(f"noise_std: must be >= 0, got {self.noise_std}")
        if self.frequency <= 0:
            raise ProblemError(f"frequency: must be > 0, got {self.frequency}")
        if self.mass_change is not None:
            m = float(self.mass_change)
            if not (math.isfinite(m) and m > 0):
                raise ProblemError(
                    f"mass_change: must be a positive mass, got {self.mass_change!r}"
                )
            object.__setattr__(self, "mass_change", m)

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

    def with_(self, **changes: object) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)  # type: ignore[arg-type]


#: The paper's §4 cases and the payload change it leaves out.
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
}

#: §4's sampling-time observation: the same case at these sampling times (s).
SAMPLING_TIMES = (0.1, 0.025, 1e-4)
