"""A tuning declaration: the search box, the objectives, the hard constraints, the search.

A tuning file (``studies/tune/*.toml``, format in docs/tuning.md) is a study file (controller,
scenarios, seed, replicates, ``[fixed]``...: :mod:`admc.apps.study.spec`) without a grid and
with a search box instead:

.. code-block:: toml

    name = "dmc_tune"
    controller = "dmc"
    scenarios = ["step", "disturbance"]
    [fixed]
    solver = "daqp"
    [search]
    p = {low = 5, high = 60}                   # int range (both ends integers)
    r = {low = 0.01, high = 10.0, log = true}  # float range, log-uniform
    model = {choices = ["loop", "paper"]}      # categorical
    [[objective]]
    metric = "iae"
    aggregate = "median"                       # over scenarios and seeds: median, mean, worst
    [[constraint]]
    metric = "sensor_pm_deg"
    min = 45
    [tune]
    n_trials = 40
    sampler = "tpe"                            # or "nsga2" (two or more objectives)
    sampler_seed = 0
    storage = "results/dmc_tune.db"            # Optuna's SQLite database of the trials

Everything is checked here, before any trial: the file's shape, every range (empty, inverted,
a log range through zero), the parameter names (against the controller factories'
signatures, :func:`admc.apps.study.settings.check_names`), every metric (known, and produced by
this controller's runs) and the storage path (a regular file or a new name).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...exceptions import InputTypeError, ProblemError
from ..study.schema import ADAPTIVE, METRICS
from ..study.spec import TOP_KEYS, Study, _check_value, _short

#: Metrics of a whole trial (one per setting, not per run): :func:`admc.linear.cascade_margins`
#: at both loop breaks, computed once per trial when a constraint or objective names them.
MARGIN_METRICS = {
    "outer_gm_db": "gain margin at the altitude command (dB; upper)",
    "outer_lower_gm_db": "lower gain margin at the altitude command (dB; -inf: none)",
    "outer_pm_deg": "phase margin at the altitude command (degrees)",
    "sensor_gm_db": "gain margin at the altitude measurement (dB; upper)",
    "sensor_lower_gm_db": "lower gain margin at the altitude measurement (dB; -inf: none)",
    "sensor_pm_deg": "phase margin at the altitude measurement (degrees)",
    "spectral_radius": "largest closed-loop pole modulus of the linear loop (< 1: stable)",
}
#: Share of a trial's runs whose status is not ``ok`` (error, diverged, timeout): always a
#: hard constraint (``<= 0``), and a metric that may be named.
FAILED = "failed_share"
AGGREGATES = ("median", "mean", "worst")
SAMPLERS = ("tpe", "nsga2", "random")
DIRECTIONS = ("minimize", "maximize")
#: Study keys a tuning file may carry (those of a study file but the grid and margins).
STUDY_KEYS = sorted(set(TOP_KEYS) - {"grid", "margins"})
TUNE_TOP_KEYS = {*STUDY_KEYS, "search", "baseline", "objective", "constraint", "tune"}
TUNE_KEYS = (
    "n_trials",
    "sampler",
    "sampler_seed",
    "batch",
    "storage",
    "runs",
    "n_startup",
    "population",
)
#: Most trials one tuning run may declare.
MAX_TRIALS = 100_000


def run_metrics(controller: str) -> set[str]:
    """The per-run metrics this controller's rows carry (:mod:`admc.apps.study.schema`)."""
    return set(METRICS) | (set(ADAPTIVE) if controller == "admc" else set())


def known_metrics(controller: str) -> set[str]:
    """Every metric an objective or a constraint may name for this controller."""
    trial = set(MARGIN_METRICS) if controller != "pid" else set()
    return run_metrics(controller) | trial | {FAILED}


@dataclass(frozen=True)
class Param:
    """One dimension of the search box.

    ``kind`` is ``"float"`` (``low``..``high``, log-uniform with ``log``), ``"int"``
    (``low``..``high`` inclusive, every ``step``) or ``"categorical"`` (``choices``).
    """

    name: str
    kind: str
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    step: int = 1
    choices: tuple[Any, ...] = ()

    def __post_init__(self) -> None:
        where = f"search.{self.name}"
        if self.kind not in ("float", "int", "categorical"):
            raise ProblemError(
                f"{where}: type must be float, int or categorical, got {self.kind!r}"
            )
        if self.kind == "categorical":
            if not self.choices:
                raise ProblemError(f"{where}: choices is an empty list")
            choices = tuple(_check_value(where, v) for v in self.choices)
            if len({(type(v).__name__, v) for v in choices}) != len(choices):
                raise ProblemError(f"{where}: a choice listed twice in {list(choices)}")
            object.__setattr__(self, "choices", choices)
            return
        for end in ("low", "high"):
            value = getattr(self, end)
            ok_int = isinstance(value, int) and not isinstance(value, bool)
            ok = ok_int or (self.kind == "float" and isinstance(value, float))
            if not ok:
                want = "an integer" if self.kind == "int" else "a number"
                raise ProblemError(f"{where}: {end} must be {want}, got {_short(value)}")
            if not math.isfinite(float(value)):
                raise ProblemError(f"{where}: {end} must be finite, got {value!r}")
        low, high = self.low, self.high
        assert low is not None and high is not None  # checked above; for mypy
        if not low < high:
            what = "empty" if low == high else "inverted"
            raise ProblemError(f"{where}: the range {low!r}..{high!r} is {what} (need low < high)")
        if not isinstance(self.log, bool):
            raise ProblemError(f"{where}: log must be true or false")
        if self.log and low <= 0:
            raise ProblemError(f"{where}: a log range needs low > 0, got {low!r}")
        if self.kind == "int":
            if isinstance(self.step, bool) or not isinstance(self.step, int) or self.step < 1:
                raise ProblemError(f"{where}: step must be an integer >= 1")
            if self.log and self.step != 1:
                raise ProblemError(f"{where}: a log int range takes no step")
        else:
            object.__setattr__(self, "low", float(low))
            object.__setattr__(self, "high", float(high))

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is a point of this dimension."""
        if self.kind == "categorical":
            return any(type(value) is type(c) and value == c for c in self.choices)
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        assert self.low is not None and self.high is not None
        if self.kind == "int":
            return (
                isinstance(value, int)
                and self.low <= value <= self.high
                and (value - int(self.low)) % self.step == 0
            )
        return self.low <= value <= self.high

    def distribution(self) -> Any:
        """Optuna's distribution of this dimension."""
        import optuna.distributions as d

        if self.kind == "categorical":
            return d.CategoricalDistribution(list(self.choices))
        assert self.low is not None and self.high is not None
        if self.kind == "int":
            step = 1 if self.log else self.step
            return d.IntDistribution(int(self.low), int(self.high), log=self.log, step=step)
        return d.FloatDistribution(float(self.low), float(self.high), log=self.log)

    def grid(self, n: int) -> list[Any]:
        """``n`` values spread over the dimension (every choice / integer when fewer)."""
        import numpy as np

        if self.kind == "categorical":
            return list(self.choices)
        assert self.low is not None and self.high is not None
        if self.kind == "int":
            values = list(range(int(self.low), int(self.high) + 1, self.step))
            if len(values) <= n:
                return values
            idx = np.unique(np.round(np.linspace(0, len(values) - 1, n)).astype(int))
            return [values[i] for i in idx]
        if self.log:
            return [float(v) for v in np.geomspace(self.low, self.high, n)]
        return [float(v) for v in np.linspace(self.low, self.high, n)]


@dataclass(frozen=True)
class Objective:
    """A run metric aggregated over a trial's runs (scenarios × replicates).

    ``worst`` is the largest value when minimising, the smallest when maximising;
    ``scenarios`` restricts the runs aggregated (default: all).
    """

    metric: str
    aggregate: str = "median"
    direction: str = "minimize"
    scenarios: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        where = f"[{','.join(self.scenarios)}]" if self.scenarios else ""
        return f"{self.aggregate}_{self.metric}{where}"


@dataclass(frozen=True)
class Constraint:
    """A hard goal: ``metric >= min`` and/or ``metric <= max`` for the aggregate (default
    ``worst``: the runs' smallest value against ``min``, largest against ``max``)."""

    metric: str
    min: float | None = None
    max: float | None = None
    aggregate: str = "worst"
    scenarios: tuple[str, ...] = ()

    def bounds(self) -> list[tuple[str, float, str]]:
        """``(name, bound, side)`` per bound: the constraint's name in Optuna's trials."""
        where = f"[{','.join(self.scenarios)}]" if self.scenarios else ""
        out = []
        if self.min is not None:
            out.append((f"{self.metric}{where}>={self.min:g}", self.min, "min"))
        if self.max is not None:
            out.append((f"{self.metric}{where}<={self.max:g}", self.max, "max"))
        return out


@dataclass(frozen=True)
class TuneSpec:
    """A parsed, validated tuning declaration (docs/tuning.md).

    Parameters
    ----------
    study
        The study every trial runs (its ``fixed`` settings, scenarios, seed, replicates...); a
        trial is this study with the trial's parameters added to ``fixed``.
    search
        The search box, one :class:`Param` per setting (dotted names for table fields:
        ``supervisor.threshold``).
    objectives
        One (single-objective search) or more (a Pareto front).
    constraints
        Hard goals; a trial meeting all of them (and with every run ``ok``) is feasible.
    baseline
        The shipped default's values of the search parameters (evaluated as trial 0), or
        ``None`` for no baseline trial.
    n_trials, sampler, sampler_seed, batch, n_startup, population
        The search: trials in all (the baseline included), ``"tpe"``, ``"nsga2"`` or
        ``"random"``, its seed, the trials asked together (evaluated in parallel), TPE's
        random start-up trials, NSGA-II's population.
    storage, runs
        Optuna's SQLite database of the trials, and the study runner's CSV of the runs.
    """

    study: Study
    search: tuple[Param, ...]
    objectives: tuple[Objective, ...]
    constraints: tuple[Constraint, ...] = ()
    baseline: dict[str, Any] | None = None
    n_trials: int = 40
    sampler: str = "tpe"
    sampler_seed: int = 0
    batch: int = 1
    n_startup: int = 10
    population: int = 20
    storage: Path = Path("results/tune.db")
    runs: Path = Path("results/tune.csv")
    fixed_names: tuple[str, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        from ..study.paths import check_file_path

        controller = self.study.controller
        names = [p.name for p in self.search]
        if not names:
            raise ProblemError("search: an empty search box (give at least one parameter)")
        if len(set(names)) != len(names):
            raise ProblemError(f"search: a parameter listed twice in {names}")
        both = sorted(set(names) & set(self.study.fixed))
        if both:
            raise ProblemError(f"search.{both[0]}: also in fixed; give a setting in one place")
        if not self.objectives:
            raise ProblemError("objective: none given (add an [[objective]] table)")
        produced = known_metrics(controller)
        goals: list[Objective | Constraint] = [*self.objectives, *self.constraints]
        for i, goal in enumerate(goals):
            kind = "objective" if i < len(self.objectives) else "constraint"
            _check_metric(kind, goal.metric, controller, produced)
            if goal.aggregate not in AGGREGATES:
                raise ProblemError(
                    f"{kind}.aggregate: must be one of {AGGREGATES}, got {goal.aggregate!r}"
                )
            unknown = [s for s in goal.scenarios if s not in self.study.scenarios]
            if unknown:
                raise ProblemError(
                    f"{kind}.scenarios: {unknown} not among the study's "
                    f"{list(self.study.scenarios)}"
                )
        for goal in self.objectives:
            if goal.direction not in DIRECTIONS:
                raise ProblemError(
                    f"objective.direction: must be minimize or maximize, got {goal.direction!r}"
                )
        for con in self.constraints:
            if con.min is None and con.max is None:
                raise ProblemError(f"constraint.{con.metric}: give min, max or both")
            for side in ("min", "max"):
                value = getattr(con, side)
                if value is not None and (
                    isinstance(value, bool)
                    or not isinstance(value, int | float)
                    or not math.isfinite(value)
                ):
                    raise ProblemError(f"constraint.{con.metric}: {side} must be a finite number")
            if con.min is not None and con.max is not None and not con.min <= con.max:
                raise ProblemError(f"constraint.{con.metric}: min {con.min} > max {con.max}")
        if self.sampler not in SAMPLERS:
            raise ProblemError(f"tune.sampler: must be one of {SAMPLERS}, got {self.sampler!r}")
        if self.sampler == "nsga2" and len(self.objectives) < 2:
            raise ProblemError("tune.sampler: nsga2 needs two or more objectives (or use tpe)")
        for key, low, high in (
            ("n_trials", 1, MAX_TRIALS),
            ("sampler_seed", 0, 2**32 - 1),
            ("batch", 1, 1024),
            ("n_startup", 0, MAX_TRIALS),
            ("population", 2, MAX_TRIALS),
        ):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise ProblemError(
                    f"tune.{key}: must be an integer in {low}..{high}, got {value!r}"
                )
        object.__setattr__(
            self, "storage", check_file_path(_path("storage", self.storage), "storage")
        )
        object.__setattr__(self, "runs", check_file_path(_path("runs", self.runs), "runs"))
        if Path(self.storage).resolve() == Path(self.runs).resolve():
            raise ProblemError("tune.runs: the same file as tune.storage")
        if self.baseline is not None:
            for p in self.search:
                if p.name not in self.baseline:
                    raise ProblemError(f"baseline.{p.name}: no value (give it in [baseline])")
                if not p.contains(self.baseline[p.name]):
                    raise ProblemError(
                        f"baseline.{p.name}: {self.baseline[p.name]!r} is outside the search box"
                    )
            extra = sorted(set(self.baseline) - set(names))
            if extra:
                raise ProblemError(f"baseline.{extra[0]}: not a search parameter")
        from ..study.settings import check_names

        try:
            check_names(self.trial_study(self.baseline or self.corner()))
        except ProblemError as err:
            text = str(err)
            for n in names:  # the search's names were checked as fixed ones: say where
                if text.startswith(f"fixed.{n}:"):
                    raise ProblemError(f"search.{text[len('fixed.') :]}") from None
            raise

    @property
    def directions(self) -> list[str]:
        """Optuna's directions, one per objective."""
        return [o.direction for o in self.objectives]

    def corner(self) -> dict[str, Any]:
        """A point of the box (every low end, the first choice): for checking names."""
        return {p.name: p.choices[0] if p.kind == "categorical" else p.low for p in self.search}

    def trial_study(self, params: Mapping[str, Any], name: str | None = None) -> Study:
        """The study one trial runs: ``fixed`` with the trial's parameters added."""
        from ..study.settings import nest

        s = self.study
        return Study(
            name=name or s.name,
            controller=s.controller,
            scenarios=s.scenarios,
            fixed=nest({**s.fixed, **dict(params)}),  # the study takes TOML's nesting
            seed=s.seed,
            dt=s.dt,
            margins=False,
            replicates=s.replicates,
            time_limit=s.time_limit,
            envelope=s.envelope,
            t_end=s.t_end,
            description=s.description,
        )

    def margins_needed(self) -> bool:
        """Whether any goal names a margin metric (then each trial computes the margins)."""
        goals: list[Objective | Constraint] = [*self.objectives, *self.constraints]
        return any(g.metric in MARGIN_METRICS for g in goals)


def _check_metric(kind: str, metric: Any, controller: str, produced: set[str]) -> None:
    if not isinstance(metric, str):
        raise ProblemError(f"{kind}.metric: expected a metric name, got {_short(metric)}")
    if metric in produced:
        return
    every = known_metrics("admc")
    if metric in every:
        raise ProblemError(
            f"{kind}.metric: the {controller} runs do not produce {metric!r} "
            f"(they produce: {', '.join(sorted(produced))})"
        )
    raise ProblemError(
        f"{kind}.metric: unknown metric {metric!r} (known: {', '.join(sorted(produced))})"
    )


def _path(name: str, value: Any) -> Path:
    if not isinstance(value, str | os.PathLike) or isinstance(value, bytes):
        raise InputTypeError(f"tune.{name}: expected a file path, got {type(value).__name__}")
    if not str(value) or "\x00" in str(value):
        raise ProblemError(f"tune.{name}: an empty path or one with a NUL character")
    return Path(value)
