"""The whole cascade sample in C: estimator, DMC and PID in one call (``simulate(engine="c")``).

:func:`compile_cascade` reads a :class:`admc.sim.cascade.Cascade` (or a bare
:class:`admc.models.pid.PID`) into the C cascade of :mod:`admc.codegen` and returns a
:class:`CCascade`, a controller with the cascade's interface (``step``, ``record_applied``,
``last_command``, ``last_status``, ``trace_fields``, ``p``, ``name``) whose every sample is one
C call. It is a fresh copy of the configuration: the Python controller is not stepped. What has
no C path (an adaptation, an estimator other than :class:`VerticalKalman`, an outer controller
other than a DAQP :class:`admc.DMC`) raises :class:`admc.codegen.exceptions.ExportError` naming
it; without a compiler :func:`compile_cascade` answers ``None`` (after one warning line).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from ..codegen.binding import CCascadeStep, DMCData, KalmanData, PIDData, _field_addr
from ..codegen.build import Sizes, arena_bytes, library
from ..codegen.exceptions import ExportError
from ..dmc.c_engine import _FALLBACK_NAMES, CDMC, dmc_data, warn_fallback
from ..dmc.controller import DMC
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


def cascade_parts(
    controller: Any,
) -> tuple[DMCData | None, PIDData, KalmanData | None, bool, str]:
    """The C data of a cascade's parts, or :class:`ExportError` naming the one with no C path."""
    if isinstance(controller, PID):
        return None, pid_data(controller), None, True, "PID"
    if not isinstance(controller, Cascade):
        raise ExportError(
            f"controller: {type(controller).__name__} has no C path (a Cascade of DMC, PID "
            "and VerticalKalman, or a PID)"
        )
    if controller.adaptation is not None:
        raise ExportError(
            "adaptation: the ADMC's adaptation has no C path yet (it stays in Python and "
            "swaps models into DMC(engine='c'); docs/codegen.md)"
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
    return dmc, pid_data(controller.inner), kalman, controller.filter_pid, controller.name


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


def compile_cascade(controller: Any) -> CCascade | None:
    """``controller`` as a :class:`CCascade`, or ``None`` (one warning) without a compiler.

    Raises
    ------
    ExportError
        A part with no C path, named (before anything is built).
    """
    dmc, pid, kalman, filter_pid, name = cascade_parts(controller)
    path = library(_sizes(dmc))
    if path is None:
        warn_fallback("simulate")
        return None
    step = CCascadeStep(path, dmc, pid, kalman, filter_pid)
    p = getattr(controller, "p", None)
    return CCascade(step, name, p, kalman is not None, isinstance(controller, PID))
