"""Tuning: a constrained search over the study runner, margins as hard goals (docs/tuning.md).

A tuning file declares a study without a grid (controller, scenarios, seeds, ``[fixed]``), a
search box (``[search]``: float ranges, log or not, int ranges, categoricals), objectives (a
run metric aggregated over scenarios and seeds: median, mean, worst), hard constraints
(margins at both loop breaks from :func:`admc.linear.cascade_margins`, any run metric, and
always: every run ``ok``) and the search (Optuna's TPE, NSGA-II or random sampling, a seed,
an SQLite database). :func:`tune` proposes each trial deterministically (:mod:`.search`), runs
it through the study runner (:mod:`.evaluate`: the same runs, CSV, process pool and Dask as a
study) and writes it to the database; :class:`TuneResult` reads it back (:mod:`.result`).

Modules: :mod:`.spec` (the declaration), :mod:`.parse` (its TOML), :mod:`.evaluate` (a
batch of trials), :mod:`.session` (the database, the locks, the pool), :mod:`.search` (the
samplers, resume), :mod:`.result` (best, table, front, figure, sensitivity), :mod:`.replay`
(a search replayed against a stored grid, for measuring it).
"""

from .evaluate import Outcome, aggregate, score
from .parse import load_tune_spec, spec_from_dict
from .result import Best, TuneResult, load_tuning, non_dominated
from .search import tune
from .spec import Constraint, Objective, Param, TuneSpec

__all__ = [
    "Best",
    "Constraint",
    "Objective",
    "Outcome",
    "Param",
    "TuneResult",
    "TuneSpec",
    "aggregate",
    "load_tune_spec",
    "load_tuning",
    "non_dominated",
    "score",
    "spec_from_dict",
    "tune",
]
