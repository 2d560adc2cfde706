"""The force supervisor of the default ADMC: it switches the fed-forward force estimate on and
off on the observer's evidence (a z-score with hysteresis, confirm and dwell)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import instance, integer, real
from ..exceptions import ProblemError
from .modes import NOMINAL, _ModeSwitch


@dataclass(frozen=True)
class ForceSupervisorConfig:
    r"""The switching rule of :class:`ForceSupervisor`, in units of the observer's noise.

    The two competing models are the nominal one (no force, :math:`F = 0`) and the disturbance
    one (the force :math:`\hat F` the observer estimates, fed forward through
    :math:`\mathbf s^d`). For the linear-Gaussian observer the log-likelihood ratio of the two
    given the data is :math:`\tfrac12 z^2` with :math:`z = \hat F/\sigma_F` (the Wald statistic
    of :math:`F = 0`; :math:`\sigma_F` =
    :attr:`admc.estimation.kalman.ForceObserver.force_std`), so the
    rule thresholds :math:`|z|`:

    - enter ``disturbance`` when :math:`|z| > z_{on}` and :math:`|\hat F| > F_{min}` for
      ``confirm`` consecutive samples;
    - return to ``nominal`` when :math:`|z| < z_{off}` (or :math:`|\hat F| < F_{min}/2`) for
      ``confirm`` consecutive samples;
    - no switch within ``dwell`` samples of the last one; the first ``warmup`` samples are
      ignored and count towards neither ``confirm`` nor ``dwell``.

    The defaults make a false switch on 2 cm noise a > 4.5σ excursion held for 4 samples.
    """

    z_on: float = 4.5
    z_off: float = 2.0
    min_force: float = 0.15
    confirm: int = 4
    dwell: int = 20
    warmup: int = 10

    def __post_init__(self) -> None:
        for name in ("z_on", "z_off", "min_force"):
            object.__setattr__(self, name, real(name, getattr(self, name), low=0.0))
        if not self.z_off < self.z_on:
            raise ProblemError(f"z_off: must be < z_on ({self.z_on}), got {self.z_off}")
        for name in ("confirm", "dwell", "warmup"):
            low = 1 if name == "confirm" else 0
            object.__setattr__(self, name, integer(name, getattr(self, name), low=low))


class ForceSupervisor(_ModeSwitch):
    """Hysteresis-confirm-dwell switch on the observer's force statistic
    (:class:`ForceSupervisorConfig`)."""

    def __init__(self, force_std: float, config: ForceSupervisorConfig | None = None) -> None:
        self.force_std = real("force_std", force_std, low=0.0, low_open=True)
        self.config = ForceSupervisorConfig() if config is None else config
        instance("supervisor", self.config, ForceSupervisorConfig, "ForceSupervisorConfig or None")
        self.reset()

    def reset(self) -> None:
        """Back to nominal, counters cleared."""
        self._reset_counters()
        self.statistic = 0.0

    def update(self, force: float) -> str:
        """Feed this sample's force estimate (N); returns the mode."""
        cfg = self.config
        self.k += 1
        if self.k <= cfg.warmup or not math.isfinite(force):
            self._streak = 0
            return self.mode
        self._in_mode += 1
        z = self.statistic = abs(force) / self.force_std
        if self.mode == NOMINAL:
            leaving = z > cfg.z_on and abs(force) > cfg.min_force
        else:
            leaving = z < cfg.z_off or abs(force) < 0.5 * cfg.min_force
        return self._confirm(leaving, cfg.confirm, cfg.dwell)
