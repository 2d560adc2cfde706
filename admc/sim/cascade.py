r"""The cascade: an outer controller (DMC, ADMC) on the altitude command of an inner PID, and
the estimator in the feedback path.

One sample of :meth:`Cascade.step` (docs/architecture.md draws it):

1. the estimator, if any, takes the measurement :math:`y(k)` and gives :math:`\hat h(k)`
   (:class:`admc.estimation.vertical.VerticalKalman`; a rejected measurement gives the model's
   prediction, and the PID's integral then holds: no integration on stale data);
2. the adaptation, if any, updates its estimates and sets the PID's feed-forward and gains
   (:class:`admc.adaptive.physical.PhysicalAdaptation`);
3. the outer controller computes the altitude command from :math:`\hat h` (eq. 19's
   correction :math:`\hat h(k) - f(k|k)`) — or from :math:`y` without an estimator; on the
   sample the filter re-synchronises to a jump :math:`\delta` (a bias step, a drift's end:
   :attr:`~admc.estimation.vertical.VerticalKalman.resync_shift`) the loop is first
   re-referenced to it — the outer controller's free response and command and the PID's last
   measurement move by :math:`\delta` (``shift_origin``) — so the jump enters as a set-point
   step of :math:`-\delta` would, through the outer controller's designed response, rather
   than as an output disturbance the outer controller corrects on top of the PID's own
   reaction (which overshot: docs/adaptive.md, "Sensor faults"); the PID alone keeps its
   reaction;
4. the PID computes the thrust from the command and :math:`\hat h` (``filter_pid``) or
   :math:`y` — :math:`\hat h` whenever the filter rejected the sample (:attr:`faulty`), so a
   spike or a frozen reading never reaches it.

The applied thrust comes back through :meth:`Cascade.record_applied`, to the PID's
anti-windup, the estimator's prediction and the outer controller's thrust rows. Without an
outer controller the cascade is the PID alone (with its filter): "PID + filter".
"""

from __future__ import annotations

import math
from typing import Any, Protocol

from ..models.pid import PID


class Controller(Protocol):
    """Anything with ``step(y, setpoint) -> u``."""

    def step(self, y: float, setpoint: Any) -> float: ...


class Cascade:
    """An outer controller commanding the altitude set-point of an inner PID (module docstring).

    Parameters
    ----------
    outer
        The DMC or ADMC (``step(y, setpoint) -> command``), or ``None`` for the PID alone.
    inner
        The altitude PID.
    name
        Label in traces.
    estimator
        The filter in the feedback path (``update(y) -> h_hat``, ``record_applied(u)``,
        ``faulty``), or ``None`` for the raw sensor.
    adaptation
        The estimator-based adaptation (``swap(estimator)``, ``update(estimator, pid)``), or
        ``None``.
    filter_pid
        With an estimator: the PID acts on :math:`\\hat h` (default) rather than on :math:`y`.
    """

    def __init__(
        self,
        outer: Any,
        inner: PID,
        name: str = "cascade",
        *,
        estimator: Any = None,
        adaptation: Any = None,
        filter_pid: bool = True,
    ) -> None:
        self.outer = outer
        self.inner = inner
        self.name = name
        self.estimator = estimator
        self.adaptation = adaptation
        self.filter_pid = filter_pid
        self.last_command = math.nan
        self.n_faults = 0

    @property
    def p(self) -> int | None:
        """Prediction horizon of the outer controller (used for set-point preview)."""
        return getattr(self.outer, "p", None)

    @property
    def switch_times(self) -> list[tuple[int, str]]:
        """The supervisor's switches (sample index, mode entered): the adaptation's (the
        ``physical`` ADMC) or the outer controller's (the force, RLS and paper variants);
        empty for a plain DMC or PID."""
        for owner in (self.adaptation, self.outer):
            switches = getattr(owner, "switch_times", None)
            if switches is not None:
                return list(switches)
        return []

    @property
    def last_status(self) -> str:
        """The outer controller's last status."""
        status = getattr(self.outer, "last_status", "ok")
        fast = getattr(self.outer, "last_fast_path", False)
        fb = getattr(self.outer, "last_fallback", None)
        if fb:
            return f"fallback:{fb}"
        if fast:
            return "fast_path"
        return str(getattr(status, "value", status))

    def step(self, y: float, setpoint: Any) -> float:
        est = self.estimator
        if est is None:
            if self.outer is None:
                return self.inner.step(y, setpoint)
            command = self.outer.step(y, setpoint)
            self.last_command = command
            return self.inner.step(y, command)
        adaptation = self.adaptation
        if adaptation is not None:
            est = self.estimator = adaptation.swap(est)
        h = est.update(y)
        faulty = est.faulty
        self.inner.integrate = not faulty  # no integration on a rejected measurement
        if faulty:
            self.n_faults += 1
        if adaptation is not None:
            adaptation.update(est, self.inner)
        # the PID on the raw sensor (filter_pid=False) still never sees a rejected sample:
        # while the filter flags one (invalid, stuck, outlier) it flies on the prediction
        y_pid = h if self.filter_pid or faulty else y
        if self.outer is None:
            return self.inner.step(y_pid, setpoint)
        shift = getattr(est, "resync_shift", 0.0)
        if shift:  # the filter re-synchronised to a jump: re-reference the loop to it
            shift_origin = getattr(self.outer, "shift_origin", None)
            if shift_origin is not None:
                shift_origin(shift)
                self.inner.shift_origin(shift)
        command = self.outer.step(h, setpoint)
        self.last_command = command
        return self.inner.step(y_pid, command)

    def record_applied(self, thrust: float) -> None:
        """Pass the applied thrust to the PID's anti-windup, the estimator and the outer
        controller's thrust prediction (if it constrains the thrust)."""
        self.inner.record_applied(thrust)
        if self.estimator is not None:
            self.estimator.record_applied(thrust)
        record = getattr(self.outer, "record_output", None)
        if record is not None:
            record(thrust)

    def trace_fields(self) -> dict[str, Any]:
        """Per-sample values of the outer controller and the estimator for :class:`admc.Trace`."""
        fields = getattr(self.outer, "trace_fields", None)
        out = fields() if fields else {}
        est = self.estimator
        if est is not None:
            out["altitude_estimate"] = est.altitude
            out["force_estimate"] = est.force
            out["sensor_fault"] = est.fault
        if self.adaptation is not None:
            out["mode"] = self.adaptation.mode
            out["effective_mass"] = self.adaptation.model_mass
        return out
