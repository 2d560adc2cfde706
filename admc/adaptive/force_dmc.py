"""The force-adaptive ADMC, ``admc_loop(variant="force")``: a Kalman observer's force
estimate fed forward through eq. (17)'s disturbance step response when the force supervisor
says a force acts."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validate import MAX_MAGNITUDE, boolean, real
from ..dmc.controller import DMC
from ..dmc.history import DEFAULT_HISTORY_LENGTH, History
from ..dmc.problem import Constraints
from ..exceptions import ProblemError
from .force_supervisor import ForceSupervisor, ForceSupervisorConfig
from .modes import DISTURBANCE, NOMINAL, _SupervisedDMC


class ForceAdaptiveDMC(_SupervisedDMC):
    r"""ADMC that adapts the prediction to the disturbance (``admc_loop(variant="force")``).

    A :class:`admc.DMC` on the nominal step-response model of the loop, a
    :class:`admc.estimation.kalman.ForceObserver` estimating the vertical force from the
    altitude and the applied thrust, and a :class:`ForceSupervisor` that switches between the
    two models of the paper's scheme (§3.1, Fig. 6): ``nominal`` (eq. 19's correction alone) and
    ``disturbance``,
    where the estimated force enters the prediction through eq. (17)'s
    :math:`\mathbf s^d \Delta\hat d(k)` — "a single step response model for different
    disturbance influence": the loop's response to a unit force, the same for a gust, a payload
    (:math:`-\Delta m\, g`) or a thrust loss (:math:`-(1-\eta)u_1`).

    Parameters
    ----------
    nominal
        The step response :math:`\mathbf s^u` (array) of the loop.
    p, c, r, alpha, constraints, solver, n_model, u0, output_constraint, z0
        As :class:`admc.DMC`.
    disturbance_response, disturbance_output_response
        :math:`\mathbf s^d` of the output (and of the auxiliary output) to a unit force step.
    observer
        The :class:`admc.estimation.kalman.ForceObserver`.
    supervisor
        :class:`ForceSupervisorConfig`.
    adapt
        ``False``: the observer and supervisor run for the record, nothing is fed forward.
    always
        Feed :math:`\hat F` forward on every sample, whatever the mode (for comparison).
    alpha_disturbance
        Eq. (16)'s :math:`\alpha` while in ``disturbance`` mode (default 0.7: back to the
        set-point faster than the nominal mode's 0.9, which is chosen for noise); ``None``
        keeps one :math:`\alpha`.
    deadband
        The level fed forward follows :math:`\hat F` only when they differ by more than this
        (N; default 0.2, about 2.6 σ of the estimate under 2 cm noise), so that the
        estimate's noise stays out of the prediction (docs/adaptive.md).
    """

    def __init__(
        self,
        nominal: np.ndarray,
        p: int,
        c: int,
        r: float,
        alpha: float = 0.0,
        constraints: Constraints | None = None,
        solver: str = "osqp",
        n_model: int | None = None,
        *,
        disturbance_response: np.ndarray,
        observer: Any,
        disturbance_output_response: np.ndarray | None = None,
        supervisor: ForceSupervisorConfig | None = None,
        adapt: bool = True,
        always: bool = False,
        alpha_disturbance: float | None = 0.7,
        deadband: float = 0.2,
        history_length: int = DEFAULT_HISTORY_LENGTH,
        **dmc_kwargs: Any,
    ) -> None:
        from ..estimation.kalman import ForceObserver

        if not isinstance(observer, ForceObserver):
            raise ProblemError(
                "observer: expected admc.estimation.kalman.ForceObserver, "
                f"got {type(observer).__name__}"
            )
        self.dmc = DMC(
            nominal,
            p,
            c,
            r,
            alpha=alpha,
            constraints=constraints,
            solver=solver,
            n_model=n_model,
            disturbance_response=disturbance_response,
            disturbance_output_response=disturbance_output_response,
            **dmc_kwargs,
        )
        self.observer = observer
        self.alpha_nominal = self.dmc.alpha
        self.alpha_disturbance = (
            self.dmc.alpha
            if alpha_disturbance is None
            else real("alpha_disturbance", alpha_disturbance, low=0.0, high=1.0, high_open=True)
        )
        self.dmc.set_alpha(self.alpha_disturbance)
        self.dmc.set_alpha(self.alpha_nominal)
        self.supervisor = ForceSupervisor(observer.force_std, supervisor)
        self.deadband = real("deadband", deadband, low=0.0, max_abs=MAX_MAGNITUDE)
        self.adapt = boolean("adapt", adapt)
        self.always = boolean("always", always)
        self.p = self.dmc.p
        self.mode = NOMINAL
        self.history = History(
            history_length, {"mode": object, "force": np.float64, "statistic": np.float64}
        )

    def step(self, y: float, setpoint: Any) -> float:
        """One sample: estimate the force, supervise, feed forward, then the DMC step."""
        force = self.observer.update(y)
        mode = self.supervisor.update(force)
        active = self.adapt and (self.always or mode == DISTURBANCE)
        if self.adapt and mode != self.mode:
            self.dmc.set_alpha(
                self.alpha_disturbance if mode == DISTURBANCE else self.alpha_nominal
            )
        self.mode = mode
        target = force if active else 0.0
        # the level fed forward moves only when the estimate left the band around it: the
        # estimate's noise does not reach the prediction, a real change does
        if not active or abs(target - self.dmc.disturbance) > self.deadband:
            self.dmc.feed_forward(target)
        u = self.dmc.step(y, setpoint)
        self.history.record((mode, force, self.supervisor.statistic))
        return u

    def record_applied(self, u: float) -> None:
        """As :meth:`admc.DMC.record_applied` (the manipulated variable)."""
        self.dmc.record_applied(u)

    def record_output(self, thrust: float) -> None:
        """The applied thrust: to the observer and to the DMC's thrust prediction."""
        self.observer.record_applied(thrust)
        self.dmc.record_output(thrust)

    def trace_fields(self) -> dict[str, Any]:
        """This sample's mode, force estimate and statistic, for :class:`admc.Trace`."""
        mode, force, statistic = self.history._rows[self.history.row]  # type: ignore[misc]
        return {"mode": mode, "force_estimate": force, "statistic": statistic}
