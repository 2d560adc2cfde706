"""The report's tuning section (``admc report --tuning DB``, docs/tuning.md): for each tuning
database the best feasible setting against the shipped default, the feasible Pareto front,
the trials' figure and, when ``admc tune --sensitivity`` stored one, the sensitivity table."""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ...exceptions import InputTypeError, ProblemError
from .common import Build
from .html import table


def load(tunings: Sequence[str | Path]) -> list[tuple[Path, Any]]:
    """Each database read, before any work: a bad one is a :class:`ProblemError` naming it."""
    import os

    from ..tune import load_tuning

    if isinstance(tunings, str | os.PathLike) or not isinstance(tunings, Sequence):
        raise InputTypeError(
            f"tunings: expected a list of database paths, got {type(tunings).__name__}"
        )
    out = []
    for path in tunings:
        try:
            out.append((Path(path), load_tuning(path)))
        except ProblemError as err:
            raise ProblemError(f"tuning: {path}: {err}") from err
    return out


def _row(result: Any, trial: dict[str, Any], what: str) -> dict[str, Any]:
    return {
        "what": what,
        "trial": trial["trial"],
        **trial["params"],
        **dict(zip(result.objectives, trial["values"], strict=True)),
        "feasible": trial["feasible"],
    }


def write(b: Build, loaded: list[tuple[Path, Any]]) -> list[dict[str, Any]]:
    """Each tuning's figure (``fig/tuning_<name>.png``) and tables; what the page shows."""
    import matplotlib.pyplot as plt

    from .figures import save

    parts = []
    for i, (path, result) in enumerate(loaded, start=1):
        name = path.stem
        rows = []
        if result.baseline is not None:
            rows.append(_row(result, result.baseline, "shipped default"))
        best = result.best
        if best is not None:
            trial = next(t for t in result.trials if t["trial"] == best.trial)
            rows.append(_row(result, trial, "best feasible"))
        front = result.front()
        front_rows = front[front["feasible"]].to_dict(orient="records") if len(front) else []
        handle = result.plot()
        fig_path = save(handle["fig"], b.root / "fig" / f"tuning_{name}.png")
        plt.close(handle["fig"])
        b.figs[f"tuning_{name}"] = f"fig/{fig_path.name}"
        parts.append(
            {
                "name": name,
                "trials": result.n_trials,
                "feasible": sum(t["feasible"] for t in result.trials),
                "objectives": list(result.objectives),
                "params": list(result.params),
                "rows": rows,
                "front": front_rows,
                "sensitivity": list(result.stored_sensitivity),
                "figure": f"fig/{fig_path.name}",
            }
        )
        b.tick("tuning", i, len(loaded))
    b.metrics["tuning"] = [{k: p[k] for k in ("name", "trials", "feasible", "rows")} for p in parts]
    return parts


def section(parts: list[dict[str, Any]]) -> list[str]:
    """The section's HTML (none without tunings)."""
    out: list[str] = []
    if not parts:
        return out
    out.append("<h2 id='tuning'>Tuning (admc tune, docs/tuning.md)</h2>")
    for p in parts:
        cols = ["what", "trial", *p["params"], *p["objectives"], "feasible"]
        out.append(
            f"<h3>{html.escape(p['name'])}: {p['trials']} trials, {p['feasible']} feasible</h3>"
        )
        if p["rows"]:
            out.append(table(p["rows"], cols))
        else:
            out.append("<p>No trial is feasible and there is no shipped default.</p>")
        if len(p["objectives"]) > 1 and p["front"]:
            out.append("<p>The feasible Pareto front:</p>")
            out.append(table(p["front"], ["trial", *p["params"], *p["objectives"]]))
        out.append(f"<p><img src='{html.escape(p['figure'])}' alt='tuning {p['name']}'></p>")
        if p["sensitivity"]:
            out.append("<p>One at a time around the best (the others at the optimum):</p>")
            sens_cols = ["param", "value", "at_best", *p["objectives"], "feasible"]
            out.append(table(p["sensitivity"], sens_cols))
    return out
