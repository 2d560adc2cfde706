"""The search: Optuna's samplers over the study runner, resumable after kill -9.

Each trial has a *slot* ``k`` (0 .. n_trials - 1; slot 0 is the shipped default when the spec
has a baseline). Slots go in batches of ``batch``; every slot of batch ``b`` is proposed from
the same history (the trials of the batches before it, in slot order) by a sampler seeded
with ``SeedSequence([sampler_seed, k])``, on an in-memory Optuna study rebuilt from that
history. Trial ``k``'s parameters therefore depend on the spec and on the trials before its
batch only, not on whether the process restarted, on the order the runs finished or on the
number of workers. A trial is written to the SQLite database
(``optuna.storages.RDBStorage``) once, complete, with its objective values, its named
constraint values (Optuna's: > 0 violated), its slot and what the sampler recorded
(``study.add_trial``: one transaction), so a kill leaves no half-written trial: on resume the
slots in the database are kept, the others are proposed again — the same parameters — and
re-evaluated from the runs already in the CSV. A ``RUNNING`` trial some other writer left in
the database is marked failed and its slot done again. One process tunes one database at a
time (the study runner's lock on ``<storage>.lock``).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import ExitStack, contextmanager
from typing import Any

import numpy as np

from ...exceptions import ProblemError
from .evaluate import Outcome, evaluate
from .spec import TuneSpec

#: User attributes of a trial in the database.
SLOT, BASELINE, SAMPLER_ATTRS, METRICS_ATTR = "slot", "baseline", "sampler_attrs", "metrics"
#: The study's user attribute holding the spec's fingerprint.
FINGERPRINT = "admc_spec"

Progress = Callable[[int, int, int], None]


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


def slot_seed(spec: TuneSpec, slot: int) -> int:
    """The sampler's seed for one slot: ``SeedSequence([sampler_seed, slot])``'s first word."""
    return int(np.random.SeedSequence([spec.sampler_seed, slot]).generate_state(1)[0])


def make_sampler(spec: TuneSpec, seed: int) -> Any:
    """Optuna's sampler of the spec, seeded."""
    import optuna

    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed, n_startup_trials=spec.n_startup)
    if spec.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, population_size=spec.population)
    return optuna.samplers.RandomSampler(seed=seed)


def propose(spec: TuneSpec, history: list[Any], slot: int) -> tuple[dict[str, Any], dict]:
    """Slot ``slot``'s parameters from ``history`` (frozen trials, slot order) and what the
    sampler recorded on the trial (e.g. NSGA-II's generation)."""
    import optuna

    if slot == 0 and spec.baseline is not None:
        return dict(spec.baseline), {}
    mem = optuna.create_study(
        directions=spec.directions,  # type: ignore[arg-type]
        sampler=make_sampler(spec, slot_seed(spec, slot)),
    )
    mem.add_trials(history)
    trial = mem.ask({p.name: p.distribution() for p in spec.search})
    attrs = dict(mem.get_trials(deepcopy=False)[-1].system_attrs)
    return dict(trial.params), attrs


def _frozen(spec: TuneSpec, slot: int, params: dict, attrs: dict, out: Outcome) -> Any:
    import optuna

    return optuna.trial.create_trial(
        values=list(out.values),
        params=params,
        distributions={p.name: p.distribution() for p in spec.search},
        user_attrs={
            SLOT: slot,
            BASELINE: slot == 0 and spec.baseline is not None,
            METRICS_ATTR: {k: _jsonable(v) for k, v in out.metrics.items()},
            SAMPLER_ATTRS: attrs,
        },
        system_attrs=attrs,
        constraints=dict(out.constraints),
    )


def _jsonable(v: float) -> float | str:
    return v if np.isfinite(v) else repr(float(v))


def storage_url(spec: TuneSpec) -> str:
    """``sqlite:///<absolute path>`` of the spec's database."""
    return f"sqlite:///{os.path.abspath(spec.storage)}"


def open_study(spec: TuneSpec, create: bool = True) -> Any:
    """The spec's Optuna study in its database (created if ``create``); a database holding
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


def _done_trials(study: Any) -> dict[int, Any]:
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

        def dispatch(todo: list, write: Callable[[dict[str, Any]], None]) -> None:
            _dispatch(todo, write, 1 if pool is None else n, scheduler, pool, chunk)

        def run(batch: list[dict[str, Any]]) -> list[Outcome]:
            return evaluate(spec, batch, store, known, dispatch)

        yield study, run


def tune(
    spec: TuneSpec,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    *,
    executor: Executor | None = None,
    chunk: int = 1,
) -> Any:
    """Search ``spec``'s box for the best feasible setting; resume what its database holds.

    Parameters
    ----------
    spec
        A validated :class:`~admc.apps.tune.spec.TuneSpec` (:func:`load_tune_spec`).
    workers, scheduler, executor, chunk
        Where the runs go, as for :func:`admc.study.run_study`: local processes (default one
        per core; 1 runs here), a Dask scheduler's address, or any executor.
    progress
        ``progress(done, feasible, total)`` after each trial.

    Returns
    -------
    TuneResult
        The trials in the database (:class:`~admc.apps.tune.result.TuneResult`).
    """
    from .result import TuneResult

    if not isinstance(spec, TuneSpec):
        raise ProblemError(f"spec: expected a TuneSpec (load_tune_spec), got {type(spec).__name__}")
    with session(spec, workers, scheduler, executor=executor, chunk=chunk) as (study, run):
        done = _done_trials(study)
        feasible = sum(_is_feasible(t) for k, t in done.items() if k < spec.n_trials)
        if progress is not None:
            progress(len([s for s in done if s < spec.n_trials]), feasible, spec.n_trials)
        for start in range(0, spec.n_trials, spec.batch):
            slots = [
                k for k in range(start, min(start + spec.batch, spec.n_trials)) if k not in done
            ]
            if not slots:
                continue
            done = _done_trials(study)  # the history as the database holds it (a resume's too)
            history = [done[k] for k in sorted(done) if k < start]
            proposals = [propose(spec, history, k) for k in slots]
            outcomes = run([p for p, _ in proposals])
            for k, (params, attrs), out in zip(slots, proposals, outcomes, strict=True):
                frozen = _frozen(spec, k, params, attrs, out)
                study.add_trial(frozen)
                done[k] = frozen
                feasible += out.feasible
                if progress is not None:
                    progress(len([s for s in done if s < spec.n_trials]), feasible, spec.n_trials)
    return TuneResult.from_storage(spec)


def _is_feasible(trial: Any) -> bool:
    return all(v <= 0 for v in trial.constraints.values())


def slot_params(result: Any) -> Mapping[int, dict[str, Any]]:
    """Slot -> parameters of a result's trials (for comparing two searches)."""
    return {int(r["trial"]): dict(r["params"]) for r in result.trials}
