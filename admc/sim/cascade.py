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

from .._validate import MAX_MAGNITUDE
from ..models.pid import PID

#: Samples in a row (0.2 s at 25 ms) the thrust must stay clamped on one side before the
#: outer controller is conditioned on it (:class:`Cascade`'s ``condition``): a clamp the
#: noise causes lasts a sample or two; one that winds the command up lasts seconds. Measured
#: over 1, 3, 4, 6, 8 and 10 (docs/adaptive.md, "Conditioning").
CONDITION_SAMPLES = 8
#: How far (N) the applied thrust must be from the PID's unclamped output to count as clamped:
#: far below any actuator's resolution, far above rounding (a thrust passed back through
#: another engine differs from this one's by ~1e-15 N).
CLAMP_TOL = 1e-6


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
    condition
        With an outer controller and an estimator: once the applied thrust has not been what
        the PID asked for (its clamp, an actuator override) for :data:`CONDITION_SAMPLES`
        samples in a row on the same side, tell the outer controller so the command cannot
        wind up while the thrust is on a limit (:meth:`record_applied`): with the PID on the
        estimate (``filter_pid``) the *effective* command, the one at which the PID's
        unclamped output is the applied thrust (Hanus' conditioning technique); with the PID
        on the raw sensor, whose noise would make that command noisy, the previous command
        whenever this sample's move deepens the clamp. On by default (docs/adaptive.md item
        8); a cascade without an estimator (DMC₀, the reference) is never conditioned.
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
        condition: bool = True,
    ) -> None:
        self.outer = outer
        self.inner = inner
        self.name = name
        self.estimator = estimator
        self.adaptation = adaptation
        self.filter_pid = filter_pid
        self.condition = bool(condition)
        self._clamped = 0  # samples in a row with the thrust clamped, signed by the side
        self._command_before = math.nan  # the outer controller's command before this sample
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
        scale = self.inner.gain_scale  # the thrust rows follow the PID's gains (docstring)
        if scale != getattr(self.outer, "output_scale", scale):
            self.outer.set_output_scale(scale)
        shift = getattr(est, "resync_shift", 0.0)
        if shift:  # the filter re-synchronised to a jump: re-reference the loop to it
            shift_origin = getattr(self.outer, "shift_origin", None)
            if shift_origin is not None:
                shift_origin(shift)
                self.inner.shift_origin(shift)
        if self.condition and not self.filter_pid:  # the raw sensor's freeze needs it
            self._command_before = getattr(self.outer, "u_prev", math.nan)
        command = self.outer.step(h, setpoint)
        self.last_command = command
        return self.inner.step(y_pid, command)

    def record_applied(self, thrust: float) -> None:
        r"""Pass the applied thrust to the PID's anti-windup, the estimator and the outer
        controller's thrust prediction (if it constrains the thrust); then, with
        ``condition``, the effective command to the outer controller: the PID's unclamped
        output is :math:`v = u_0 + s k_p(\beta r - \hat h) + I + D`, so the command at which it
        would have been the applied thrust :math:`u` is

        .. math:: r_{eff} = r - \frac{v - u}{s\,k_p\,\beta},

        and ``outer.record_applied(r_eff)`` puts the moves the loop really got into the outer
        controller's free response (a PID sample held on bad input, :math:`\beta = 0` or a
        non-finite value: nothing is told). With the PID on the raw sensor (``filter_pid=False``)
        :math:`v` carries the raw noise (through :math:`k_p` and the derivative, newtons at
        2 cm), so :math:`r_{eff}` would too: there a move that pushes further into the clamp is
        withheld instead, ``outer.record_applied(r(k-1))`` (the command frozen while the thrust
        stays on the limit; docs/adaptive.md item 8)."""
        self.inner.record_applied(thrust)
        if self.estimator is not None:
            self.estimator.record_applied(thrust)
        record = getattr(self.outer, "record_output", None)
        if record is not None:
            record(thrust)
        if self.condition and self.estimator is not None:
            self._condition(float(thrust))

    def _condition(self, thrust: float) -> None:
        """The effective command to the outer controller (:meth:`record_applied`), once the
        thrust has been clamped on one side for :data:`CONDITION_SAMPLES` samples."""
        pid = self.inner
        record = getattr(self.outer, "record_applied", None)
        gap = pid.last_unsaturated - thrust
        if record is None or pid.last_held or not abs(gap) < MAX_MAGNITUDE:
            self._clamped = 0
            return
        side = (gap > CLAMP_TOL) - (gap < -CLAMP_TOL)  # a rounding residue is not a clamp
        run = self._clamped
        run = run + side if run * side > 0 else side
        self._clamped = run
        if abs(run) < CONDITION_SAMPLES or not math.isfinite(self.last_command):
            return
        if not self.filter_pid:  # the raw sensor: freeze a move that deepens the clamp
            before = self._command_before
            if math.isfinite(before) and (self.last_command - before) * side > 0.0:
                record(before)
            return
        k = pid.gain_scale * pid.gains.kp * pid.gains.setpoint_weight
        if k > 0.0:
            record(self.last_command - gap / k)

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
