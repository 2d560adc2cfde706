"""The tuning's database and the evaluator a tuning or a sensitivity run holds open.

:func:`open_study` opens (or creates) the spec's Optuna study in its SQLite database and
checks it holds this spec's trials (a fingerprint of the box, goals, study and sampler);
:func:`session` holds the database's and the runs' CSV's locks and one local process pool
while batches of trials are evaluated (:func:`admc.apps.tune.evaluate.evaluate`).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from typing import Any

from ...exceptions import ProblemError
from .evaluate import Outcome, evaluate
from .spec import TuneSpec

#: User attributes of a trial in the database.
SLOT, BASELINE, SAMPLER_ATTRS, METRICS_ATTR = "slot", "baseline", "sampler_attrs", "metrics"
#: The study's user attribute holding the spec's fingerprint.
FINGERPRINT = "admc_spec"


def fingerprint(spec: TuneSpec) -> str:
    """What fixes every trial's parameters and values: the study's definition, the box, the
    goals and the search settings (not ``n_trials``: a longer search resumes a shorter one)."""
    ident = {
        "definition": spec.study.definition,
        "scenarios": list(spec.study.scenarios),
        "replicates": spec.study.replicates,
        "search": [repr(p) for p in spec.search],
        "objectives": [repr(o) for o in spec.objectives],
        "constraints": [repr(c) for c in spec.constraints],
        "baseline": repr(sorted((spec.baseline or {}).items())),
        "sampler": [spec.sampler, spec.sampler_seed, spec.batch, spec.n_startup, spec.population],
    }
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:16]


def storage_url(spec: TuneSpec) -> str:
    """``sqlite:///<absolute path>`` of the spec's database."""
    return f"sqlite:///{os.path.abspath(spec.storage)}"


def open_study(spec: TuneSpec) -> Any:
    """The spec's Optuna study in its database (created if new); a database holding
    another spec's trials under this name is a :class:`ProblemError`."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    spec.storage.parent.mkdir(parents=True, exist_ok=True)
    storage = optuna.storages.RDBStorage(storage_url(spec))
    study = optuna.create_study(
        storage=storage,
        study_name=spec.study.name,
        directions=spec.directions,  # type: ignore[arg-type]
        load_if_exists=True,
    )
    if [d.name.lower() for d in study.directions] != spec.directions:
        raise ProblemError(
            f"storage: {spec.storage} holds study {spec.study.name} with other directions"
        )
    for key, value in (
        ("objectives", [o.label for o in spec.objectives]),
        ("params", [p.name for p in spec.search]),
        ("controller", spec.study.controller),
    ):
        if key not in study.user_attrs:
            study.set_user_attr(key, value)
    mark = study.user_attrs.get(FINGERPRINT)
    if mark is None:
        study.set_user_attr(FINGERPRINT, fingerprint(spec))
    elif mark != fingerprint(spec):
        raise ProblemError(
            f"storage: {spec.storage} holds trials of another definition of "
            f"{spec.study.name} (box, goals, study or sampler changed): give another "
            "tune.storage or move that file away"
        )
    return study


def done_trials(study: Any) -> dict[int, Any]:
    """Slot -> the complete trial of that slot; a ``RUNNING`` trial (another writer's
    leftover: this process holds the database's lock) is marked failed."""
    import optuna

    done: dict[int, Any] = {}
    for t in study.get_trials(deepcopy=False):
        if t.state == optuna.trial.TrialState.RUNNING:
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)  # another writer's leftover
        elif t.state == optuna.trial.TrialState.COMPLETE and SLOT in t.user_attrs:
            done.setdefault(int(t.user_attrs[SLOT]), t)
    return done


def _known_rows(path: Any) -> dict[str, dict[str, Any]]:
    from ..study.results import load

    if not path.exists() or path.stat().st_size == 0:
        return {}
    frame = load(path, all_studies=True, all_generations=True, notify=lambda _: None)
    return {str(r["key"]): r for r in frame.to_dict("records")}


@contextmanager
def session(
    spec: TuneSpec,
    workers: int | None = None,
    scheduler: str | None = None,
    *,
    executor: Executor | None = None,
    chunk: int = 1,
) -> Iterator[tuple[Any, Callable[[list[dict[str, Any]]], list[Outcome]]]]:
    """The database's study and an evaluator of batches of parameters, holding the locks
    of the database and the runs' CSV and (locally) one process pool throughout."""
    from ..study.lock import StudyLock
    from ..study.runner import _dispatch, _pool_context, _worker_init
    from ..study.settings import check_settings
    from ..study.store import ResultFile, columns

    check_settings(spec.trial_study(spec.baseline or spec.corner()))
    header = columns(spec.trial_study(spec.corner()))
    with ExitStack() as stack:
        stack.enter_context(StudyLock(spec.storage))
        study = open_study(spec)
        store = stack.enter_context(ResultFile(spec.runs, header))
        known = _known_rows(spec.runs)
        n = workers or os.cpu_count() or 1
        pool = executor
        if pool is None and scheduler is None and n > 1:
            pool = stack.enter_context(
                ProcessPoolExecutor(
                    max_workers=n,
                    mp_context=_pool_context(),
                    initializer=_worker_init,
                    initargs=(os.getpid(),),
                )
            )

        def dispatch(todo: list, write: Callable[[list[dict[str, Any]]], None]) -> None:
            _dispatch(todo, write, 1 if pool is None else n, scheduler, pool, chunk)

        def run(batch: list[dict[str, Any]]) -> list[Outcome]:
            return evaluate(spec, batch, store, known, dispatch)

        yield study, run
