"""A tuning's trials as data: the best feasible setting, the table, the front, the figure, and
the sensitivity of the objective around the optimum.

:class:`TuneResult` reads the trials back from Optuna's database (one per slot, complete);
nothing here needs the spec but :meth:`TuneResult.sensitivity`, which runs new trials.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...exceptions import ProblemError
from .spec import TuneSpec

#: The study's user attribute holding the last sensitivity table (a list of records).
SENSITIVITY = "sensitivity"


@dataclass(frozen=True)
class Best:
    """The best feasible trial: its slot, parameters, objective values and constraints."""

    trial: int
    params: dict[str, Any]
    values: tuple[float, ...]
    constraints: dict[str, float]

    @property
    def value(self) -> float:
        """The (first) objective's value."""
        return self.values[0]


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Mask of the rows of ``points`` (to minimise, one column per objective) that no other row
    dominates (no worse in every column and better in one)."""
    pts = np.asarray(points, dtype=float)
    keep = np.ones(len(pts), dtype=bool)
    for i in range(len(pts)):
        no_worse = np.all(pts <= pts[i], axis=1)
        better = np.any(pts < pts[i], axis=1)
        keep[i] = not np.any(no_worse & better)
    return keep


@dataclass(frozen=True)
class TuneResult:
    """The trials of one tuning (:func:`admc.study.tune`), in slot order.

    Each trial is a mapping: ``trial`` (slot), ``params``, ``values`` (one per objective),
    ``constraints`` (name -> value, > 0 violated), ``feasible``, ``baseline`` (the shipped
    default) and ``metrics`` (the trial's margins and failed share).
    """

    name: str
    objectives: tuple[str, ...]
    directions: tuple[str, ...]
    params: tuple[str, ...]
    trials: tuple[dict[str, Any], ...]
    stored_sensitivity: tuple[dict[str, Any], ...] = ()
    spec: TuneSpec | None = field(default=None, repr=False, compare=False)

    @classmethod
    def from_storage(cls, spec: TuneSpec) -> TuneResult:
        """The trials of ``spec`` in its database."""
        return load_tuning(spec.storage, spec.study.name, spec=spec)

    # --- data -------------------------------------------------------------------------

    @property
    def n_trials(self) -> int:
        """Complete trials (one per slot)."""
        return len(self.trials)

    def _signs(self) -> np.ndarray:
        return np.array([1.0 if d == "minimize" else -1.0 for d in self.directions])

    def _costs(self, trials: Sequence[dict[str, Any]]) -> np.ndarray:
        values = np.array([t["values"] for t in trials], dtype=float).reshape(len(trials), -1)
        return values * self._signs()

    @property
    def best(self) -> Best | None:
        """The feasible trial best on the (first) objective (ties: the earliest); ``None``
        when no trial is feasible."""
        feasible = [t for t in self.trials if t["feasible"]]
        if not feasible:
            return None
        costs = self._costs(feasible)[:, 0]
        t = feasible[int(np.argmin(costs))]
        return Best(t["trial"], dict(t["params"]), tuple(t["values"]), dict(t["constraints"]))

    @property
    def baseline(self) -> dict[str, Any] | None:
        """The shipped default's trial, when it was evaluated."""
        return next((t for t in self.trials if t["baseline"]), None)

    def to_pandas(self) -> Any:
        """One row per trial: ``trial``, ``baseline``, the parameters, the objectives (by
        label), the constraint values (by name), ``feasible``, the trial's metrics."""
        import pandas as pd

        rows = []
        for t in self.trials:
            row: dict[str, Any] = {"trial": t["trial"], "baseline": t["baseline"]}
            row.update(t["params"])
            row.update(zip(self.objectives, t["values"], strict=True))
            row.update(t["constraints"])
            row["feasible"] = t["feasible"]
            row.update({f"metric:{k}": v for k, v in t["metrics"].items()})
            rows.append(row)
        return pd.DataFrame(rows)

    def front(self) -> Any:
        """The Pareto front of the feasible trials and, apart, that of the infeasible ones
        (a DataFrame as :meth:`to_pandas`, its ``feasible`` column telling which)."""
        frame = self.to_pandas()
        if frame.empty:
            return frame
        keep = np.zeros(len(frame), dtype=bool)
        costs = self._costs(self.trials)
        for flag in (True, False):
            idx = np.flatnonzero(frame["feasible"].to_numpy() == flag)
            if idx.size:
                keep[idx[non_dominated(costs[idx])]] = True
        return frame[keep].sort_values(list(self.objectives[:1])).reset_index(drop=True)

    # --- figure -----------------------------------------------------------------------

    def plot(self, ax: Any = None, x: int = 0, y: int = 1) -> dict[str, Any]:
        """Objective ``y`` against objective ``x`` (one objective: against the trial), feasible
        trials filled, infeasible as crosses, the feasible front joined, the shipped default
        and the best marked. Returns ``{"fig", "axes", "lines"}``; never shows."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6, 4.2))
        else:
            fig = ax.figure
        lines: dict[str, Any] = {}
        frame = self.to_pandas()
        multi = len(self.objectives) > 1
        xs = frame[self.objectives[x]] if multi else frame["trial"]
        ys = frame[self.objectives[y if multi else 0]]
        ok = frame["feasible"].to_numpy(dtype=bool) if len(frame) else np.zeros(0, bool)
        lines["feasible"] = ax.scatter(xs[ok], ys[ok], s=18, label="feasible")
        lines["infeasible"] = ax.scatter(
            xs[~ok], ys[~ok], s=18, marker="x", color="0.6", label="infeasible"
        )
        if multi:
            front = self.front()
            front = front[front["feasible"]].sort_values(self.objectives[x])
            (lines["front"],) = ax.step(
                front[self.objectives[x]],
                front[self.objectives[y]],
                where="post",
                color="C0",
                lw=1,
                label="feasible front",
            )
        elif ok.any():
            sign = self._signs()[0]
            run = np.where(ok, ys * sign, np.inf)
            (lines["front"],) = ax.step(
                xs,
                np.minimum.accumulate(run) * sign,
                where="post",
                color="C0",
                lw=1,
                label="best feasible so far",
            )
        base = frame[frame["baseline"]] if len(frame) else frame
        if len(base):
            bx = base[self.objectives[x]] if multi else base["trial"]
            by = base[self.objectives[y if multi else 0]]
            lines["baseline"] = ax.scatter(
                bx, by, s=120, marker="*", color="C3", zorder=5, label="shipped default"
            )
        best = self.best
        if best is not None:
            bx = best.values[x] if multi else best.trial
            by = best.values[y] if multi else best.value
            lines["best"] = ax.scatter(
                [bx], [by], s=80, facecolors="none", edgecolors="k", zorder=6, label="best feasible"
            )
        ax.set_xlabel(self.objectives[x] if multi else "trial")
        ax.set_ylabel(self.objectives[y if multi else 0])
        ax.set_title(f"tuning {self.name}: {self.n_trials} trials")
        ax.legend(fontsize=8)
        return {"fig": fig, "axes": ax, "lines": lines}

    # --- sensitivity ------------------------------------------------------------------

    def sensitivity(
        self,
        n: int = 5,
        workers: int | None = None,
        scheduler: str | None = None,
    ) -> Any:
        """One-at-a-time sensitivity of the objectives around the best feasible setting:
        each parameter over ``n`` values of its range (every choice of a categorical; the
        optimum's own value added), the others at the optimum. Runs the new points through
        the study runner (the runs' CSV caches them) and stores the table in the database.

        Returns a DataFrame: ``param``, ``value``, ``at_best``, the objectives, ``feasible``.
        """
        import pandas as pd

        from .session import open_study, session

        if self.spec is None:
            raise ProblemError("sensitivity: needs the tuning's spec (admc.study.tune's result)")
        if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 50:
            raise ProblemError(f"n: must be an integer in 2..50, got {n!r}")
        best = self.best
        if best is None:
            raise ProblemError("sensitivity: no feasible trial to look around")
        points: list[tuple[str, Any, dict[str, Any]]] = []
        for p in self.spec.search:
            values = p.grid(n)
            if not any(
                type(v) is type(best.params[p.name]) and v == best.params[p.name] for v in values
            ):
                values = (
                    sorted([*values, best.params[p.name]]) if p.kind != "categorical" else values
                )
            for v in values:
                points.append((p.name, v, {**best.params, p.name: v}))
        with session(self.spec, workers, scheduler) as (_, run):
            outcomes = run([pt for _, _, pt in points])
        rows = []
        for (name, v, _), out in zip(points, outcomes, strict=True):
            row: dict[str, Any] = {"param": name, "value": v, "at_best": v == best.params[name]}
            row.update(zip(self.objectives, out.values, strict=True))
            row["feasible"] = out.feasible
            rows.append(row)
        study = open_study(self.spec)
        study.set_user_attr(SENSITIVITY, [_plain(r) for r in rows])
        return pd.DataFrame(rows)


def _plain(row: dict[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in row.items():
        if isinstance(v, float) and not math.isfinite(v):
            v = repr(v)
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def _float(v: Any) -> float:
    return float(v)  # inf and nan were stored as their repr


def load_tuning(
    path: str | os.PathLike[str], name: str | None = None, *, spec: TuneSpec | None = None
) -> TuneResult:
    """The trials of a tuning database (``name``: its study; default the only one).

    Raises
    ------
    ProblemError
        Not a file, not an Optuna database, or no / several studies and no ``name``.
    """
    import optuna
    from optuna.trial import TrialState

    from ..study.paths import check_file_path
    from .session import BASELINE, METRICS_ATTR, SLOT

    p = check_file_path(Path(path), "tuning", reading=True)
    if not p.exists():
        raise ProblemError(f"tuning: {p} does not exist (run admc tune first)")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    url = f"sqlite:///{os.path.abspath(p)}"
    try:
        summaries = optuna.get_all_study_summaries(storage=url)
    except Exception as err:  # not SQLite, not Optuna's schema
        raise ProblemError(
            f"tuning: {p} is not an Optuna database ({type(err).__name__})"
        ) from None
    names = [s.study_name for s in summaries]
    if name is None:
        if len(names) != 1:
            raise ProblemError(f"tuning: {p} holds {len(names)} studies {names}; name one")
        name = names[0]
    elif name not in names:
        raise ProblemError(f"tuning: {p} holds no study {name!r} (it holds {names})")
    study = optuna.load_study(study_name=name, storage=url)
    trials: dict[int, dict[str, Any]] = {}
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        slot = t.user_attrs.get(SLOT)
        if slot is None or int(slot) in trials:
            continue
        cons = dict(t.constraints)
        trials[int(slot)] = {
            "trial": int(slot),
            "params": dict(t.params),
            "values": tuple(float(v) for v in t.values),
            "constraints": cons,
            "feasible": all(v <= 0 for v in cons.values()),
            "baseline": bool(t.user_attrs.get(BASELINE, False)),
            "metrics": {k: _float(v) for k, v in t.user_attrs.get(METRICS_ATTR, {}).items()},
        }
    attrs = study.user_attrs
    objectives = tuple(
        attrs.get("objectives", [f"objective_{i}" for i in range(len(study.directions))])
    )
    return TuneResult(
        name=name,
        objectives=objectives,
        directions=tuple(d.name.lower() for d in study.directions),
        params=tuple(attrs.get("params", [])),
        trials=tuple(trials[k] for k in sorted(trials)),
        stored_sensitivity=tuple(attrs.get(SENSITIVITY, [])),
        spec=spec,
    )
