"""Controllers with the shared interface ``step(y, setpoint) -> thrust``.

The loop structure (docs/loops.md): the PID closes the altitude loop on thrust, exactly as the
paper stabilises the plant before identification (§2.2). DMC and ADMC sit **outside** it and
manipulate the PID's altitude command: the paper's ARX (eqs 6-7, DC gain 1.19) is a model of that
stabilised loop, the only stable step-response model DMC can use — thrust to altitude is a double
integrator with no settled step response.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from .._validate import real
from ..dmc.controller import DMC
from ..dmc.problem import Constraints, OutputConstraint
from ..exceptions import ProblemError
from ..models.arx import ARXModel
from ..models.pid import PID, altitude_pid, command_to_thrust
from ..models.quadrotor import QuadrotorParams
from . import loop_args
from .cascade import Cascade
from .loop_args import PHYSICAL_OPTIONS


def pid_loop(
    dt: float = 0.025,
    params: QuadrotorParams | None = None,
    *,
    sigma_y: float | None = None,
    **tuning: float,
) -> Any:
    """The altitude PID alone (the paper's PID baseline), or with the filter in its feedback.

    Tuned by :func:`admc.models.pid.tune_altitude_pid`. ``sigma_y`` (m): the declared sensor
    noise; given, the PID acts on the estimate of :func:`vertical_filter` ("PID + filter", a
    :class:`Cascade` with no outer controller); ``None`` (default): the bare :class:`PID` on
    the raw sensor, as the paper.
    """
    loop_args.check_pid_loop(locals())
    pid = altitude_pid(params, dt, **tuning)
    if sigma_y is None:
        return pid
    return Cascade(None, pid, name="PID+filter", estimator=vertical_filter(sigma_y, dt, params))


def vertical_filter(
    sigma_y: float, dt: float = 0.025, params: QuadrotorParams | None = None, **options: Any
) -> Any:
    """The Kalman filter of the feedback path for a declared sensor noise ``sigma_y`` (m):
    :class:`admc.estimation.vertical.VerticalKalman` (``options`` passed on)."""
    from ..estimation.vertical import VerticalKalman

    return VerticalKalman(params, dt, sigma_y=sigma_y, **options)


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
    sigma_y: float | None = None,
    filter_pid: bool = True,
    filter: Mapping[str, Any] | None = None,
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
    sigma_y
        The declared sensor noise (m). ``None`` (default): the raw sensor feeds eq. (19)'s
        correction and the PID — "DMC₀", the reference of docs/adaptive.md. Given: the Kalman
        filter of :func:`vertical_filter` sits in the feedback path ("DMC + filter"): its
        :math:`\\hat h` replaces :math:`y` in eq. (19) and, with ``filter_pid`` (default), in the
        PID. The filter's model is the loop's own, so :math:`\\mathbf s^u` is unchanged
        (docs/adaptive.md, "The estimator in the loop").
    filter
        Options of that filter (:class:`admc.estimation.vertical.VerticalKalman`: e.g.
        ``rate_noise``, the loop-transfer-recovery knob, or ``force_rate``); needs
        ``sigma_y``. :data:`admc.sim.presets.ROBUST_TUNING` uses it.
    """
    loop_args.check_dmc_loop(locals())
    pid = altitude_pid(params, dt, **(pid_tuning or {}))
    model, constraints = _model_and_limits(_resolve_model(model, pid, params), constraints, dt)
    n = n_model or max(p + 1, settling_samples(model))
    if thrust_limits:
        _add_thrust_limits(dmc_kwargs, pid, params, p)
    try:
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
    except TypeError as err:
        raise _keyword_error(err, "dmc_loop") from err
    if sigma_y is None:
        return Cascade(dmc, pid, name=f"DMC({dmc.solver})")
    try:
        estimator = vertical_filter(sigma_y, dt, params, **(filter or {}))
    except TypeError as err:
        raise ProblemError(f"filter: {err}") from err
    return Cascade(
        dmc,
        pid,
        name=f"DMC+filter({dmc.solver})",
        estimator=estimator,
        filter_pid=filter_pid,
    )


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
    variant: str = "physical",
    p: int = 20,
    c: int = 5,
    r: float = 0.01,
    alpha: float | None = None,
    constraints: Constraints | None = None,
    solver: str = "auto",
    h0: float = 1.0,
    params: QuadrotorParams | None = None,
    thrust_limits: bool = True,
    pid_tuning: dict[str, float] | None = None,
    sigma_y: float | None = None,
    **adaptive_kwargs: Any,
) -> Cascade:
    """Adaptive DMC commanding the altitude PID; ``variant`` picks the adaptation.

    ``"physical"`` (default): the filtered DMC of :func:`dmc_loop` (``sigma_y``, default
    0.02 m, the declared sensor noise; the loop's model) with
    :class:`admc.adaptive.physical.PhysicalAdaptation`: the effective mass by RLS, the filter
    re-derived for it, the PID's gains scaled and its feed-forward :math:`M g - \\hat F`, the
    filter's bandwidth switched by a CUSUM supervisor. Keyword arguments: ``supervisor``
    (:class:`admc.adaptive.change_supervisor.ChangeSupervisorConfig` or a mapping of its
    fields), ``tolerance``, ``adapt``, ``feed_forward``, ``estimate_mass``, ``quiet_sigma``,
    ``quiet_tolerance``, ``noise`` (``"measured"``: the filter re-designed for the noise
    measured in the loop), ``min_sigma``, ``scale_filter``, ``filter_pid``,
    ``filter`` (a mapping of :class:`admc.estimation.vertical.VerticalKalman` options). α
    defaults to 0.7 here (the filter, not α, keeps the noise out: docs/adaptive.md).
    ``engine="c"`` (:func:`dmc_loop`'s) puts its DMC step in C; the whole sample, adaptation
    included, runs in C under ``simulate(..., engine="c")`` (docs/codegen.md).

    ``"force"`` (:class:`admc.adaptive.ForceAdaptiveDMC`): the loop's model, a Kalman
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
    loop_args.check_admc_loop(locals())
    if variant == "physical":
        return _physical_loop(
            model,
            dt,
            p=p,
            c=c,
            r=r,
            alpha=PHYSICAL_ALPHA if alpha is None else alpha,
            constraints=constraints,
            solver=solver,
            h0=h0,
            params=params,
            thrust_limits=thrust_limits,
            pid_tuning=pid_tuning,
            sigma_y=DEFAULT_SIGMA_Y if sigma_y is None else sigma_y,
            **adaptive_kwargs,
        )
    if sigma_y is not None:
        raise ProblemError(f"sigma_y: only the 'physical' variant has a filter, not {variant!r}")
    if variant not in ("force", "rls", "paper"):
        raise ProblemError(
            f"variant: expected 'physical', 'force', 'rls' or 'paper', got {variant!r}"
        )
    build = _force_loop if variant == "force" else _arx_loop
    try:
        return build(
            variant,
            model,
            dt,
            DEFAULT_TUNING["alpha"] if alpha is None else alpha,
            dict(p=p, c=c, r=r, constraints=constraints, solver=solver, h0=h0),
            params,
            thrust_limits,
            pid_tuning,
            adaptive_kwargs,
        )
    except TypeError as err:
        raise _keyword_error(err, f"the {variant!r} variant") from err


def _keyword_error(err: TypeError, what: str) -> Exception:
    """A keyword the factory does not take, as admc's own error naming it (other TypeErrors
    are not the caller's input: they pass through)."""
    import re

    found = re.search(r"unexpected keyword argument '(\w+)'", str(err))
    if found is None:
        return err
    return ProblemError(f"{found.group(1)}: not a keyword of {what} ({err})")


def _force_loop(
    variant: str,
    model: ARXModel | str | None,
    dt: float,
    alpha: float,
    tuning: dict[str, Any],
    params: QuadrotorParams | None,
    thrust_limits: bool,
    pid_tuning: dict[str, float] | None,
    adaptive_kwargs: dict[str, Any],
) -> Cascade:
    """The ``force`` ADMC of :func:`admc_loop`."""
    from ..adaptive import ForceAdaptiveDMC
    from ..estimation.kalman import ForceObserver
    from ..models.linear import force_responses

    p, c, r, constraints = tuning["p"], tuning["c"], tuning["r"], tuning["constraints"]
    pid = altitude_pid(params, dt, **(pid_tuning or {}))
    model, constraints = _model_and_limits(_resolve_model(model, pid, params), constraints, dt)
    n = adaptive_kwargs.pop("n_model", None) or max(p + 1, settling_samples(model))
    if thrust_limits:
        _add_thrust_limits(adaptive_kwargs, pid, params, p)
    sd, sdz = force_responses(pid.gains, params, n=max(n, 400))
    adaptive_kwargs.setdefault("observer", ForceObserver(params, dt))
    _config_from_mapping(adaptive_kwargs, "force", None)
    if thrust_limits:
        adaptive_kwargs.setdefault("disturbance_output_response", sdz)
    ctl = ForceAdaptiveDMC(
        model.step_response(n),
        p,
        c,
        r,
        alpha=alpha,
        constraints=constraints,
        solver=tuning["solver"],
        u0=tuning["h0"],
        disturbance_response=sd,
        **adaptive_kwargs,
    )
    return Cascade(ctl, pid, name=f"ADMC({ctl.dmc.solver})")


def _arx_loop(
    variant: str,
    model: ARXModel | str | None,
    dt: float,
    alpha: float,
    tuning: dict[str, Any],
    params: QuadrotorParams | None,
    thrust_limits: bool,
    pid_tuning: dict[str, float] | None,
    adaptive_kwargs: dict[str, Any],
) -> Cascade:
    """The ``rls`` and ``paper`` ADMCs of :func:`admc_loop` (RLS on an ARX)."""
    from ..adaptive import AdaptiveDMC

    p, c, r, constraints = tuning["p"], tuning["c"], tuning["r"], tuning["constraints"]
    pid = altitude_pid(params, dt, **(pid_tuning or {}))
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
        solver=tuning["solver"],
        n_model=n,
        u0=tuning["h0"],
        reference=reference,
        **adaptive_kwargs,
    )
    return Cascade(ctl, pid, name=f"ADMC-{variant}({ctl.dmc.solver})")


#: The declared sensor noise of the default ADMC (m): Fig. 10's level.
DEFAULT_SIGMA_Y = 0.02
#: Eq. (16)'s α of the filtered ADMC: with the filter in the path α no longer has to keep the
#: noise out, so the reference trajectory may return faster than the raw DMC's 0.9.
PHYSICAL_ALPHA = 0.7
#: The keyword arguments of the ``physical`` variant (beside dmc_loop's).


def _physical_loop(
    model: ARXModel | str | None,
    dt: float,
    *,
    params: QuadrotorParams | None,
    sigma_y: float,
    **kwargs: Any,
) -> Cascade:
    """The ``physical`` ADMC: :func:`dmc_loop` with its filter, and the adaptation."""
    import dataclasses

    from ..adaptive.change_supervisor import ChangeSupervisorConfig
    from ..adaptive.physical import FULL_FORCE_RATE, PhysicalAdaptation

    options = {k: kwargs.pop(k) for k in PHYSICAL_OPTIONS if k in kwargs}
    sup = options.pop("supervisor", None)
    if isinstance(sup, Mapping):
        names = {f.name for f in dataclasses.fields(ChangeSupervisorConfig)}
        unknown = sorted(set(sup) - names)
        if unknown:
            raise ProblemError(f"supervisor.{unknown[0]}: not a field (valid: {sorted(names)})")
        sup = ChangeSupervisorConfig(**sup)
    filter_options = options.pop("filter", None) or {}
    adaptation = PhysicalAdaptation(params, dt, supervisor=sup, **options)
    if "force_rate" in filter_options:  # the user's rate under either schedule
        rate = float(filter_options["force_rate"])
        adaptation.force_rates = (rate, rate)
    if not adaptation.quiet(float(sigma_y)):  # the full adaptation: a fast force state
        filter_options = {"force_rate": FULL_FORCE_RATE, **filter_options}
    if "rls" in kwargs:
        raise ProblemError("rls: only the 'rls' and 'paper' variants have an estimator")
    try:
        cascade = dmc_loop(
            model, dt, params=params, sigma_y=sigma_y, filter=filter_options, **kwargs
        )
    except ProblemError as err:  # a keyword no part of the physical variant takes
        if ": not a keyword of dmc_loop" not in str(err):
            raise
        raise ProblemError(
            f"{str(err).split(':')[0]}: not a keyword of the 'physical' variant (it takes "
            f"dmc_loop's keywords and {', '.join(PHYSICAL_OPTIONS)})"
        ) from err
    cascade.adaptation = adaptation
    cascade.name = f"ADMC({cascade.outer.solver})"
    return cascade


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
