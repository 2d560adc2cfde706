r"""The default ADMC's adaptation: physical parameters from the estimator, the inner loop
re-derived from them, the estimator's bandwidth supervised.

Each sample, after the filter (:class:`admc.estimation.vertical.VerticalKalman`) has taken the
measurement, :meth:`PhysicalAdaptation.update`

1. feeds the normalised innovation to the
   :class:`~admc.adaptive.change_supervisor.ChangeSupervisor`; in ``disturbance`` mode the
   filter runs its fast gain;
2. updates the RLS estimate :math:`\hat M` of the effective mass
   (:class:`admc.estimation.effective_mass.EffectiveMassEstimator`, eqs 9-14);
3. when :math:`\hat M` is trusted and differs from the model's :math:`M` by more than
   ``tolerance`` (relative), **prepares** the refreshed model (the filter re-derived for
   :math:`\hat M` — a new Kalman gain from the re-linearised altitude channel
   :math:`\ddot h = (u_1 - Mg + F)/M`) and swaps it in on the **next** sample, as the DMC's
   prepared models are (docs/performance.md); a refresh that fails (no filter for that mass) is
   counted and the last good model kept;
4. sets the PID's feed-forward to the thrust that balances the model,
   :math:`u_0 = M g - \hat F` (eq. 17's disturbance term, fed forward where it enters: at the
   thrust; in ``nominal`` mode through a low-pass of time constant
   :data:`FEED_FORWARD_TAU` · σ_y / 2 cm, so the estimate's noise stays out of the thrust, in
   ``disturbance`` mode the estimate itself), and scales its gains by :math:`M/m_0`
   (:func:`admc.models.pid.tune_altitude_pid`'s gains are proportional to the mass: this *is*
   the pole-placement tuning re-derived for :math:`M`). With :math:`M` right the inner loop is
   again the nominal one, so the DMC's step response :math:`\mathbf s^u` of the loop stays
   valid and needs no refresh.

**The noise schedule.** Steps 1 and 4 (the fast gain and the force feed-forward) pay only on
a quiet sensor: measured over the benchmark's plant changes (docs/adaptive.md, "The noise
schedule"), they cut the error at 3 mm of noise and cost 10-25 % against the filter alone
from 6 mm to 2 cm, where the force estimate's noise reaches the thrust faster than the change
it follows. Under the *full* adaptation (a declared noise up to :data:`QUIET_SIGMA`) the
filter's force state is also faster (:data:`FULL_FORCE_RATE`, set by :func:`admc.admc_loop`).
Above it the adaptation is *quiet*: no bandwidth switch, no feed-forward, and the model
refreshed only once the effective mass is off by more than ``quiet_tolerance`` (the large
payloads and thrust losses, where the PID's gains must follow the mass; once refreshed, the
model follows the estimate at ``tolerance``). Until then the cascade is exactly the filtered
DMC.

**The measured noise** (``noise="measured"``, the default). The schedule above would trust the
declared :math:`\sigma_y`; ``noise="declared"`` does. By default the altimeter's noise is also
measured in the loop (:class:`admc.estimation.noise_level.SensorNoiseEstimator`, from second
differences of the valid readings) and, after half an estimator window (1 s), the filter is
re-designed (the same pending swap as a mass refresh) on a ladder anchored at the declared
value, :math:`\sigma_y 2^i`, floored at ``min_sigma``: the level steps down while
:math:`\hat\sigma` is below :data:`DOWN_RATIO` of it and up while it is above :data:`UP_RATIO`
times it (hysteresis: the steps are a factor 2 apart). A right declaration therefore changes
nothing; the full or quiet schedule and the force state's rate follow the level in use.

Nothing here raises once constructed.
"""

from __future__ import annotations

import math
from typing import Any

from .._validate import MAX_MAGNITUDE, boolean, choice, instance, real
from ..estimation.effective_mass import EffectiveMassEstimator
from ..estimation.noise_level import SensorNoiseEstimator
from ..models.quadrotor import QuadrotorParams
from .change_supervisor import ChangeSupervisor, ChangeSupervisorConfig
from .modes import DISTURBANCE, NOMINAL

#: The feed-forward low-pass time constant (s) in nominal mode at 2 cm of declared noise; it
#: scales with the noise (docs/adaptive.md, "Choices").
FEED_FORWARD_TAU = 0.5
#: Declared sensor noise (m) above which the adaptation is quiet (module docstring).
QUIET_SIGMA = 0.005
#: The filter's force random walk :math:`q_F` (N per sample) under the full adaptation: on a
#: quiet sensor the force estimate can follow a change in ~0.1 s (docs/adaptive.md).
FULL_FORCE_RATE = 0.3
#: The filter's force random walk of the quiet schedule (VerticalKalman's default).
QUIET_FORCE_RATE = 0.05
#: ``noise="measured"``: the design level steps down when the measured noise falls below this
#: fraction of it, up when it rises above :data:`UP_RATIO` times it (hysteresis: the ladder's
#: steps are a factor 2 apart).
DOWN_RATIO = 0.4
UP_RATIO = 1.5
#: ``noise="measured"``: the lowest design noise (m), a fine altimeter's resolution.
MIN_SIGMA = 5e-4


class PhysicalAdaptation:
    r"""Effective mass, force feed-forward and a supervised filter bandwidth (module docstring).

    Parameters
    ----------
    params
        The nominal quadrotor (:math:`m_0`, :math:`g`).
    dt
        Sampling time (s).
    supervisor
        :class:`ChangeSupervisorConfig` of the bandwidth switch.
    tolerance
        Relative change of :math:`\hat M` that triggers a refresh of the model.
    adapt
        ``False``: the estimates run for the record; nothing is fed forward, no gain or
        bandwidth changes (the filter alone, for comparison).
    feed_forward
        Feed :math:`M g - \hat F` to the PID (default); ``False`` keeps the nominal hover thrust.
    estimate_mass
        Refresh the effective mass (default); ``False`` keeps :math:`m_0`.
    quiet_sigma
        The declared noise (m) above which the adaptation is quiet (default
        :data:`QUIET_SIGMA`); ``None``: never quiet (the fast gain and the feed-forward at
        every noise level), ``0``: always quiet.
    quiet_tolerance
        The refresh threshold of the quiet adaptation (relative change of :math:`\hat M`).
    noise
        ``"measured"`` (default): the filter re-designed for the noise measured in the loop
        (module docstring); ``"declared"``: the filter keeps the declared :math:`\sigma_y`.
    min_sigma
        ``noise="measured"``: the lowest design noise (m).
    scale_filter
        With the gains, scale the PID's derivative filter time constant :math:`T_f` by
        :math:`M/m_0` (:meth:`admc.models.pid.PID.set_filter_scale`): the derivative's
        high-frequency gain :math:`k_d/T_f`, at which the sensor's noise reaches the thrust,
        stays the nominal design's while :math:`k_p, k_i, k_d` follow the mass (the robust
        preset's raw-sensor PID, docs/adaptive.md "The robust tuning"); default ``False``.
    """

    def __init__(
        self,
        params: QuadrotorParams | None = None,
        dt: float = 0.025,
        *,
        supervisor: ChangeSupervisorConfig | None = None,
        tolerance: float = 0.03,
        adapt: bool = True,
        feed_forward: bool = True,
        estimate_mass: bool = True,
        quiet_sigma: float | None = QUIET_SIGMA,
        quiet_tolerance: float = 0.5,
        noise: str = "measured",
        min_sigma: float = MIN_SIGMA,
        scale_filter: bool = False,
    ) -> None:
        self.params = QuadrotorParams() if params is None else params
        instance("params", self.params, QuadrotorParams, "admc.QuadrotorParams or None")
        self.dt = real("dt", dt, low=0.0, low_open=True, max_abs=MAX_MAGNITUDE)
        self.supervisor = ChangeSupervisor(supervisor)
        self.tolerance = real("tolerance", tolerance, low=0.0, low_open=True, high=1.0)
        self.adapt = boolean("adapt", adapt)
        self.feed_forward = boolean("feed_forward", feed_forward)
        self.estimate_mass = boolean("estimate_mass", estimate_mass)
        self.quiet_sigma = (
            math.inf
            if quiet_sigma is None
            else real("quiet_sigma", quiet_sigma, low=0.0, max_abs=MAX_MAGNITUDE)
        )
        self.quiet_tolerance = real(
            "quiet_tolerance", quiet_tolerance, low=0.0, low_open=True, high=1.0
        )
        self.noise = choice("noise", noise, ("declared", "measured"))
        self.min_sigma = real("min_sigma", min_sigma, low=0.0, low_open=True, max_abs=1.0)
        self.scale_filter = boolean("scale_filter", scale_filter)
        #: the filter's force random walk under the quiet and the full schedule (set by
        #: :func:`admc.admc_loop` from its ``filter`` options)
        self.force_rates = (QUIET_FORCE_RATE, FULL_FORCE_RATE)
        self.mass_estimator = EffectiveMassEstimator(
            self.params.mass, self.dt, g=self.params.gravity
        )
        self.reset()

    def reset(self) -> None:
        """Nominal model, estimates and counts cleared."""
        self.supervisor.reset()
        self.mass_estimator.reset()
        self.model_mass = self.params.mass
        self._pending: Any = None
        self._force_ff = 0.0
        self.n_refresh = 0
        self.n_refresh_rejected = 0
        self.n_redesign = 0
        self.noise_estimator: SensorNoiseEstimator | None = None
        self.design_sigma = math.nan

    @property
    def mode(self) -> str:
        """The supervisor's mode."""
        return self.supervisor.mode

    @property
    def switch_times(self) -> list[tuple[int, str]]:
        """Sample indices and the mode entered at each switch."""
        return list(self.supervisor.switches)

    def quiet(self, sigma_y: float) -> bool:
        """Whether the adaptation is quiet for a filter declaring ``sigma_y`` (module
        docstring)."""
        return sigma_y > self.quiet_sigma

    @staticmethod
    def feed_forward_tau(sigma_y: float) -> float:
        """The nominal mode's low-pass time constant (s) for a declared noise ``sigma_y``."""
        return FEED_FORWARD_TAU * sigma_y / 0.02

    def swap(self, estimator: Any) -> Any:
        """The estimator to use from this sample on: the one prepared last sample, if any."""
        pending, self._pending = self._pending, None
        if pending is None:
            return estimator
        # the thrust applied since the filter was prepared reached only the old one
        pending.record_applied(estimator._u_prev)
        if pending.params.mass != self.model_mass:  # a noise re-design keeps the mass
            self.model_mass = pending.params.mass
            self.n_refresh += 1
        return pending

    def update(self, estimator: Any, pid: Any) -> None:
        """After ``estimator.update(y)``, before the controllers' step (module docstring).
        While the estimator rejects the sensor, the estimates hold (no learning from a
        prediction) and the last feed-forward and gains stay."""
        if self.noise == "measured" and self.adapt:
            self._measure(estimator)
        if estimator.faulty:
            return
        quiet = estimator.sigma_y > self.quiet_sigma
        mode = NOMINAL if quiet else self.supervisor.update(estimator.innovation)
        mass = self.mass_estimator.update(estimator._u_prev, estimator.rate)
        if not self.adapt:
            return
        estimator.fast = mode == DISTURBANCE
        # quiet: a refresh needs a large change; once the model has left m0 it follows finely
        tolerance = (
            self.quiet_tolerance
            if quiet and self.model_mass == self.params.mass
            else self.tolerance
        )
        if (
            self.estimate_mass
            and self._pending is None
            and self.mass_estimator.trusted
            and abs(mass / self.model_mass - 1.0) > tolerance
        ):
            try:
                self._pending = estimator.with_mass(mass)
            except ValueError:  # no filter for that mass: keep the last good model
                self.n_refresh_rejected += 1
        m = self.model_mass
        pid.set_gain_scale(m / self.params.mass)
        if self.scale_filter:  # the derivative's noise gain k_d / T_f kept
            pid.set_filter_scale(m / self.params.mass)
        if self.feed_forward and not quiet:  # quiet: the PID's integral carries the change
            # nominal mode: the estimate through a low-pass whose time constant grows with the
            # declared noise (0.5 s at 2 cm), so its noise stays out of the thrust;
            # disturbance mode: the estimate itself, following the change with the fast gain
            force = estimator.force
            if mode == DISTURBANCE:
                self._force_ff = force
            else:
                tau = self.feed_forward_tau(estimator.sigma_y)
                self._force_ff += self.dt / (self.dt + tau) * (force - self._force_ff)
            u0 = m * self.params.gravity - self._force_ff
            if math.isfinite(u0):
                pid.set_feed_forward(u0)

    def _measure(self, estimator: Any) -> None:
        """``noise="measured"``: the noise estimate and the design ladder (module docstring);
        prepares the re-designed filter (swapped in next sample) when the level changes."""
        est = self.noise_estimator
        if est is None:
            self.design_sigma = estimator.sigma_y
            est = self.noise_estimator = SensorNoiseEstimator(estimator.sigma_y)
        if estimator.faulty:
            est.skip()
            return
        sigma = est.update(estimator.measurement)
        if 2 * est.n < est.window or self._pending is not None:
            return
        level = self.design_sigma
        while sigma > UP_RATIO * level and level < MAX_MAGNITUDE:
            level *= 2.0
        while sigma < DOWN_RATIO * level and level / 2.0 >= self.min_sigma:
            level /= 2.0
        if level == self.design_sigma:
            return
        quiet_rate, full_rate = self.force_rates
        rate = quiet_rate if level > self.quiet_sigma else full_rate
        try:
            self._pending = estimator.redesigned(sigma_y=level, force_rate=rate)
        except ValueError:  # no filter for that noise: keep the design
            return
        self.design_sigma = level
        self.n_redesign += 1
        return
