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

from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any

import numpy as np

from ...exceptions import ProblemError
from .evaluate import Outcome
from .session import BASELINE, METRICS_ATTR, SAMPLER_ATTRS, SLOT, done_trials, session
from .spec import TuneSpec

Progress = Callable[[int, int, int], None]


def slot_seed(spec: TuneSpec, slot: int) -> int:
    """The sampler's seed for one slot: ``SeedSequence([sampler_seed, slot])``'s first word."""
    return int(np.random.SeedSequence([spec.sampler_seed, slot]).generate_state(1)[0])


def make_sampler(spec: TuneSpec, seed: int) -> Any:
    """Optuna's sampler of the spec, seeded."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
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
        done = done_trials(study)
        feasible = sum(_is_feasible(t) for k, t in done.items() if k < spec.n_trials)
        if progress is not None:
            progress(len([s for s in done if s < spec.n_trials]), feasible, spec.n_trials)
        for start in range(0, spec.n_trials, spec.batch):
            slots = [
                k for k in range(start, min(start + spec.batch, spec.n_trials)) if k not in done
            ]
            if not slots:
                continue
            done = done_trials(study)  # the history as the database holds it (a resume's too)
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
