"""A study's settings: names from the controller factories' signatures, values by building.

:func:`check_settings` runs before the first simulation: the setting names (:func:`check_names`,
against the signatures of the :mod:`admc.sim.loops` factories, :func:`valid_settings`) and every
grid point's controller (:func:`build_controller`, built once here, or rejected with the point,
the value and the reason). docs/studies.md has the format.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
from collections.abc import Iterable, Mapping
from typing import Any

from ...exceptions import ProblemError
from .spec import STUDY_SETTINGS, Study, _optional_real, _real, _short


def _params(func: Any, skip: tuple[str, ...] = ()) -> set[str]:
    sig = inspect.signature(func)
    return {
        n
        for n, p in sig.parameters.items()
        if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL) and n not in ("self", *skip)
    }


def valid_settings(controller: str) -> dict[str, set[str]]:
    """The setting names of a controller: ``{"": names, "supervisor": fields, ...}``.

    Read from the signatures of :mod:`admc.sim.loops`' factory and the classes it passes its
    keyword arguments on to, plus the study's own :data:`STUDY_SETTINGS`; a mapping setting
    (``supervisor``, ``rls``, ``pid_tuning``, ``solver_settings``) lists its fields.
    """
    from ...adaptive import (
        AdaptiveDMC,
        ForceAdaptiveDMC,
        ForceSupervisorConfig,
        SupervisorConfig,
    )
    from ...adaptive.change_supervisor import ChangeSupervisorConfig
    from ...adaptive.physical import PhysicalAdaptation
    from ...dmc.controller import DMC
    from ...estimation.rls import RLS
    from ...estimation.vertical import VerticalKalman
    from ...models.pid import tune_altitude_pid
    from ...sim.loops import admc_loop, dmc_loop

    pid_fields = _params(tune_altitude_pid, ("params", "dt"))
    internal = ("step_response", "nominal", "u0", "params", "constraints", "output_constraint")
    objects = ("observer", "disturbance_response", "disturbance_output_response", "reference")
    if controller == "pid":
        return {"": pid_fields | {"dt", "t_end"}}
    names = _params(DMC.__init__, (*internal, *objects, "z0"))
    if controller == "dmc":
        names |= _params(dmc_loop, ("params", "constraints"))
    else:
        names |= _params(admc_loop, ("params", "constraints"))
        names |= _params(AdaptiveDMC.__init__, (*internal, *objects, "disturbance_model"))
        names |= _params(ForceAdaptiveDMC.__init__, (*internal, *objects))
        names |= _params(PhysicalAdaptation.__init__, ("params", "dt", "supervisor"))
    names |= set(STUDY_SETTINGS)
    fields: dict[str, set[str]] = {"": names, "pid_tuning": pid_fields, "solver_settings": set()}
    fields["filter"] = _params(VerticalKalman.__init__, ("params", "dt", "sigma_y"))
    if controller == "admc":
        fields["supervisor"] = (
            {f.name for f in dataclasses.fields(SupervisorConfig)}
            | {f.name for f in dataclasses.fields(ForceSupervisorConfig)}
            | {f.name for f in dataclasses.fields(ChangeSupervisorConfig)}
        )
        fields["rls"] = _params(RLS.__init__, ("n_params", "theta0"))
    return fields


def check_names(study: Study) -> None:
    """Every setting name in ``grid`` and ``fixed`` is one the controller has; else a
    :class:`ProblemError` naming it and listing the valid ones."""
    valid = valid_settings(study.controller)
    for where, table in (("grid", study.grid), ("fixed", study.fixed)):
        for key in table:
            head, _, sub = key.partition(".")
            if sub:
                if head not in valid or head == "":
                    mappings = sorted(k for k in valid if k)
                    raise ProblemError(
                        f"{where}.{key}: {head} is not a table setting of the "
                        f"{study.controller} controller (those are: {mappings})"
                    )
                if valid[head] and sub not in valid[head]:
                    raise ProblemError(
                        f"{where}.{key}: not a field of {head} (valid: {sorted(valid[head])})"
                    )
            elif key not in valid[""]:
                raise ProblemError(
                    f"{where}.{key}: not a setting of the {study.controller} controller "
                    f"(valid: {', '.join(sorted(valid['']))})"
                )


def nest(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``{"supervisor.z_on": 3}`` -> ``{"supervisor": {"z_on": 3}}``."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        head, _, sub = key.partition(".")
        if sub:
            out.setdefault(head, {})[sub] = value
        else:
            out[key] = value
    return out


def build_controller(controller: str, settings: Mapping[str, Any], dt: float) -> Any:
    """The controller of one grid point (fresh: controllers keep state)."""
    from ...dmc.problem import Constraints
    from ...sim.loops import admc_loop, dmc_loop, pid_loop

    kwargs = nest({k: v for k, v in settings.items() if k not in ("dt", "t_end")})
    if controller == "pid":
        return pid_loop(dt, **kwargs)
    rate = kwargs.pop("climb_rate", None)
    if rate is not None:
        rate = _real("climb_rate", rate)
        kwargs["constraints"] = Constraints(0.0, 20.0, -rate * dt, rate * dt)
    if controller == "dmc":
        return dmc_loop(dt=dt, **kwargs)
    return admc_loop(dt=dt, **kwargs)


def _describe_point(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={_short(v)}" for k, v in point.items()) or "(no grid)"


def sample_points(study: Study, limit: int, seed: int = 0) -> list[dict[str, Any]]:
    """At most ``limit`` grid points (all of them if there are no more): first a cover in
    which every value of every setting appears at least once (point ``i`` takes value
    ``i mod n`` of each setting), then points drawn at random (``seed``) from the rest."""
    import random

    if study.n_points <= limit:
        return list(study.grid_points())
    keys = sorted(study.grid)
    longest = max((len(study.grid[k]) for k in keys), default=1)
    chosen: dict[tuple[int, ...], None] = {}
    for i in range(min(longest, limit)):
        chosen[tuple(i % len(study.grid[k]) for k in keys)] = None
    rng = random.Random(seed)
    sizes = [len(study.grid[k]) for k in keys]
    tries = 0
    while len(chosen) < limit and tries < 20 * limit:
        chosen[tuple(rng.randrange(n) for n in sizes)] = None
        tries += 1
    picked = list(chosen)[:limit]  # a setting of more than ``limit`` values: its first ones
    return [{k: study.grid[k][j] for k, j in zip(keys, idx, strict=True)} for idx in picked]


def check_settings(
    study: Study, max_report: int = 3, points: Iterable[Mapping[str, Any]] | None = None
) -> int:
    """Validate the settings before any run: names (:func:`check_names`), then every grid
    point's controller is built (or only ``points``, e.g. :func:`sample_points`).

    Returns the number of grid points checked.

    Raises
    ------
    ProblemError
        An unknown name (with the valid ones), or the grid points whose controller cannot be
        built, each with its values and the reason (the first ``max_report`` of them).
    """
    from ...sim.scenarios import SCENARIOS

    check_names(study)
    failures = []
    n = 0
    for point in study.grid_points() if points is None else points:
        n += 1
        settings = study.settings(point)
        try:
            dt = _real("dt", settings.get("dt", study.dt))
            t_end = _optional_real("t_end", settings.get("t_end", study.t_end))
            for name in study.scenarios:
                samples = (t_end or SCENARIOS[name].t_end) / dt
                if not 1 <= samples <= 1e8:
                    raise ProblemError(f"dt: t_end / dt = {samples:.3g} samples, need 1 to 1e8")
            build_controller(study.controller, settings, dt)
        except Exception as err:  # any failure to build is the point's fault: report it
            failures.append(f"{_describe_point(point)}: {_reason(err)}")
    if failures:
        more = f" (and {len(failures) - max_report} more)" if len(failures) > max_report else ""
        head = f"{len(failures)} of {n} grid points of {study.name} cannot be built: "
        raise ProblemError(head + "; ".join(failures[:max_report]) + more)
    return n


def _reason(err: BaseException) -> str:
    text = " ".join(str(err).split())
    found = re.search(r"unexpected keyword argument '(\w+)'", text)
    if isinstance(err, TypeError) and found:
        return f"{found.group(1)}: not a setting here"
    if isinstance(err, ProblemError):
        return text
    return f"{type(err).__name__}: {text}" if text else type(err).__name__
