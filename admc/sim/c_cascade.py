"""The whole cascade sample in C: estimator, adaptation, DMC and PID in one call
(``simulate(engine="c")``).

:func:`compile_cascade` reads a :class:`admc.sim.cascade.Cascade` (or a bare
:class:`admc.models.pid.PID`) into the C cascade of :mod:`admc.codegen` and returns a
:class:`CCascade`, a controller with the cascade's interface (``step``, ``record_applied``,
``last_command``, ``last_status``, ``trace_fields``, ``p``, ``name``) whose every sample is one
C call. It is a fresh copy of the configuration: the Python controller is not stepped.

The default ADMC (:func:`admc.admc_loop`, a cascade with a
:class:`admc.adaptive.physical.PhysicalAdaptation`) becomes a :class:`CADMC`: the adaptation's
per-sample work runs in C (``admc_adapt.c``), the refresh's new filter included (the force
model at the new mass and its Riccati equations, :mod:`admc.estimation.riccati`'s doubling
algorithm, bitwise :meth:`VerticalKalman.with_mass`'s). Python only collects the supervisor's
switches, when the C step's ``request`` flag asks (docs/codegen.md).

What has no C path (another adaptation, an estimator other than :class:`VerticalKalman`, an
outer controller other than a DAQP :class:`admc.DMC`) raises
:class:`admc.codegen.exceptions.ExportError` naming it; without a compiler
:func:`compile_cascade` answers ``None`` (after one warning line).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from ..adaptive.modes import DISTURBANCE, NOMINAL
from ..adaptive.physical import (
    DOWN_RATIO,
    FEED_FORWARD_TAU,
    UP_RATIO,
    PhysicalAdaptation,
)
from ..codegen.binding import (
    AdaptData,
    CCascadeStep,
    DMCData,
    KalmanData,
    PIDData,
    _field_addr,
)
from ..codegen.build import Sizes, arena_bytes, library
from ..codegen.exceptions import ExportError
from ..dmc.c_engine import _FALLBACK_NAMES, CDMC, dmc_data, warn_fallback
from ..dmc.controller import DMC
from ..estimation.noise_level import MEAN_ABS_PER_SIGMA, SensorNoiseEstimator
from ..estimation.vertical import FAULTS, VerticalKalman
from ..models.pid import PID
from .cascade import Cascade

_DAQP_STATUS = {
    1: "optimal",
    2: "optimal_inaccurate",
    -1: "primal_infeasible",
    -3: "dual_infeasible",
}
_DAQP_STATUS |= {-4: "max_iter", -7: "time_limit"}
_FALLBACK_TEXT = tuple(f"fallback:{name}" for name in _FALLBACK_NAMES)
_STATUS_TEXT = ("reset", "optimal", "invalid_input", "error")
#: ``ADMC_MODE_*`` of ``admc_adapt.h``.
_MODES = (NOMINAL, DISTURBANCE)


def pid_data(pid: PID) -> PIDData:
    """``admc_pid_configure``'s numbers for ``pid`` (its gains; the state starts reset)."""
    g = pid.gains
    return PIDData(
        np.array(
            [
                g.kp,
                g.ki,
                g.kd,
                g.dt,
                g.u_min,
                g.u_max,
                g.setpoint_weight,
                pid._a_d,
                pid._b_d,
                pid._k_t,
                g.u_offset,
                1.0 if g.anti_windup else 0.0,
            ],
            dtype=np.float64,
        )
    )


def kalman_data(kf: VerticalKalman) -> KalmanData:
    """``admc_kalman_configure``'s numbers for ``kf`` (its design; the state starts reset)."""
    k, k_fast = kf._gains
    values = [v for row in kf._A for v in row] + list(kf._B) + list(k) + list(k_fast)
    values += [*kf._thresholds, *kf._scales, kf._smooth, kf.hover_thrust, kf.stuck_tolerance]
    values += [float(kf.stuck_samples), float(kf.resync_samples)]
    return KalmanData(np.array(values, dtype=np.float64))


def adapt_data(adaptation: Any, estimator: Any, pid: PID) -> AdaptData:
    """``admc_adapt_configure``'s numbers for the default ADMC's ``adaptation`` on the filter
    ``estimator`` and the PID ``pid`` (needed with ``scale_filter``: its :math:`T_f`; its
    configuration; the state starts reset), or :class:`ExportError` naming what has no C
    path."""
    if type(adaptation) is not PhysicalAdaptation:
        raise ExportError(
            f"adaptation: {type(adaptation).__name__} has no C path (the default ADMC's "
            "PhysicalAdaptation has)"
        )
    if not isinstance(estimator, VerticalKalman):
        raise ExportError(
            f"estimator: the adaptation needs a VerticalKalman, got {type(estimator).__name__}"
        )
    if not isinstance(pid, PID):
        raise ExportError(f"inner: {type(pid).__name__} has no C path (a PID has)")
    a, me, sup = adaptation, adaptation.mass_estimator, adaptation.supervisor.config
    sigma = estimator.sigma_y
    # the nominal mode's low-pass factor, as PhysicalAdaptation.update forms it each sample
    beta = a.dt / (a.dt + a.feed_forward_tau(sigma))
    flags = (a.quiet(sigma), a.adapt, a.feed_forward, a.estimate_mass)
    values = [a.params.mass, a.params.gravity, a.tolerance, a.quiet_tolerance, beta]
    values += [1.0 if f else 0.0 for f in flags]
    values += [sup.drift, sup.threshold, float(sup.hold), float(sup.warmup)]
    values += [me.nominal_mass, me.dt, me.g, me._beta, me._settled, *me.bounds]
    values += [me.rls.lam, me._rho, me.rls.trace_max, float(me.warmup)]
    values += [estimator.params.mass, estimator.params.gravity]
    # noise="measured": SensorNoiseEstimator's settings (made as _measure makes it) and the
    # ladder's (admc/adaptive/physical.py)
    noise = SensorNoiseEstimator(sigma)
    values += [1.0 if a.noise == "measured" else 0.0, sigma, noise.clip, noise._cap_floor]
    values += [MEAN_ABS_PER_SIGMA, DOWN_RATIO, UP_RATIO, a.min_sigma, a.quiet_sigma]
    values += [*a.force_rates, FEED_FORWARD_TAU, a.dt, float(noise.window)]
    # the filter's design, which the C refresh re-derives (VerticalKalman.redesigned)
    e = estimator
    values += [e.dt, e.rate_noise, e.gate, e.min_gate, e.sigma_y, e.force_rate, e.force_rate_fast]
    # scale_filter: the T_f the PID's derivative filter scales (with T_f = 0 scaling is a no-op)
    values += [pid.gains.tf if a.scale_filter else 0.0]
    return AdaptData(np.array(values, dtype=np.float64))


def cascade_parts(
    controller: Any, *, adaptation: bool = False
) -> tuple[DMCData | None, PIDData, KalmanData | None, int, str]:
    """The C data of a cascade's parts, or :class:`ExportError` naming the one with no C path.

    ``adaptation``: the caller reads the cascade's adaptation itself (:func:`adapt_data`:
    :func:`compile_cascade`, :func:`admc.sim.export.export`); otherwise a cascade with one is
    refused (its adaptation would be silently left out)."""
    if isinstance(controller, PID):
        return None, pid_data(controller), None, 1, "PID"
    if not isinstance(controller, Cascade):
        raise ExportError(
            f"controller: {type(controller).__name__} has no C path (a Cascade of DMC, PID "
            "and VerticalKalman, or a PID)"
        )
    if controller.adaptation is not None and not adaptation:
        raise ExportError(
            "adaptation: this reader leaves the cascade's adaptation out (adapt_data reads it)"
        )
    outer = controller.outer
    if outer is not None and type(outer) not in (DMC, CDMC):
        raise ExportError(f"outer: {type(outer).__name__} has no C path (a DMC has)")
    est = controller.estimator
    if est is not None and not isinstance(est, VerticalKalman):
        raise ExportError(f"estimator: {type(est).__name__} has no C path (VerticalKalman has)")
    if not isinstance(controller.inner, PID):
        raise ExportError(f"inner: {type(controller.inner).__name__} has no C path (a PID has)")
    dmc = None if outer is None else dmc_data(outer)
    kalman = None if est is None else kalman_data(est)
    # admc_cascade_configure's flags: filter_pid | condition << 1
    flags = int(controller.filter_pid) | int(getattr(controller, "condition", False)) << 1
    return dmc, pid_data(controller.inner), kalman, flags, controller.name


def _sizes(dmc: DMCData | None) -> Sizes:
    # a cascade without a DMC still needs a library: the smallest one
    return dmc.sizes if dmc is not None else Sizes(1, 1, 2, 0, 0, 2, arena_bytes(1, 2))


class CCascade:
    """A cascade whose sample is one C call (:func:`compile_cascade`)."""

    engine = "c"

    def __init__(
        self, step: CCascadeStep, name: str, p: int | None, has_kf: bool, bare_pid: bool = False
    ) -> None:
        self._c = step
        self._bare_pid = bare_pid
        self.name = name
        self.p = p
        self.step = step.step
        self.record_applied = step.record_applied
        lib, base = step.lib, step.addr
        self._last_command = ctypes.c_double.from_address(_field_addr(lib, base, "last_command"))
        self._n_faults = ctypes.c_long.from_address(_field_addr(lib, base, "n_faults"))
        self._x = np.ctypeslib.as_array(
            (ctypes.c_double * 3).from_address(_field_addr(lib, base, "x"))
        )
        self._fault = ctypes.c_int.from_address(_field_addr(lib, base, "fault"))
        self._has_kf = has_kf
        d = step.dmc
        self._flags = None
        if d is not None:
            names = ("last_fallback", "last_fast_path", "last_status", "last_exitflag")
            self._flags = tuple(d._ints[k] for k in names)
        if not has_kf:
            self.trace_fields = None  # type: ignore[assignment]

    @property
    def dmc(self) -> Any:
        """The C DMC's state (:class:`admc.codegen.binding.CDMCStep`), or ``None``."""
        return self._c.dmc

    @property
    def last_command(self) -> float:
        """The outer controller's last altitude command (NaN before the first); a bare PID
        has none (AttributeError, as :class:`admc.models.pid.PID`)."""
        if self._bare_pid:
            raise AttributeError("last_command")
        return float(self._last_command.value)

    @property
    def n_faults(self) -> int:
        """Samples the estimator rejected or clipped."""
        return int(self._n_faults.value)

    @property
    def last_status(self) -> str:
        """As :attr:`admc.sim.cascade.Cascade.last_status`."""
        if self._flags is None:
            return "ok"
        fb, fast, code, exitflag = self._flags
        if fb.value:
            return _FALLBACK_TEXT[fb.value]
        if fast.value:
            return "fast_path"
        if code.value == 4:
            return _DAQP_STATUS.get(exitflag.value, "error")
        return _STATUS_TEXT[code.value]

    def trace_fields(self) -> dict[str, Any]:
        """As :meth:`admc.sim.cascade.Cascade.trace_fields` (the estimator's columns)."""
        x = self._x
        return {
            "altitude_estimate": float(x[0]),
            "force_estimate": float(x[2]),
            "sensor_fault": FAULTS[self._fault.value],
        }


class CADMC(CCascade):
    """The default ADMC (a cascade with a :class:`PhysicalAdaptation`) in C: filter,
    adaptation (its refreshed filters designed in C too), DMC and PID in one call per sample
    (:func:`compile_cascade`).

    The C step leaves the cascade's ``request`` set when its buffer of the supervisor's
    switches is half full; :meth:`service` collects them into :attr:`switch_times`.
    :meth:`step` calls it itself right after such a sample, and a whole-run loop in C calls it
    where it pauses, so both behave the same.

    Parameters
    ----------
    step
        The C cascade, configured with its adaptation.
    name, p
        As :class:`CCascade`.
    """

    def __init__(self, step: CCascadeStep, name: str, p: int | None) -> None:
        super().__init__(step, name, p, True)
        fields = step.adapt
        if fields is None:
            raise ExportError("adaptation: the C cascade was configured without one")
        self._fields = fields
        self._request = ctypes.c_int.from_address(_field_addr(step.lib, step.addr, "request"))
        self._switches: list[tuple[int, str]] = []
        #: :meth:`service` calls so far
        self.n_services = 0
        self.step = step.served_step(self.service)

    def service(self) -> None:
        """Python's part between two samples: collect the switches; clears ``request``."""
        self.n_services += 1
        self._collect()
        self._request.value = 0

    def _collect(self) -> None:
        """The switches waiting in C's buffer into :attr:`switch_times` (the buffer emptied)."""
        f = self._fields
        n = f["n_switches"].value
        if n:
            ks, modes = f["switch_k"], f["switch_mode"]
            self._switches.extend((int(ks[i]), _MODES[modes[i]]) for i in range(n))
            f["n_switches"].value = 0

    @property
    def mode(self) -> str:
        """The supervisor's mode."""
        return _MODES[self._fields["mode"].value]

    @property
    def design_sigma(self) -> float:
        """The noise the filter is designed for (m): :attr:`PhysicalAdaptation.design_sigma`."""
        return float(self._fields["design_sigma"].value)

    @property
    def n_redesign(self) -> int:
        """The filter's re-designs for a measured noise: :attr:`PhysicalAdaptation.n_redesign`."""
        return int(self._fields["n_redesign"].value)

    @property
    def model_mass(self) -> float:
        """The model's effective mass (kg): :attr:`PhysicalAdaptation.model_mass`."""
        return float(self._fields["model_mass"].value)

    @property
    def mass_estimate(self) -> float:
        r"""The RLS estimate :math:`\hat M` (kg)."""
        return float(self._fields["theta"].value)

    @property
    def trusted(self) -> bool:
        """:attr:`EffectiveMassEstimator.trusted`."""
        return self._c.trusted()

    @property
    def force_feed_forward(self) -> float:
        """The low-passed force estimate fed forward (N)."""
        return float(self._fields["force_ff"].value)

    @property
    def n_refresh(self) -> int:
        """Refreshed filters swapped in."""
        return int(self._fields["n_refresh"].value)

    @property
    def n_refresh_rejected(self) -> int:
        """Refreshes whose filter could not be designed (where :meth:`VerticalKalman.with_mass`
        raises; the last model kept)."""
        return int(self._fields["n_refresh_rejected"].value)

    @property
    def switch_times(self) -> list[tuple[int, str]]:
        """As :attr:`admc.sim.cascade.Cascade.switch_times`: supervisor sample index and the
        mode entered at each switch."""
        self._collect()
        return list(self._switches)

    def trace_fields(self) -> dict[str, Any]:
        """As :meth:`admc.sim.cascade.Cascade.trace_fields` for the ADMC."""
        x, f = self._x, self._fields
        return {
            "altitude_estimate": float(x[0]),
            "force_estimate": float(x[2]),
            "sensor_fault": FAULTS[self._fault.value],
            "mode": _MODES[f["mode"].value],
            "effective_mass": float(f["model_mass"].value),
        }


def compile_cascade(controller: Any) -> CCascade | None:
    """``controller`` as a :class:`CCascade` (a :class:`CADMC` for the default ADMC), or
    ``None`` (one warning) without a compiler.

    Raises
    ------
    ExportError
        A part with no C path, named (before anything is built).
    """
    adapt = None
    if isinstance(controller, Cascade) and controller.adaptation is not None:
        adapt = adapt_data(controller.adaptation, controller.estimator, controller.inner)
    dmc, pid, kalman, filter_pid, name = cascade_parts(controller, adaptation=adapt is not None)
    path = library(_sizes(dmc))
    if path is None:
        warn_fallback("simulate")
        return None
    step = CCascadeStep(path, dmc, pid, kalman, filter_pid, adapt)
    p = getattr(controller, "p", None)
    if adapt is not None:
        return CADMC(step, name, p)
    return CCascade(step, name, p, kalman is not None, isinstance(controller, PID))
