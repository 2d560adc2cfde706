r"""The altimeter's noise, measured in the loop: :class:`SensorNoiseEstimator`.

The Kalman filter of the vertical channel (:class:`admc.estimation.vertical.VerticalKalman`)
is designed for a sensor noise :math:`\sigma_y`; the user declares it, and a declaration can
be wrong either way (docs/adaptive.md, "The noise schedule"). This module measures it from the
readings themselves, model-free: for :math:`y_k = h_k + n_k` with white
:math:`n_k \sim N(0, \sigma^2)`, the second difference

.. math:: d_k = y_k - 2 y_{k-1} + y_{k-2} = \ddot h\,\Delta t^2 + (n_k - 2 n_{k-1} + n_{k-2})

has a noise part of variance :math:`6\sigma^2`, and a motion part :math:`\ddot h\,\Delta t^2`
that is small at the loop's rate (1 m/s² at 25 ms: 0.6 mm). With
:math:`E|d| = \sqrt{6}\,\sigma\sqrt{2/\pi}` for a Gaussian :math:`d`, the estimate is an
exponentially weighted mean of :math:`|d_k|`, each term clipped at ``clip`` times the current
mean or of ``floor``'s, whichever is larger (a Huber-like guard: one spike moves the estimate by
at most ``clip``/``window`` of it; from a quiet sensor the estimate still grows by a factor
:math:`e^{(clip-1)/window}` a sample),
scaled by :math:`1/(\sqrt{6}\sqrt{2/\pi})`. Until ``window`` differences have been seen the
weight is :math:`1/n` (the plain mean of those so far: the starting value is forgotten at the
first difference, and the estimate is usable after a fraction of the window). Only runs of
consecutive valid readings count
(:meth:`SensorNoiseEstimator.skip` breaks the run: a rejected sample is no reading), and after
a rejected sample a reading repeated bitwise is no evidence until the reading changes: a
frozen altimeter the filter has locked onto reads as a perfectly quiet sensor, and its repeats
come right after the samples the filter rejected as stuck.

Nothing here raises once constructed.
"""

from __future__ import annotations

import math

from .._validate import MAX_MAGNITUDE, integer, real

#: :math:`E|d| / \sigma` for :math:`d = n_k - 2n_{k-1} + n_{k-2}`, :math:`n` white Gaussian.
MEAN_ABS_PER_SIGMA = math.sqrt(6.0) * math.sqrt(2.0 / math.pi)


class SensorNoiseEstimator:
    r"""Running estimate of the altimeter's white-noise :math:`\sigma` (module docstring).

    Parameters
    ----------
    sigma0
        The estimate before the first difference (m, > 0): the declared :math:`\sigma_y`;
        it also sets the first clip.
    window
        The weighting's time constant in samples (:math:`1/\lambda`, ≥ 2): 80 samples is
        2 s at 25 ms.
    clip
        Each :math:`|d_k|` is clipped at ``clip`` times the current mean (≥ 1).
    floor
        The clip never falls below ``clip`` times the mean of a noise ``floor`` (m, ≥ 0).
    """

    def __init__(
        self, sigma0: float, *, window: int = 80, clip: float = 3.0, floor: float = 1e-4
    ) -> None:
        self.sigma0 = real("sigma0", sigma0, low=0.0, low_open=True, max_abs=MAX_MAGNITUDE)
        self.window = integer("window", window, low=2, high=10**7)
        self.clip = real("clip", clip, low=1.0, max_abs=1e6)
        self.floor = real("floor", floor, low=0.0, max_abs=MAX_MAGNITUDE)
        self._cap_floor = self.clip * self.floor * MEAN_ABS_PER_SIGMA
        self.reset()

    def reset(self) -> None:
        """Back to ``sigma0``, no readings."""
        self._mean_abs = self.sigma0 * MEAN_ABS_PER_SIGMA
        self._y1 = math.nan
        self._y2 = math.nan
        self._last = math.nan
        self._suspect = False
        self.n = 0

    @property
    def sigma(self) -> float:
        r"""The estimate :math:`\hat\sigma` (m)."""
        return self._mean_abs / MEAN_ABS_PER_SIGMA

    def update(self, y: float) -> float:
        r"""Take a valid reading :math:`y_k`; return :math:`\hat\sigma`."""
        if self._suspect:  # after a rejected sample: a repeat is a frozen sensor's, perhaps
            if y == self._last:
                return self.sigma
            self._suspect = False
        self._last = y
        y1, y2 = self._y1, self._y2
        self._y2, self._y1 = y1, y
        if y1 == y1 and y2 == y2:  # two valid readings before this one (NaN fails)
            d = abs(y - 2.0 * y1 + y2)
            m = self._mean_abs
            cap = max(self.clip * m, self._cap_floor)
            if d > cap:
                d = cap
            self.n += 1
            # the mean of the readings so far until there are `window` of them, then the
            # exponential weighting: the estimate settles in a fraction of the window
            self._mean_abs = m + (d - m) / min(self.n, self.window)
        return self.sigma

    def skip(self) -> None:
        """A sample with no valid reading: the run of consecutive readings restarts, and a
        reading that repeats the last one is no evidence until one differs."""
        self._y1 = self._y2 = math.nan
        self._suspect = True
