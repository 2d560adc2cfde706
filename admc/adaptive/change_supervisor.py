r"""The supervisor of the estimator-based ADMC: a two-sided CUSUM on the filter's innovations.

While the filter's model holds, its normalised innovation :math:`z(k) = \nu(k)/\sqrt{S}` is
white and :math:`N(0, 1)`. A change of the plant (a force, a payload, a thrust loss) makes it
drift to one side. Page's CUSUM (Page 1954; Basseville & Nikiforov 1993, §2.2) accumulates
that drift,

.. math::

    g^+_k = \max(0,\ g^+_{k-1} + z_k - \kappa), \qquad
    g^-_k = \max(0,\ g^-_{k-1} - z_k - \kappa),

and declares a change when either passes :math:`h`. The supervisor then holds the
``disturbance`` mode for ``hold`` samples, during which the filter runs its fast gain (it
follows the new force in a few samples instead of a second); with no further alarm it returns
to ``nominal`` and the slow, quiet gain. This is Fig. 6's supervisor with the estimator's
bandwidth as the thing switched, not the DMC's model or its α: a false alarm costs a second of
a slightly noisier force estimate, never a different prediction model.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._validate import instance, integer, real
from .modes import DISTURBANCE, NOMINAL


@dataclass(frozen=True)
class ChangeSupervisorConfig:
    r"""The rule of :class:`ChangeSupervisor`.

    Parameters
    ----------
    drift
        :math:`\kappa`, the drift removed per sample (innovation standard deviations).
    threshold
        :math:`h`, the alarm level of :math:`g^\pm`. With :math:`\kappa = 0.5`, :math:`h = 10`
        the mean time between false alarms under white :math:`N(0,1)` innovations is above
        10⁴ samples (over 4 minutes at 40 Hz).
    hold
        Samples in ``disturbance`` after the last alarm.
    warmup
        Samples ignored at the start (the filter converging).
    """

    drift: float = 0.5
    threshold: float = 10.0
    hold: int = 40
    warmup: int = 20

    def __post_init__(self) -> None:
        object.__setattr__(self, "drift", real("drift", self.drift, low=0.0, max_abs=1e6))
        object.__setattr__(
            self, "threshold", real("threshold", self.threshold, low=0.0, low_open=True)
        )
        object.__setattr__(self, "hold", integer("hold", self.hold, low=1, high=10**7))
        object.__setattr__(self, "warmup", integer("warmup", self.warmup, low=0, high=10**7))


class ChangeSupervisor:
    """Two-sided CUSUM change detector with a hold time (module docstring)."""

    def __init__(self, config: ChangeSupervisorConfig | None = None) -> None:
        self.config = ChangeSupervisorConfig() if config is None else config
        instance("supervisor", self.config, ChangeSupervisorConfig, "ChangeSupervisorConfig")
        self.reset()

    def reset(self) -> None:
        """Back to ``nominal``, the sums cleared."""
        self.mode = NOMINAL
        self.k = 0
        self.g_pos = self.g_neg = 0.0
        self._left = 0
        self.switches: list[tuple[int, str]] = []

    @property
    def statistic(self) -> float:
        r""":math:`\max(g^+, g^-)` after the last update."""
        return max(self.g_pos, self.g_neg)

    def update(self, z: float) -> str:
        """Feed one normalised innovation (non-finite values are skipped); returns the mode."""
        cfg = self.config
        self.k += 1
        if self.k <= cfg.warmup or not abs(z) < 1e100:
            return self.mode
        self.g_pos = max(0.0, self.g_pos + z - cfg.drift)
        self.g_neg = max(0.0, self.g_neg - z - cfg.drift)
        if self.g_pos > cfg.threshold or self.g_neg > cfg.threshold:
            self.g_pos = self.g_neg = 0.0
            self._left = cfg.hold
            if self.mode == NOMINAL:
                self.mode = DISTURBANCE
                self.switches.append((self.k - 1, DISTURBANCE))
        elif self._left:
            self._left -= 1
            if not self._left:
                self.mode = NOMINAL
                self.switches.append((self.k - 1, NOMINAL))
        return self.mode
