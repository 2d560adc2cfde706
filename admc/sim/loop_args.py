"""The arguments of the loop builders (:func:`admc.sim.loops.dmc_loop`, ``admc_loop``,
``pid_loop``), checked before anything is built.

Each builder's first line hands its ``locals()`` here. Every keyword is checked against the
variant it applies to (a name that variant does not take is a :class:`ProblemError` listing the
valid names), every size against its declared limit (:mod:`admc._validate`: ``p``, ``c``,
``n_model``) and every value by the one validation layer, so that ``dmc_loop(p="20")``,
``admc_loop(p=2**63)``, ``dither=`` under ``variant="force"`` or ``model=np.array([1, 2])``
fail at once with the field named, never with a native error from deep inside the build.
The values are only checked, not replaced: the builders pass them on as given (numpy integers
included), and the constructors they call convert them.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from functools import cache
from typing import Any

import numpy as np

from .._validate import (
    MAX_CONTROL_HORIZON,
    MAX_HORIZON,
    MAX_MAGNITUDE,
    MAX_MODEL_LENGTH,
    boolean,
    choice,
    instance,
    real,
    size,
)
from ..dmc.problem import Constraints
from ..exceptions import InputTypeError, ProblemError

__all__ = [
    "MODEL_NAMES",
    "VARIANTS",
    "check_admc_loop",
    "check_dmc_loop",
    "check_pid_loop",
    "keyword_error",
]

#: The models named by a string (``model=``).
MODEL_NAMES = ("loop", "paper", "identified")
#: ``admc_loop``'s variants.
VARIANTS = ("physical", "force", "rls", "paper")
#: The options of the ``physical`` variant beside :func:`dmc_loop`'s keywords.
PHYSICAL_OPTIONS = (
    "supervisor",
    "tolerance",
    "adapt",
    "feed_forward",
    "estimate_mass",
    "quiet_sigma",
    "quiet_tolerance",
    "noise",
    "min_sigma",
    "scale_filter",
    "filter",
)
#: The ARX orders of the models named by a string (None: the RLS variants' default, the paper's).
_ORDERS = {None: (2, 1), "paper": (2, 1), "identified": (2, 1), "loop": (4, 4)}
#: The longest sampling time of a loop (s): the altitude loop's models and filter are designed
#: for sampling well above its ~0.5 Hz bandwidth (with the default tuning the PID is unstable
#: from 0.2 s on); at 1.5e7 s the filter's Riccati equation has no solution.
MAX_DT = 1.0
#: What the builders set themselves: never a caller's keyword (a second value would be a
#: native "multiple values" TypeError).
_SET_BY_BUILDER = frozenset(
    {"self", "step_response", "nominal", "p", "c", "r", "alpha", "constraints", "solver", "u0"}
)


def _parameters(func: Callable[..., Any]) -> set[str]:
    """The named parameters of ``func`` (not ``*args``/``**kwargs``)."""
    kinds = (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
    return {n for n, p in inspect.signature(func).parameters.items() if p.kind not in kinds}


@cache
def dmc_keywords() -> tuple[str, ...]:
    """The keywords :func:`dmc_loop` passes on to :class:`admc.DMC` (``fast_path``,
    ``solver_settings``, ``output_constraint``, ``z0``, the disturbance responses)."""
    from ..dmc.controller import DMC

    return tuple(sorted(_parameters(DMC.__init__) - _SET_BY_BUILDER - {"n_model"}))


@cache
def pid_keywords() -> tuple[str, ...]:
    """The keywords of :func:`admc.models.pid.tune_altitude_pid` (``pid_tuning``'s keys)."""
    from ..models.pid import tune_altitude_pid

    return tuple(sorted(_parameters(tune_altitude_pid) - {"params", "dt"}))


@cache
def variant_keywords(variant: str) -> tuple[str, ...]:
    """The extra keywords ``admc_loop(variant=...)`` takes (beside its named ones)."""
    if variant == "physical":
        return tuple(sorted({*dmc_keywords(), "n_model", "filter_pid", *PHYSICAL_OPTIONS}))
    if variant == "force":
        from ..adaptive import ForceAdaptiveDMC

        own = _parameters(ForceAdaptiveDMC.__init__) - _SET_BY_BUILDER
        dmc = set(dmc_keywords()) - {"disturbance_response"}  # the builder's s^d
        return tuple(sorted((own | dmc) - {"disturbance_response"}))
    from ..adaptive import AdaptiveDMC

    return tuple(
        sorted((_parameters(AdaptiveDMC.__init__) - _SET_BY_BUILDER) | set(dmc_keywords()))
    )


def keyword_error(name: str, what: str, valid: tuple[str, ...]) -> ProblemError:
    """``name: not a keyword of <what> (valid: ...)``."""
    return ProblemError(f"{name}: not a keyword of {what} (valid: {', '.join(valid)})")


def _keywords(extra: Mapping[str, Any], valid: tuple[str, ...], what: str) -> None:
    for name in extra:
        if name not in valid:
            raise keyword_error(str(name), what, valid)


def _pid_tuning(name: str, tuning: object) -> None:
    """``None`` or a mapping of :func:`tune_altitude_pid`'s keywords (values checked there)."""
    if tuning is None:
        return
    if not isinstance(tuning, Mapping):
        raise InputTypeError(
            f"{name}: expected None or a mapping of {', '.join(pid_keywords())}, "
            f"got {type(tuning).__name__}"
        )
    for key in tuning:
        if key not in pid_keywords():
            raise ProblemError(
                f"{name}: {key!r} is not a PID tuning keyword (valid: {', '.join(pid_keywords())})"
            )


def _model(model: object) -> None:
    from ..models.arx import ARXModel

    if model is None or isinstance(model, ARXModel):
        return
    if not isinstance(model, str):
        raise InputTypeError(
            "model: expected an ARXModel, None or one of "
            f"{', '.join(repr(n) for n in MODEL_NAMES)}, got {type(model).__name__}"
        )
    choice("model", model, MODEL_NAMES)


def _common(args: Mapping[str, Any]) -> None:
    """The arguments every DMC cascade builder has, in the order of the signatures."""
    from ..models.quadrotor import QuadrotorParams

    _model(args["model"])
    real("dt", args["dt"], low=0.0, low_open=True, high=MAX_DT)
    p = size("p", args["p"], MAX_HORIZON, "the prediction horizon")
    c = size("c", args["c"], MAX_CONTROL_HORIZON, "the control horizon")
    if c > p:
        raise ProblemError(f"p, c: need 1 <= c <= p; got c={c}, p={p}")
    real("r", args["r"], low=0.0, max_abs=MAX_MAGNITUDE)
    if args["alpha"] is not None:
        real("alpha", args["alpha"], low=0.0, high=1.0, high_open=True)
    if args["constraints"] is not None:
        instance("constraints", args["constraints"], Constraints, "admc.Constraints or None")
    instance("solver", args["solver"], str, "a solver name (str)")
    real("h0", args["h0"], max_abs=MAX_MAGNITUDE)
    if args["params"] is not None:
        instance("params", args["params"], QuadrotorParams, "admc.QuadrotorParams or None")
    boolean("thrust_limits", args["thrust_limits"])
    _pid_tuning("pid_tuning", args["pid_tuning"])
    if args["sigma_y"] is not None:
        real("sigma_y", args["sigma_y"], low=0.0, low_open=True, max_abs=MAX_MAGNITUDE)
    _stable_pid_loop(args)


def tuned_gains(params: Any, dt: Any, tuning: Mapping[str, Any], fields: str) -> Any:
    """:func:`admc.models.pid.tune_altitude_pid`'s gains, its errors named by ``fields`` (the
    caller's own names for dt and the tuning) when they name a derived gain (``tf: …`` for
    ``omega = 1e-300``) or are native (a division by zero)."""
    from ..models.pid import tune_altitude_pid

    try:
        return tune_altitude_pid(params, dt, **tuning)
    except ProblemError as err:
        field = str(err).split(":", 1)[0]
        if field in tuning and fields.endswith("pid_tuning"):  # a key of the mapping
            raise ProblemError(f"pid_tuning.{err}") from err
        if field in ("params", "dt", *tuning):
            raise
        raise ProblemError(f"{fields}: the PID so tuned is not valid ({err})") from err
    except ArithmeticError as err:  # ZeroDivisionError, OverflowError
        raise ProblemError(f"{fields}: the PID so tuned is not valid ({err!r})") from err


def _stable_pid_loop(args: Mapping[str, Any]) -> None:
    """The PID loop the DMC commands must be stable at hover: its step responses (the DMC's
    model, the thrust rows) are the cascade's models, and an unstable loop has none (at
    dt = 1 s the default tuning is unstable: the thrust rows overflowed to inf)."""
    from ..models.linear import loop_model

    gains = tuned_gains(args["params"], args["dt"], args["pid_tuning"] or {}, "dt, pid_tuning")
    try:
        radius = float(np.max(np.abs(loop_model(gains, args["params"]).poles)))
    except ProblemError as err:  # coefficients beyond 1e100 (dt = 1e33)
        raise ProblemError(
            f"dt, pid_tuning: the altitude loop so tuned has no representable model ({err})"
        ) from err
    if not radius < 1.0:
        raise ProblemError(
            f"dt, pid_tuning: the altitude PID so tuned is unstable at hover (closed-loop pole "
            f"radius {radius:.4g} >= 1, dt = {args['dt']!r}): no DMC can be built on it"
        )


def _n_model(value: object, p: int, high: int, what: str) -> None:
    """``n_model`` within ``p … high``; when it is not given the builder takes at least
    ``p + 1`` samples, so ``p`` itself must leave room for them."""
    if value is not None:
        n = size("n_model", value, high, what)
        if n < p:
            raise ProblemError(f"n_model: need n_model >= p; got n_model={n}, p={p}")
    elif p + 1 > high:
        raise ProblemError(
            f"p: the model takes p + 1 = {p + 1} samples, above {high} (the limit on {what})"
        )


def check_dmc_loop(args: Mapping[str, Any]) -> None:
    """:func:`admc.sim.loops.dmc_loop`'s arguments (its ``locals()``).

    Raises
    ------
    ProblemError
        A keyword it does not take (the valid ones listed), a size beyond its limit, a value
        out of range; :class:`InputTypeError` for one of the wrong type.
    """
    _common(args)
    _n_model(args["n_model"], int(args["p"]), MAX_MODEL_LENGTH, "a model's length")
    boolean("filter_pid", args["filter_pid"])
    _filter_table(args["filter"])
    if args["filter"] and args["sigma_y"] is None:
        raise ProblemError("filter: the filter's options need sigma_y (the declared noise)")
    _keywords(args["dmc_kwargs"], dmc_keywords(), "dmc_loop")


def _filter_table(table: Any) -> None:
    """``filter``: ``None`` or a mapping of :class:`VerticalKalman` options."""
    if table is not None and not isinstance(table, Mapping):
        raise InputTypeError(
            f"filter: expected a mapping of VerticalKalman options, got {type(table).__name__}"
        )


def check_admc_loop(args: Mapping[str, Any]) -> None:
    """:func:`admc.sim.loops.admc_loop`'s arguments (its ``locals()``), each keyword against
    the variant's own (:func:`variant_keywords`)."""
    variant = choice("variant", args["variant"], VARIANTS)
    _common(args)
    from ..models.arx import ARXModel

    extra = args["adaptive_kwargs"]
    if "rls" in extra and variant not in ("rls", "paper"):
        raise ProblemError("rls: only the 'rls' and 'paper' variants have an estimator")
    _keywords(extra, variant_keywords(variant), f"the {variant!r} variant")
    if variant != "physical" and args["sigma_y"] is not None:
        raise ProblemError(f"sigma_y: only the 'physical' variant has a filter, not {variant!r}")
    p = int(args["p"])
    if variant in ("rls", "paper"):
        from ..models.arx import max_unrolled_samples

        # the RLS variants rebuild the step response symbolically (a CasADi Function of θ):
        # its length is bounded by the model's order (the paper's ARX(2,1) by default, the
        # loop model's 4, 4)
        model = args["model"]
        na, nb = (model.na, model.nb) if isinstance(model, ARXModel) else _ORDERS[model]
        _n_model(extra.get("n_model"), p, max_unrolled_samples(na, nb), "an unrolled model")
    elif variant == "force":
        from ..models.linear import MAX_FORCE_SAMPLES

        _n_model(extra.get("n_model"), p, MAX_FORCE_SAMPLES, "a force response's length")
    else:
        _n_model(extra.get("n_model"), p, MAX_MODEL_LENGTH, "a model's length")
    reference = extra.get("reference", "identified")
    if variant in ("rls", "paper") and not (
        isinstance(reference, ARXModel) or reference is None or isinstance(reference, str)
    ):
        raise InputTypeError(
            f"reference: expected 'identified', an ARXModel or None, got {type(reference).__name__}"
        )
    if variant in ("rls", "paper") and isinstance(reference, str):
        choice("reference", reference, ("identified",))
    for flag in ("filter_pid", "adapt", "always", "feed_forward", "estimate_mass"):
        if flag in extra:
            boolean(flag, extra[flag])
    _filter_table(extra.get("filter"))


def check_pid_loop(args: Mapping[str, Any]) -> None:
    """:func:`admc.sim.loops.pid_loop`'s arguments (its ``locals()``): ``tuning`` holds
    :func:`admc.models.pid.tune_altitude_pid`'s keywords only."""
    from ..models.quadrotor import QuadrotorParams

    real("dt", args["dt"], low=0.0, low_open=True, high=MAX_DT)
    if args["params"] is not None:
        instance("params", args["params"], QuadrotorParams, "admc.QuadrotorParams or None")
    if args["sigma_y"] is not None:
        real("sigma_y", args["sigma_y"], low=0.0, low_open=True, max_abs=MAX_MAGNITUDE)
    _keywords(args["tuning"], pid_keywords(), "pid_loop")
    tuned_gains(args["params"], args["dt"], args["tuning"], ", ".join(["dt", *args["tuning"]]))
