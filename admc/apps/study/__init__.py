"""Tuning studies: a TOML declaration, validated before any run, rows that survive a crash.

A study file (``studies/*.toml``, format in docs/studies.md) names the controller, the
scenarios, fixed settings, a grid and the replicates:

.. code-block:: toml

    name = "horizon"
    controller = "dmc"            # "pid", "dmc" or "admc" (admc.sim.loops factories)
    scenarios = ["step", "noise"]
    seed = 1
    replicates = 4                # each with its own SeedSequence child
    time_limit = 60               # s per run; longer -> a "timeout" row
    [fixed]
    solver = "daqp"
    [grid]
    p = [10, 20, 40]
    c = [2, 5]

:func:`load_study` checks the file's shape, :func:`check_settings` the setting names and every
grid point's controller; :func:`run_study` writes one row per run (:mod:`.store`: append-only
CSV, fsync per row, one writer at a time by :mod:`.lock`, resumed by key after a kill) through
local processes, a Dask scheduler or any executor; :func:`load` reads one study's rows back
(one generation of its definition) and :mod:`.results` summarises and plots them.

Modules: :mod:`.spec` (declaration, identity), :mod:`.settings` (setting names, controllers),
:mod:`.schema` (the result columns), :mod:`.store` (the result file), :mod:`.lock` (one
writer), :mod:`.estimate` (run counts and times), :mod:`.runner` (runs, faults, executors),
:mod:`.results` (summaries, figures), :mod:`.cli`.
"""

from .lock import StudyBusy, StudyLock
from .results import best, heatmap, load, markdown, pareto, pareto_front, summary, write_report
from .runner import ProgressBar, StudyError, run_chunk, run_point, run_study
from .settings import build_controller, check_names, check_settings, valid_settings
from .spec import CONTROLLERS, Run, Study, load_study, study_from_dict
from .store import ResultFile, StudyFileWarning, columns

__all__ = [
    "CONTROLLERS",
    "ProgressBar",
    "ResultFile",
    "Run",
    "Study",
    "StudyBusy",
    "StudyError",
    "StudyFileWarning",
    "StudyLock",
    "best",
    "build_controller",
    "check_names",
    "check_settings",
    "columns",
    "heatmap",
    "load",
    "load_study",
    "markdown",
    "pareto",
    "pareto_front",
    "run_chunk",
    "run_point",
    "run_study",
    "study_from_dict",
    "summary",
    "valid_settings",
    "write_report",
]

#: The tuning API (:mod:`admc.apps.tune`, docs/tuning.md), importable from here too:
#: ``admc.study.tune(admc.study.load_tune_spec("studies/tune/dmc_tune.toml"))``.
_TUNE = ("TuneResult", "TuneSpec", "load_tune_spec", "load_tuning", "tune")


def __getattr__(name: str) -> object:
    if name in _TUNE:
        from .. import tune as _tune

        return getattr(_tune, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
