"""Controllers with the shared interface ``step(y, setpoint) -> thrust``.

The loop structure (docs/loops.md): the PID closes the altitude loop on thrust, exactly as the
paper stabilises the plant before identification (§2.2). DMC and ADMC sit **outside** it and
manipulate the PID's altitude command: the paper's ARX (eqs 6-7, DC gain 1.19) is a model of that
stabilised loop, the only stable step-response model DMC can use — thrust to altitude is a double
integrator with no settled step response.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:  # imported where used: python-control costs ~1 s to import
    pass
import numpy as np

from .._validate import real
from ..dmc.controller import DMC
from ..dmc.problem import Constraints, OutputConstraint
from ..exceptions import ProblemError
from ..models.arx import ARXModel
from ..models.pid import PID, altitude_pid, command_to_thrust
from ..models.quadrotor import QuadrotorParams


class Controller(Protocol):
    """Anything with ``step(y, setpoint) -> u``."""

    def step(self, y: float, setpoint: Any) -> float: ...


class Cascade:
    """An outer controller (DMC, ADMC) commanding the altitude set-point of an inner PID.

    ``step(y, setpoint)`` returns the thrust; :attr:`last_command` is the outer controller's
    manipulated variable (the altitude command).
    """

    def __init__(self, outer: Any, inner: PID, name: str = "cascade") -> None:
        self.outer = outer
        self.inner = inner
        self.name = name
        self.last_command = math.nan

    @property
    def p(self) -> int | None:
        """Prediction horizon of the outer controller (used for set-point preview)."""
        return getattr(self.outer, "p", None)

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
        command = self.outer.step(y, setpoint)
        self.last_command = command
        return self.inner.step(y, command)

    def record_applied(self, thrust: float) -> None:
        """Pass the applied thrust to the PID's anti-windup and to the outer controller's
        thrust prediction (if it constrains the thrust)."""
        self.inner.record_applied(thrust)
        record = getattr(self.outer, "record_output", None)
        if record is not None:
            record(thrust)

    def trace_fields(self) -> dict[str, Any]:
        """Per-sample values of the outer controller for :class:`admc.Trace`."""
        fields = getattr(self.outer, "trace_fields", None)
        return fields() if fields else {}


def pid_loop(dt: float = 0.025, params: QuadrotorParams | None = None, **tuning: float) -> PID:
    """The altitude PID alone (the paper's PID baseline).

    Tuned by :func:`admc.models.pid.tune_altitude_pid`.
    """
    return altitude_pid(params, dt, **tuning)


#: The paper's §4 tuning, p = c = 5 (r and α are not given).
PAPER_DMC = {"p": 5, "c": 5}
#: The default tuning of :func:`dmc_loop` and :func:`admc_loop` on the loop's own model:
#: chosen for margins (docs/adaptive.md: ≥ 45° and ≥ 6 dB at the command) and for noise (α
#: close to 1 keeps eq. (19)'s correction from turning 2 cm of noise into full moves).
DEFAULT_TUNING = {"p": 20, "c": 5, "r": 0.01, "alpha": 0.9}
#: Altitude-command limits: a 0-20 m flight envelope and 2 m/s command rate.
DEFAULT_COMMAND_LIMITS = {"u_min": 0.0, "u_max": 20.0, "du_rate": 2.0}


def _resolve_model(
    model: ARXModel | str | None, pid: PID, params: QuadrotorParams | None
) -> ARXModel:
    """``None`` / ``"loop"``: the exact linear model of this PID loop
    (:func:`admc.linear.loop_model`); ``"paper"``: eqs (6)-(7); ``"identified"``:
    :func:`identified_model`; or an :class:`ARXModel`."""
    from ..models.linear import loop_model

    if model is None or model == "loop":
        return loop_model(pid.gains, params)
    if isinstance(model, ARXModel):
        return model
    if model == "paper":
        return ARXModel.paper()
    if model == "identified":
        return identified_model(pid.gains.dt)
    raise ProblemError(
        f"model: expected an ARXModel or one of 'loop', 'paper', 'identified', got {model!r}"
    )


def _model_and_limits(
    model: ARXModel, constraints: Constraints | None, dt: float
) -> tuple[ARXModel, Constraints]:
    """The internal model at ``dt`` (resampled if needed) and the command limits
    (default :data:`DEFAULT_COMMAND_LIMITS`, the rate converted to a per-sample move)."""
    if abs(model.dt - dt) > 1e-12 * dt:
        model = model.resample(dt)
    if constraints is None:
        rate = DEFAULT_COMMAND_LIMITS["du_rate"] * dt
        constraints = Constraints(
            u_min=DEFAULT_COMMAND_LIMITS["u_min"],
            u_max=DEFAULT_COMMAND_LIMITS["u_max"],
            du_min=-rate,
            du_max=rate,
        )
    return model, constraints


def thrust_constraint(
    pid: PID, params: QuadrotorParams | None = None, horizon: int = 20, n: int | None = None
) -> OutputConstraint:
    r"""The motors' limits as a constraint on the thrust the PID will ask for.

    The step response of the unsaturated PID loop from altitude command to thrust
    (:func:`admc.models.pid.command_to_thrust`, python-control) predicts the thrust; the bounds are
    the plant's own, :math:`0 \le u_1 \le T_{max}` and :math:`|\Delta u_1| \le` slew rate
    · dt, so the QP's thrust and slew constraints mean physical thrust and thrust rate.
    """
    import control

    params = params or QuadrotorParams()
    dt = pid.gains.dt
    n = n or max(horizon + 1, 400)
    tf = command_to_thrust(pid.gains, params)
    _, g = control.step_response(tf, T=np.arange(n) * dt)
    rate = params.thrust_slew_rate * dt
    return OutputConstraint(
        np.ravel(g),
        lower=0.0,
        upper=params.max_thrust,
        rate_lower=-rate,
        rate_upper=rate,
        horizon=horizon,
        name="thrust",
    )


def _add_thrust_limits(
    kwargs: dict[str, Any], pid: PID, params: QuadrotorParams | None, horizon: int
) -> None:
    """Put :func:`thrust_constraint` and the hover thrust into a controller's keyword arguments
    (unless the caller gave their own)."""
    kwargs.setdefault("output_constraint", thrust_constraint(pid, params, horizon=horizon))
    kwargs.setdefault("z0", (params or QuadrotorParams()).hover_thrust)


def dmc_loop(
    model: ARXModel | str | None = None,
    dt: float = 0.025,
    *,
    p: int = 20,
    c: int = 5,
    r: float = 0.01,
    alpha: float = 0.9,
    constraints: Constraints | None = None,
    solver: str = "auto",
    n_model: int | None = None,
    h0: float = 1.0,
    params: QuadrotorParams | None = None,
    thrust_limits: bool = True,
    pid_tuning: dict[str, float] | None = None,
    **dmc_kwargs: Any,
) -> Cascade:
    """DMC with a fixed model commanding the altitude PID.

    Parameters
    ----------
    model
        The internal ARX model: ``"loop"`` (default) the exact linear model of this PID loop
        (:func:`admc.linear.loop_model`, order 4, DC gain 1); ``"paper"`` the paper's eqs
        (6)-(7), resampled if ``dt`` differs from its 0.025 s (with α = 0 it has margins of
        1.7 dB / 9° and limit-cycles on small steps; with p = c = 5 it is unstable,
        docs/adaptive.md); ``"identified"``; or any :class:`ARXModel`.
    pid_tuning
        Keyword arguments of :func:`admc.models.pid.tune_altitude_pid` (``omega``, ``zeta``,
        ``real_pole``, ``n_filter`` — the derivative filter :math:`N`); the loop model, the
        thrust rows and (for ADMC) the disturbance response are derived from that PID.
    constraints
        Limits on the altitude command and its rate; default a 0-20 m envelope and 2 m/s.
    h0
        Initial hover altitude (the command the loop starts with).
    thrust_limits
        Add the motors' thrust and thrust-rate limits to the QP (:func:`thrust_constraint`),
        predicted through the PID loop.
    """
    pid = altitude_pid(params, dt, **(pid_tuning or {}))
    model, constraints = _model_and_limits(_resolve_model(model, pid, params), constraints, dt)
    n = n_model or max(p + 1, settling_samples(model))
    if thrust_limits:
        _add_thrust_limits(dmc_kwargs, pid, params, p)
    dmc = DMC(
        model.step_response(n),
        p,
        c,
        r,
        alpha=alpha,
        constraints=constraints,
        solver=solver,
        u0=h0,
        **dmc_kwargs,
    )
    return Cascade(dmc, pid, name=f"DMC({dmc.solver})")


def settling_samples(model: ARXModel, tol: float = 1e-3, cap: int = 3000) -> int:
    """Samples until the step response stays within ``tol`` (relative) of its final value.

    Capped at ``cap``: at very small sampling times (1e-4 s) a settled model would need ~10⁵
    samples, and the truncated model is part of why DMC degrades there (docs/loops.md).
    """
    if not model.is_stable:
        return 200
    slowest = float(max(abs(model.poles))) if model.na else 0.0
    if slowest <= 0:
        return max(model.nb, 1) + 1
    n = math.ceil(math.log(tol) / math.log(slowest)) + model.nb + 5
    return min(max(n, 10), cap)


def admc_loop(
    model: ARXModel | str | None = None,
    dt: float = 0.025,
    *,
    variant: str = "force",
    p: int = 20,
    c: int = 5,
    r: float = 0.01,
    alpha: float = 0.9,
    constraints: Constraints | None = None,
    solver: str = "auto",
    h0: float = 1.0,
    params: QuadrotorParams | None = None,
    thrust_limits: bool = True,
    pid_tuning: dict[str, float] | None = None,
    **adaptive_kwargs: Any,
) -> Cascade:
    """Adaptive DMC commanding the altitude PID; ``variant`` picks the adaptation.

    ``"force"`` (default, :class:`admc.adaptive.ForceAdaptiveDMC`): the loop's model, a Kalman
    observer of the vertical force and a supervisor that feeds the estimate forward through
    eq. (17)'s :math:`\\mathbf s^d` while a disturbance is detected. Keyword arguments:
    ``observer`` (a :class:`admc.estimation.kalman.ForceObserver`), ``supervisor``
    (:class:`admc.adaptive.ForceSupervisorConfig`), ``adapt``, ``always``.

    ``"rls"`` (:class:`admc.adaptive.AdaptiveDMC`): RLS on an ARX, the step response of the
    estimate swapped in by the pole/gain supervisor; ``"paper"``: the paper's scheme as written,
    RLS and the pole supervisor switching to one fixed disturbance model
    (:func:`admc.sim.loops.paper_disturbance_model`). For both, ``model`` defaults to the paper's
    ARX (the RLS order) and ``reference="identified"`` gives the supervisor the ARX(2,1)
    identified from this loop. ``pid_tuning`` as :func:`dmc_loop`.

    From a study file (TOML has no objects): ``supervisor`` may be a mapping of the fields of
    the variant's config (:class:`admc.adaptive.ForceSupervisorConfig` for ``"force"``,
    :class:`admc.adaptive.SupervisorConfig` for the others, over the variant's default rule),
    and for ``"rls"``/``"paper"`` ``rls`` a mapping of :class:`admc.RLS` keyword arguments
    (``lam``, ``rho``, ``trace_max``), sized for the model with the default initial estimate.
    """
    from ..adaptive import AdaptiveDMC, ForceAdaptiveDMC

    pid = altitude_pid(params, dt, **(pid_tuning or {}))
    if variant == "force":
        from ..estimation.kalman import ForceObserver
        from ..models.linear import force_responses

        model, constraints = _model_and_limits(_resolve_model(model, pid, params), constraints, dt)
        n = adaptive_kwargs.pop("n_model", None) or max(p + 1, settling_samples(model))
        if thrust_limits:
            _add_thrust_limits(adaptive_kwargs, pid, params, p)
        sd, sdz = force_responses(pid.gains, params, n=max(n, 400))
        adaptive_kwargs.setdefault("observer", ForceObserver(params, dt))
        _config_from_mapping(adaptive_kwargs, "force", None)
        if thrust_limits:
            adaptive_kwargs.setdefault("disturbance_output_response", sdz)
        ctl: Any = ForceAdaptiveDMC(
            model.step_response(n),
            p,
            c,
            r,
            alpha=alpha,
            constraints=constraints,
            solver=solver,
            u0=h0,
            disturbance_response=sd,
            **adaptive_kwargs,
        )
        return Cascade(ctl, pid, name=f"ADMC({ctl.dmc.solver})")
    if variant not in ("rls", "paper"):
        raise ProblemError(f"variant: expected 'force', 'rls' or 'paper', got {variant!r}")
    reference = adaptive_kwargs.pop("reference", "identified")
    if reference == "identified":
        reference = identified_model(dt)
    model, constraints = _model_and_limits(
        _resolve_model(model if model is not None else "paper", pid, params), constraints, dt
    )
    if variant == "paper":
        from ..adaptive.pole_supervisor import MEASURED_RULE

        adaptive_kwargs.setdefault("disturbance_model", paper_disturbance_model(dt))
        adaptive_kwargs.setdefault("supervisor", MEASURED_RULE)
        adaptive_kwargs.setdefault("dither", 0.02)
        adaptive_kwargs.setdefault("gain_bound", math.inf)  # the paper bounds no estimate
    _config_from_mapping(adaptive_kwargs, variant, model)
    n = adaptive_kwargs.pop("n_model", None) or max(p + 1, settling_samples(model))
    if thrust_limits:
        _add_thrust_limits(adaptive_kwargs, pid, params, p)
    ctl = AdaptiveDMC(
        model,
        p,
        c,
        r,
        alpha=alpha,
        constraints=constraints,
        solver=solver,
        n_model=n,
        u0=h0,
        reference=reference,
        **adaptive_kwargs,
    )
    return Cascade(ctl, pid, name=f"ADMC-{variant}({ctl.dmc.solver})")


def _config_from_mapping(kwargs: dict[str, Any], variant: str, model: ARXModel | None) -> None:
    """Turn a ``supervisor`` or ``rls`` mapping (a study file's table) into its object."""
    import dataclasses
    from collections.abc import Mapping

    from ..adaptive import ForceSupervisorConfig, SupervisorConfig

    sup = kwargs.get("supervisor")
    if isinstance(sup, Mapping):
        base: Any = ForceSupervisorConfig() if variant == "force" else SupervisorConfig()
        if variant == "paper":
            from ..adaptive.pole_supervisor import MEASURED_RULE

            base = MEASURED_RULE
        names = {f.name for f in dataclasses.fields(base)}
        unknown = sorted(set(sup) - names)
        if unknown:
            raise ProblemError(f"supervisor.{unknown[0]}: not a field (valid: {sorted(names)})")
        kwargs["supervisor"] = dataclasses.replace(base, **sup)
    est = kwargs.get("rls")
    if isinstance(est, Mapping):
        if model is None:
            raise ProblemError("rls: only the 'rls' and 'paper' variants have an estimator")
        from ..estimation.rls import RLS

        theta0 = np.r_[np.ones(model.na), np.zeros(model.nb)]
        try:
            kwargs["rls"] = RLS(model.na + model.nb, theta0=theta0, **est)
        except TypeError as err:
            raise ProblemError(f"rls: {err} (valid: lam, rho, trace_max)") from err


@lru_cache(maxsize=8)
def identified_model(dt: float = 0.025) -> ARXModel:
    """ARX(2,1) of the default PID-stabilised quadrotor at ``dt`` (cached).

    Identified as before the saturation check existed: a 0.5 m PRBS that saturates the thrust
    on about 18 % of samples (``allow_saturation=True``), so the supervisor reference of
    :func:`admc_loop` and the committed ``dmc_tuning`` results keep their model. The unsaturated
    ARX(2,1) differs (docs/loops.md, Identification); the exact linear loop is ARX(4,4).
    """
    from ..models.identification import identify_plant

    return identify_plant(dt, na=2, nb=1, amplitude=0.5, allow_saturation=True)[0]


# --------------------------------------------------------------------------- the paper's scheme
# An offline experiment (closed loops through admc_loop): it lives with the cascades, and its
# result, an ARXModel, is handed down to the paper variant of AdaptiveDMC.

#: Forces (N) of the offline simulations behind :func:`paper_disturbance_model`.
PAPER_DISTURBANCE_FORCES = (-1.0, -0.5, 0.5)


def paper_disturbance_model(dt: float = 0.025) -> ARXModel:
    r""" "A single step response model for different disturbance influence" (§1, §3.1), fixed
    offline from simulations of the RLS estimates under a set of disturbances.

    For each force in :data:`PAPER_DISTURBANCE_FORCES` (a step from 2 s to 10 s at hover), the
    ``rls`` ADMC with adaptation off (dither 2 cm, the identified reference) records
    :math:`\hat\theta`; the model is the ARX(2,1) of the mean :math:`\hat\theta` over
    4-10 s of all runs (the estimate after the transient, while the force lasts). Cached per
    ``dt``; docs/adaptive.md gives the model it produced.
    """
    return _paper_disturbance_model(real("dt", dt, low=0.0, low_open=True))


@lru_cache(maxsize=4)
def _paper_disturbance_model(dt: float) -> ARXModel:
    from ..adaptive.pole_supervisor import MEASURED_RULE
    from ..models.quadrotor import Quadrotor
    from .scenarios import Scenario
    from .simulate import simulate

    thetas = []
    for force in PAPER_DISTURBANCE_FORCES:
        scenario = Scenario(
            "paper-model", disturbance=force, t_dist=2.0, dist_duration=8.0, t_end=10.0
        )
        ctl = admc_loop(dt=dt, variant="rls", adapt=False, dither=0.02, supervisor=MEASURED_RULE)
        trace = simulate(Quadrotor(), ctl, scenario, dt=dt)
        theta = np.asarray(trace.extra["theta"])
        thetas.append(theta[trace.t >= 4.0])
    mean = np.concatenate(thetas).mean(axis=0)
    model = ARXModel.from_theta(mean, 2, 1, dt)
    if not (model.is_stable and model.dc_gain > 0):
        raise ProblemError(f"paper_disturbance_model: the mean estimate {mean} is not usable")
    return model
