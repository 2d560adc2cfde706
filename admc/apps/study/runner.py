"""Running a study: one row per run, faults as rows, any executor, resumable after kill -9.

:func:`run_point` never raises: a run that raises, leaves the altitude envelope or passes its
time limit returns a row with status ``error``, ``diverged`` or ``timeout`` and the error text.
:func:`run_study` validates the whole study first (:func:`admc.study.settings.check_settings`),
skips the runs whose key is in the result file, and writes each row as it arrives.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..._validate import boolean, describe, instance, integer, optional
from ...exceptions import AdmcError, InputTypeError, ProblemError
from ..interrupt import deferred_sigint, ignore_sigint
from .schema import ADAPTIVE, MARGINS, METRICS
from .settings import build_controller, check_settings
from .spec import Run, Study
from .store import ResultFile, StudyFileWarning, check_file_path, columns


class StudyError(AdmcError, RuntimeError):
    """The runner cannot go on (a worker process died); the rows written so far are kept."""


class _Diverged(Exception):
    pass


class _Timeout(Exception):
    pass


class _Guard:
    """The controller, seen by :func:`admc.simulate` through a check of each measurement.

    A measured altitude that is not finite or beyond ``envelope`` ends the run as diverged;
    past ``deadline`` (``time.perf_counter``) it ends as a timeout. The check raises out of
    the loop on purpose: this is the study harness stopping a run, not the controller failing.
    Everything else is the controller's own (``p``, ``record_applied``, ``trace_fields``...).
    """

    def __init__(self, inner: Any, envelope: float, deadline: float) -> None:
        self._inner = inner
        self._envelope = envelope
        self._deadline = deadline
        self._k = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def step(self, y: float, setpoint: Any) -> float:
        self._k += 1
        if not abs(y) <= self._envelope:  # also catches nan
            raise _Diverged(f"altitude {y:.4g} m outside ±{self._envelope:g} m at sample {self._k}")
        if self._k % 16 == 0 and time.perf_counter() > self._deadline:
            raise _Timeout(f"time_limit passed at sample {self._k}")
        return float(self._inner.step(y, setpoint))


_MARGINS_CACHE: dict[tuple[Any, ...], dict[str, float]] = {}
#: The controllers ``engine = "c"`` runs compile, per settings in this process (at most
#: :data:`_UNSTEPPED_MAX`): ``simulate(engine="c")`` flies a fresh C copy of the configuration
#: and never steps the Python object, so the replicates and scenarios of a grid point share it
#: (building ``dmc_loop`` is most of a short C run: ~40 ms against ~5 ms for 800 samples).
_UNSTEPPED: dict[tuple[Any, ...], Any] = {}
_UNSTEPPED_MAX = 16


def _unstepped(controller: str, settings: dict[str, Any], dt: float, key: tuple[Any, ...]) -> Any:
    """:func:`build_controller` for a run that only compiles it, cached per ``key``."""
    if key not in _UNSTEPPED:
        if len(_UNSTEPPED) >= _UNSTEPPED_MAX:
            _UNSTEPPED.pop(next(iter(_UNSTEPPED)))
        _UNSTEPPED[key] = build_controller(controller, settings, dt)
    return _UNSTEPPED[key]


def _margins_of(ctl: Any, cache_key: tuple[Any, ...]) -> dict[str, float]:
    """The cascade's margins, cached per settings in this process (every scenario and
    replicate of a grid point has the same controller)."""
    if cache_key not in _MARGINS_CACHE:
        from ...models.linear import cascade_margins

        m = cascade_margins(ctl, n_freq=200)
        _MARGINS_CACHE[cache_key] = {
            "outer_gm_db": m.outer.gain_margin_db,
            "outer_pm_deg": m.outer.phase_margin,
            "sensor_pm_deg": m.sensor.phase_margin,
            "spectral_radius": m.spectral_radius,
        }
    return _MARGINS_CACHE[cache_key]


def _limit_and_oscillation(tr: Any, scenario: Any) -> dict[str, float]:
    """The adaptive benchmark's two verdicts (:func:`admc.metrics.limit_share` from 2 s after
    the scenario's onset, thrust on 0 or T_max; :func:`admc.metrics.oscillating` with the
    scenario's sensor noise), so a tuning can constrain them."""
    from ...models.quadrotor import QuadrotorParams
    from ...sim import metrics

    onset = scenario.onset or 0.0
    t_max = QuadrotorParams().max_thrust
    return {
        "limit_share": metrics.limit_share(tr.t, tr.thrust, 0.0, t_max, onset + 2.0),
        "oscillating": metrics.oscillating(tr.t, tr.altitude, tr.setpoint, scenario.noise_std),
    }


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}"[:500] if text else type(err).__name__


def run_point(run: Run) -> dict[str, Any]:
    """One closed-loop run; returns the row as plain data (picklable). Never raises.

    The measurement noise and gusts come from ``simulate(seed=run.run_seed)``; an ``admc``
    controller of variant ``rls``/``paper`` gets ``dither_seed=run.dither_seed`` unless the
    study sets it.
    """
    from ...models.quadrotor import Quadrotor
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    start = time.perf_counter()
    row: dict[str, Any] = {**run.identity(), **dict.fromkeys(METRICS, math.nan)}
    if run.margins:
        row.update(dict.fromkeys(MARGINS, math.nan))
    if run.controller == "admc":
        row.update(dict.fromkeys(ADAPTIVE, math.nan))
    limit = run.time_limit if run.time_limit is not None else math.inf
    status, error = "ok", ""
    try:
        settings = dict(run.settings)
        if run.controller == "admc" and settings.get("variant", "physical") in ("rls", "paper"):
            settings.setdefault("dither_seed", run.dither_seed)
        # engine = "c" on a DMC cascade or the default (physical) ADMC: the whole run in
        # generated C (simulate's engine; the envelope and time limit then checked on the
        # trace, not per sample); for the other ADMC variants it stays the DMC's own option,
        # its step in C
        whole = run.controller == "dmc" or (
            run.controller == "admc" and settings.get("variant", "physical") == "physical"
        )
        wanted = settings.pop("engine", "python") if whole else "python"
        engine: Literal["python", "c"] = "c" if wanted == "c" else "python"  # checked before
        if engine == "c":  # compiled, never stepped: one per settings
            key = (run.controller, run.dt, run.settings)
            ctl = _unstepped(run.controller, settings, run.dt, key)
        else:
            ctl = build_controller(run.controller, settings, run.dt)
        scenario = SCENARIOS[run.scenario]
        flown = ctl if engine == "c" else _Guard(ctl, run.envelope, start + limit)
        tr = simulate(
            Quadrotor(),
            flown,
            scenario,
            dt=run.dt,
            t_end=run.t_end,
            seed=run.run_seed,
            engine=engine,
        )
        t_dist = scenario.t_dist if scenario.disturbance else None
        metrics = tr.metrics(t_dist=t_dist)
        metrics["max_abs_altitude"] = float(np.max(np.abs(tr.altitude)))
        metrics.update(_limit_and_oscillation(tr, scenario))
        row.update({k: float(v) for k, v in metrics.items() if k in METRICS})
        if not math.isfinite(metrics["iae"]) or metrics["max_abs_altitude"] > run.envelope:
            status, error = "diverged", "altitude left the envelope or is not finite"
        if run.margins and run.controller != "pid":
            row.update(_margins_of(ctl, (run.controller, run.dt, run.settings)))
        if run.controller == "admc" and "mode" in tr.extra:
            mode = np.asarray(tr.extra["mode"]).astype(str)
            row["mode_switches"] = float(np.count_nonzero(mode[1:] != mode[:-1]))
            row["disturbance_share"] = float(np.mean(mode == "disturbance"))
        if time.perf_counter() - start > limit:
            status, error = "timeout", f"took more than time_limit = {limit:g} s"
    except _Diverged as err:
        status, error = "diverged", str(err)
    except _Timeout as err:
        status, error = "timeout", f"{err} (time_limit = {limit:g} s)"
    except Exception as err:  # a fault of this run becomes its row; the study goes on
        status, error = "error", _one_line(err)
    row["status"], row["error"] = status, error
    row["wall_time_s"] = time.perf_counter() - start
    return row


def run_chunk(runs: list[Run]) -> list[dict[str, Any]]:
    """:func:`run_point` over several runs (one task, less per-task overhead)."""
    return [run_point(r) for r in runs]


# --- local worker processes ----------------------------------------------------------------


def _watch_parent(parent: int, period: float = 0.2) -> None:
    while True:
        if os.getppid() != parent:  # the runner is gone (kill -9): do not outlive it
            os._exit(1)
        time.sleep(period)


def _worker_init(parent: int) -> None:
    """Pool initializer: ignore Ctrl-C (the runner stops the pool), exit when the runner
    dies (a watcher thread on ``os.getppid()``: a pool's workers otherwise outlive a kill -9
    of their parent, PITFALLS), and import the simulation stack once."""
    ignore_sigint()
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    from ...sim import loops, simulate  # noqa: F401


def _pool_context() -> Any:
    """``fork`` where there is one: the workers are then the runner's own children, which is
    what the parent watcher checks (under ``forkserver``, Python 3.14's default on Linux, their
    parent would be the fork server). Elsewhere the default (``spawn``: children too)."""
    import multiprocessing

    if "fork" in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("fork")
    return multiprocessing.get_context()


# --- the runner ---------------------------------------------------------------------------


Progress = Callable[[int, int, int], None]


def _chunks(todo: list[Run], size: int) -> Iterator[list[Run]]:
    for i in range(0, len(todo), size):
        yield todo[i : i + size]


def run_study(
    study: Study,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    *,
    executor: Executor | None = None,
    chunk: int = 1,
    retry_failed: bool = False,
    wait: bool = False,
    notify: Callable[[str], None] | None = None,
) -> Any:
    """Run every run of ``study`` not yet in ``out``, appending one row per run.

    Parameters
    ----------
    study
        Validated first (:func:`~admc.study.settings.check_settings`): a bad point stops the study
        before its first run.
    out
        The result file (CSV, :mod:`admc.study.store`); created, or resumed: a run whose key is
        in it is skipped, a partial last line is cut off and its run done again.
    workers
        Local processes (default: one per core); 1 runs in this process.
    scheduler
        Address of a Dask scheduler (``tcp://host:8786``): the runs go to that cluster
        (``pip install "admc[cluster]"``; the workers need admc too). Each run is submitted
        with ``pure=False`` (Dask's default ``pure=True`` merges identical-looking calls).
    progress
        ``progress(done, failed, total)`` after each row (runs of this call only).
    executor
        Any :class:`concurrent.futures.Executor` instead (its workers need admc).
    chunk
        Runs per submitted task (local pool, executor and Dask), their rows written with one
        fsync; 1 keeps the least work in flight. A cheap sweep on a cluster needs tens to
        hundreds: one task and one fsync a row cap the client at ~56 rows/s here
        (docs/studies.md, "A 1e5-run sweep through Dask").
    retry_failed
        Run again the keys whose row is not ``ok`` (the new row is appended; :func:`load`
        keeps the last row of a key).
    wait
        If another process is writing ``out`` (it holds the file's lock, :mod:`.lock`): False
        raises :class:`~admc.apps.study.lock.StudyBusy` at once, naming it (pid, host, since);
        True waits for it to finish, then runs what it left.
    notify
        Told what the runner changed or waits for, one line each (a cut incomplete last line,
        the holder waited for); default: :class:`~admc.apps.study.store.StudyFileWarning`.

    Raises
    ------
    ProblemError
        A bad argument or study (before anything is written), a result file of other
        columns or with lines this writer did not write (their numbers; nothing changed).
    StudyBusy
        Another process writes ``out`` and ``wait`` is False.

    Returns
    -------
    pandas.DataFrame
        The rows of this study (its current keys) in ``out``.
    """
    from .results import load

    instance("study", study, Study, "a Study (admc.study.load_study)")
    out = check_file_path(_path("out", out))
    workers = optional(integer, "workers", workers, low=1)
    chunk = integer("chunk", chunk, low=1)
    retry_failed = boolean("retry_failed", retry_failed)
    wait = boolean("wait", wait)
    tell = notify if notify is not None else _warn
    check_settings(study)
    runs = study.runs()
    with ResultFile(
        out, columns(study), wait=wait, on_wait=lambda h: tell(_waiting(out, h))
    ) as store:
        for note in store.notes:
            tell(note)
        skip = {k for k, s in store.statuses.items() if s == "ok" or not retry_failed}
        todo = [r for r in runs if r.key not in skip]
        done = failed = 0

        def write(rows: list[dict[str, Any]]) -> None:
            nonlocal done, failed
            with deferred_sigint():  # a Ctrl-C waits for the whole lines
                store.append_many(rows)
            for row in rows:
                done += 1
                failed += row["status"] != "ok"
                if progress is not None:
                    progress(done, failed, len(todo))

        if progress is not None:
            progress(0, 0, len(todo))
        _dispatch(todo, write, workers, scheduler, executor, chunk)
    return load(out, keys={r.key for r in runs}, notify=tell)


def _path(name: str, value: Any) -> Path:
    if not isinstance(value, str | os.PathLike) or isinstance(value, bytes):
        raise InputTypeError(
            f"{name}: expected a file path (str or os.PathLike), got {describe(value)}"
        )
    if not str(value):
        raise ProblemError(f"{name}: an empty path")
    if "\x00" in str(value):
        raise ProblemError(f"{name}: a path with a NUL character")
    return Path(value)


def _warn(text: str) -> None:
    warnings.warn(text, StudyFileWarning, stacklevel=3)


def _waiting(out: Path, holder: str) -> str:
    return f"{out} is being written by {holder}: waiting for it (--wait)"


def _dispatch(
    todo: list[Run],
    write: Callable[[list[dict[str, Any]]], None],
    workers: int | None,
    scheduler: str | None,
    executor: Executor | None,
    chunk: int,
) -> None:
    """Run ``todo`` on the executor, the Dask scheduler, this process or a local pool (in
    that order of precedence, as :func:`run_study` documents), ``write`` -ing each row."""
    n = workers or os.cpu_count() or 1
    if executor is not None:
        _drain(executor, todo, chunk, write)
    elif scheduler is not None:
        _dask(scheduler, todo, chunk, write)
    elif n == 1 or len(todo) <= 1:
        for r in todo:
            write([run_point(r)])
    else:
        _local_pool(todo, n, chunk, write)


def _local_pool(
    todo: list[Run], n: int, chunk: int, write: Callable[[list[dict[str, Any]]], None]
) -> None:
    """``todo`` on a pool of at most ``n`` local worker processes (:func:`_worker_init`)."""
    pool = ProcessPoolExecutor(
        max_workers=min(n, len(todo)),
        mp_context=_pool_context(),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    try:
        _drain(pool, todo, chunk, write)
    except BaseException:  # Ctrl-C or a dead worker: drop the queue, keep the rows
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _drain(
    executor: Executor, todo: list[Run], chunk: int, write: Callable[[list[dict[str, Any]]], None]
) -> None:
    from concurrent.futures.process import BrokenProcessPool

    futures: list[Future[list[dict[str, Any]]]] = [
        executor.submit(run_chunk, part) for part in _chunks(todo, chunk)
    ]
    for fut in as_completed(futures):
        try:
            rows = fut.result()
        except BrokenProcessPool as err:
            raise StudyError(
                f"a worker process died ({err}); the rows written are kept: run again to resume"
            ) from err
        write(rows)


def _dask(
    scheduler: str, todo: list[Run], chunk: int, write: Callable[[list[dict[str, Any]]], None]
) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as err:
        raise ProblemError(
            'scheduler: needs dask.distributed (pip install "admc[cluster]")'
        ) from err
    if not todo:
        return
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError, ValueError) as err:
        raise ProblemError(f"scheduler: cannot connect to {scheduler}: {err}") from err
    with client:
        futures = [client.submit(run_chunk, part, pure=False) for part in _chunks(todo, chunk)]
        for fut in dask_completed(futures):
            write(fut.result())


def summarize_statuses(statuses: Iterable[str]) -> dict[str, int]:
    """Count rows by status, every status named (0 when absent)."""
    from .schema import STATUSES

    counts = dict.fromkeys(STATUSES, 0)
    for s in statuses:
        counts[s] = counts.get(s, 0) + 1
    return counts


def print_progress_line(done: int, failed: int, total: int, started: float) -> str:
    """``rows 40/144 (failed 2, left 104, ETA 12 s)``."""
    left = total - done
    rate = done / max(time.monotonic() - started, 1e-9)
    eta = f"{left / rate:.0f} s" if done and rate > 0 else "?"
    return f"rows {done}/{total} (failed {failed}, left {left}, ETA {eta})"


class ProgressBar:
    """Progress on stderr: a tqdm bar on a terminal, else a plain line every ``every`` rows
    (and the last)."""

    def __init__(self, every: int = 10, stream: Any = None) -> None:
        self.stream = stream or sys.stderr
        self.every = max(1, every)
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.bar: Any = None
        self.started = time.monotonic()

    def __call__(self, done: int, failed: int, total: int) -> None:
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=total, file=self.stream, unit="run", desc="rows")
            self.bar.n = done
            self.bar.set_postfix(failed=failed, left=total - done, refresh=False)
            self.bar.refresh()
            if done >= total:
                self.bar.close()
            return
        if done == 0 and total:
            self.started = time.monotonic()
            return
        if done == total or done % self.every == 0:
            line = print_progress_line(done, failed, total, self.started)
            print(f"  {line}", file=self.stream, flush=True)
