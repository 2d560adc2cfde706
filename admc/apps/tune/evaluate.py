"""One batch of trials: their runs through the study runner, aggregated into objectives and
constraint values.

A trial is the spec's study with the trial's parameters added to ``fixed``
(:meth:`TuneSpec.trial_study`): its runs (scenarios × replicates, seeds from the study's
``SeedSequence``) are the study runner's :class:`~admc.apps.study.spec.Run` and
:func:`~admc.apps.study.runner.run_point`, dispatched as studies are (local pool, Dask,
any executor) and appended to the runner's CSV (:class:`~admc.apps.study.store.ResultFile`):
a run whose key is already there is not run again, so a trial interrupted by a kill is
re-evaluated from its rows. The margins (:func:`admc.linear.cascade_margins`) are one call per
trial, in this process, when a goal names them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..study.spec import Run
from .spec import FAILED, MARGIN_METRICS, Constraint, Objective, TuneSpec

#: A constraint value standing for "cannot tell" (a metric that is nan): violated.
UNKNOWN = 1e9


@dataclass(frozen=True)
class Outcome:
    """What one trial gave: objective values, constraint values (> 0 violated), the trial's
    metrics (margins, failed share) and its run keys."""

    values: tuple[float, ...]
    constraints: dict[str, float]
    metrics: dict[str, float] = field(default_factory=dict)
    keys: tuple[str, ...] = ()

    @property
    def feasible(self) -> bool:
        """Every constraint value ``<= 0``."""
        return all(v <= 0 for v in self.constraints.values())


def trial_runs(spec: TuneSpec, params: Mapping[str, Any]) -> list[Run]:
    """The runs of one trial (the study runner's, with their keys)."""
    return spec.trial_study(params).runs()


#: Margins by (controller, dt, settings) in this process: a point a sampler proposes again,
#: or a replay's, is analysed once (the linear loop depends on the settings only).
_MARGINS: dict[tuple[Any, ...], dict[str, float]] = {}


def margins(spec: TuneSpec, params: Mapping[str, Any]) -> dict[str, float]:
    """The trial's :data:`MARGIN_METRICS` (nan each when the controller cannot be built or
    analysed: then a margin constraint is violated, the trial is not lost)."""
    study = spec.trial_study(params)
    settings = study.settings({})
    key = (
        study.controller,
        settings.get("dt", study.dt),
        tuple(sorted((k, repr(v)) for k, v in settings.items())),
    )
    if key not in _MARGINS:
        _MARGINS[key] = _margins(study, settings)
    return dict(_MARGINS[key])


def _margins(study: Any, settings: dict[str, Any]) -> dict[str, float]:
    from threadpoolctl import threadpool_limits

    from ...models.linear import cascade_margins
    from ..study.settings import build_controller

    nan = dict.fromkeys(MARGIN_METRICS, math.nan)
    try:
        ctl = build_controller(study.controller, settings, float(settings.get("dt", study.dt)))
        # One BLAS thread: the closed loop's 296 x 296 eig takes 0.05 s on one, 0.3-0.8 s
        # on a shared machine's every core (measured on the 2-core CI box, docs/tuning.md).
        with threadpool_limits(1):
            m = cascade_margins(ctl)
    except Exception:  # a setting the linear analysis refuses: the trial is infeasible
        return nan
    return {
        "outer_gm_db": m.outer.gain_margin_db,
        "outer_lower_gm_db": m.outer.lower_gain_margin_db,
        "outer_pm_deg": m.outer.phase_margin,
        "sensor_gm_db": m.sensor.gain_margin_db,
        "sensor_lower_gm_db": m.sensor.lower_gain_margin_db,
        "sensor_pm_deg": m.sensor.phase_margin,
        "spectral_radius": m.spectral_radius,
    }


def aggregate(values: Sequence[float], how: str, high_is_worse: bool) -> float:
    """``median``, ``mean`` or ``worst`` (the largest if ``high_is_worse``, else the smallest)
    of the finite-or-infinite values (nan left out; nan if none is left)."""
    arr = np.asarray(values, dtype=float)
    arr = arr[~np.isnan(arr)]
    if arr.size == 0:
        return math.nan
    if how == "median":
        return float(np.median(arr))
    if how == "mean":
        return float(np.mean(arr))
    return float(arr.max() if high_is_worse else arr.min())


def _goal_value(
    goal: Objective | Constraint,
    rows: Sequence[Mapping[str, Any]],
    trial: Mapping[str, float],
    high_is_worse: bool,
) -> float:
    if goal.metric in trial:
        return float(trial[goal.metric])
    picked = [r for r in rows if not goal.scenarios or r["scenario"] in goal.scenarios]
    values = [float(r[goal.metric]) for r in picked if r["status"] == "ok"]
    return aggregate(values, goal.aggregate, high_is_worse)


def score(spec: TuneSpec, rows: Sequence[Mapping[str, Any]], trial: Mapping[str, float]) -> Outcome:
    """Objectives and constraint values of one trial from its run rows and trial metrics.

    An objective with no ``ok`` run is ``inf`` (``-inf`` when maximised); a constraint whose
    metric is nan is :data:`UNKNOWN` (violated). ``failed_share <= 0`` is always the first
    constraint: a trial with a failed run is never feasible.
    """
    n = len(rows)
    failed = sum(r["status"] != "ok" for r in rows) / n if n else 1.0
    metrics = {**trial, FAILED: failed}
    values = []
    for goal in spec.objectives:
        v = _goal_value(goal, rows, metrics, goal.direction == "minimize")
        if math.isnan(v):
            v = math.inf if goal.direction == "minimize" else -math.inf
        values.append(v)
    cons = {f"{FAILED}<=0": failed}
    for con in spec.constraints:
        for name, bound, side in con.bounds():
            v = _goal_value(con, rows, metrics, side == "max")
            if math.isnan(v):
                c = UNKNOWN
            else:
                c = bound - v if side == "min" else v - bound
            cons[name] = float(np.clip(c, -UNKNOWN, UNKNOWN))
    return Outcome(tuple(values), cons, metrics, tuple(r["key"] for r in rows))


def evaluate(
    spec: TuneSpec,
    batch: Sequence[Mapping[str, Any]],
    store: Any,
    known: dict[str, dict[str, Any]],
    dispatch: Callable[[list[Run], Callable[[list[dict[str, Any]]], None]], None],
) -> list[Outcome]:
    """Score a batch of trials: their runs not in ``known`` (key -> row, the result file's
    rows) dispatched together, each row appended to ``store`` as it arrives."""
    from ..interrupt import deferred_sigint

    per_trial = [trial_runs(spec, params) for params in batch]
    todo: dict[str, Run] = {}
    for runs in per_trial:
        for r in runs:
            if r.key not in known and r.key not in todo:  # a row, failed or not, is its result
                todo[r.key] = r
    trial_metrics = [margins(spec, p) if spec.margins_needed() else {} for p in batch]

    def write(rows: list[dict[str, Any]]) -> None:
        with deferred_sigint():  # a Ctrl-C waits for the whole lines
            store.append_many(rows)
        for row in rows:
            known[row["key"]] = row

    dispatch(list(todo.values()), write)
    return [
        score(spec, [known[r.key] for r in runs], m)
        for runs, m in zip(per_trial, trial_metrics, strict=True)
    ]
