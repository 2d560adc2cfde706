"""The paper's supervisor (§3.1, §4, Fig. 6): a hysteresis-and-dwell switch on the distance
between the estimated and the nominal poles, and optionally the DC-gain deviation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import MAX_MAGNITUDE, instance, integer, real
from ..exceptions import ProblemError
from .modes import NOMINAL, _ModeSwitch
from .poles import _hausdorff


@dataclass(frozen=True)
class SupervisorConfig:
    """The switching rule of the supervisor (Fig. 6).

    Switch to ``disturbance`` when the estimated poles stay farther than ``on_threshold`` from the
    nominal poles for ``confirm`` consecutive samples; switch back when they stay closer than
    ``off_threshold`` for ``confirm`` samples. Either switch is allowed only after ``dwell``
    samples in the current mode. ``off_threshold < on_threshold`` is the hysteresis band.
    ``warmup`` samples are ignored at start while the RLS converges from θ(0).

    ``gain_on`` / ``gain_off`` add a second signature, the relative deviation of the estimated
    DC gain :math:`\\hat B(1)/\\hat A(1)` from the reference's: leave when *either* signature
    crosses its ``on`` threshold, return when *both* are below their ``off`` thresholds. The
    defaults (``inf``) give the paper's pure pole rule; :data:`MEASURED_RULE` is the rule our
    measurements support (docs/adaptive.md: under a force disturbance the estimated poles barely
    move but the estimated gain collapses).
    """

    on_threshold: float = 0.05
    off_threshold: float = 0.02
    confirm: int = 5
    dwell: int = 40
    warmup: int = 80
    gain_on: float = math.inf
    gain_off: float = math.inf

    def __post_init__(self) -> None:
        for name in ("on_threshold", "off_threshold"):
            v = real(name, getattr(self, name), low=0.0, low_open=True)
            object.__setattr__(self, name, v)
        if self.off_threshold >= self.on_threshold:
            raise ProblemError(
                f"off_threshold: must be < on_threshold ({self.on_threshold}), "
                f"got {self.off_threshold}"
            )
        for name in ("gain_on", "gain_off"):
            v = real(name, getattr(self, name), low=0.0, low_open=True, allow_inf=True)
            object.__setattr__(self, name, v)
        if self.gain_off > self.gain_on or (
            math.isfinite(self.gain_on) and self.gain_off == self.gain_on
        ):
            raise ProblemError(f"gain_off: must be < gain_on ({self.gain_on}), got {self.gain_off}")
        for name in ("confirm", "dwell", "warmup"):
            low = 1 if name == "confirm" else 0
            object.__setattr__(self, name, integer(name, getattr(self, name), low=low))


#: The rule our measurements support: poles as the paper, plus the DC-gain signature.
MEASURED_RULE = SupervisorConfig(
    on_threshold=0.1, off_threshold=0.06, gain_on=0.5, gain_off=0.25, confirm=5, dwell=40
)


class Supervisor(_ModeSwitch):
    """Hysteresis-and-dwell mode switch on the pole distance (:func:`pole_distance`) and,
    optionally, the relative DC-gain deviation."""

    def __init__(
        self,
        nominal_poles: np.ndarray,
        config: SupervisorConfig | None = None,
        nominal_gain: float = 1.0,
    ) -> None:
        self.nominal_poles = np.asarray(nominal_poles, dtype=complex)
        if self.nominal_poles.ndim != 1 or not np.isfinite(self.nominal_poles).all():
            raise ProblemError("nominal_poles: must be a 1-d sequence of finite poles")
        self._nominal_list = self.nominal_poles.ravel().tolist()  # converted once
        self.nominal_gain = real("nominal_gain", nominal_gain, max_abs=MAX_MAGNITUDE)
        self.config = SupervisorConfig() if config is None else config
        instance("config", self.config, SupervisorConfig, "admc.SupervisorConfig or None")
        self.reset()

    def reset(self) -> None:
        """Back to nominal, counters cleared."""
        self._reset_counters()
        self.distance = 0.0
        self.gain_deviation = 0.0

    def update(self, poles: np.ndarray | list[complex] | None, gain: float | None = None) -> str:
        """Feed this sample's estimated poles and DC gain (``None``: no valid estimate).

        Returns the mode, ``"nominal"`` or ``"disturbance"``.
        """
        cfg = self.config
        self.k += 1
        if self.k <= cfg.warmup:  # neither confirm nor dwell counts during the warm-up
            self._streak = 0
            return self.mode
        self._in_mode += 1
        if poles is None:
            self._streak = 0
            return self.mode
        if type(poles) is not list:
            poles = np.asarray(poles, dtype=complex).ravel().tolist()
        self.distance = d = _hausdorff(poles, self._nominal_list)
        g = 0.0
        if gain is not None and self.nominal_gain:
            g = abs(gain - self.nominal_gain) / abs(self.nominal_gain)
        self.gain_deviation = g
        if self.mode == NOMINAL:
            leaving = d > cfg.on_threshold or g > cfg.gain_on
        else:
            leaving = d < cfg.off_threshold and g < cfg.gain_off
        return self._confirm(leaving, cfg.confirm, cfg.dwell)
