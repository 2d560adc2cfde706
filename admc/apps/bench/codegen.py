"""``admc bench codegen``: the generated C step against the Python step (docs/codegen.md).

The measurements, each Python against C:

- :func:`step_timing`: ``DMC.step`` of the default cascade (``dmc_loop()``: p = 20, c = 5,
  the loop model, thrust rows, DAQP) in closed loop on the plant, every call timed with
  ``perf_counter_ns`` around the call (so the C figure includes the binding: the CPython
  extension, cffi or ctypes, :func:`binding_note`);
- :func:`simulate_rates`: :func:`admc.simulate` steps/s of the DMC cascades, ``engine="python"``,
  ``engine="c"`` with the per-sample Python loop calling the C cascade (``"c per-sample"``,
  :func:`admc.sim.c_run.per_sample_only`) and ``engine="c"`` with the whole run in C
  (``"c whole-run"``, :mod:`admc.sim.c_run`), interleaved;
- :func:`deadline_misses`: samples whose compute time exceeds dt = 1e-4 s over 60,000 samples
  (for the whole run the cascade step timed by C's ``clock_gettime``, for the others by
  ``perf_counter`` around the Python call);
- :func:`study_wall`: the wall time of a 1,000-run study on 2 workers;
- :mod:`admc.apps.bench.codegen_checks`: the QP engine's choice and the lockstep of the C step
  against the Python step;
- :mod:`admc.apps.bench.codegen_admc` (printed after these by ``admc bench codegen``): the
  default ADMC's whole sample in C (:class:`admc.sim.c_cascade.CADMC`) and ``simulate``'s
  steps/s for it.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class StepTiming:
    """Per-call times of ``DMC.step`` (µs) over ``steps`` closed-loop samples."""

    engine: str
    scenario: str
    steps: int
    median_us: float
    p99_us: float
    p9999_us: float
    max_us: float
    qp_share: float
    #: how the C step was called (:attr:`admc.codegen.binding.CDMCStep.call_path`; "" for
    #: the Python engine)
    call_path: str = ""


def call_path_of(controller: Any) -> str:
    """``"cpython"``, ``"cffi"`` or ``"ctypes"``: how ``controller``'s step reaches the C
    function (a ``DMC(engine="c")``, a compiled cascade or ADMC); ``""`` for a Python one."""
    for attr in ("_cs", "_c"):
        inner = getattr(controller, attr, None)
        if inner is not None and hasattr(inner, "call_path"):
            return str(inner.call_path)
    return ""


def binding_note() -> str:
    """One line: which call path a C controller built now takes, and why not the extension
    when it is not taken."""
    import importlib.util

    from ...codegen.build import fast_failure
    from ...codegen.call_path import _pyfast

    if _pyfast() is not None:
        return "the C step is called through the CPython extension (admc_pyfast)"
    via = "cffi" if importlib.util.find_spec("cffi") is not None else "ctypes"
    return f"the C step is called through {via} (the CPython extension: {fast_failure()})"


class TimedStep:
    """A controller (a DMC, a cascade, a compiled ADMC) whose ``step`` calls are timed into
    ``times`` (ns), the clock read just around the call; the rest passes through.
    ``served``: the samples whose call ran :meth:`admc.sim.c_cascade.CADMC.service`."""

    def __init__(
        self, controller: Any, steps: int, designing: Callable[[], bool] | None = None
    ) -> None:
        self._ctl = controller
        self.times = np.zeros(steps, dtype=np.int64)
        self._k = 0
        self.p = controller.p
        self.served: list[int] = []
        #: the samples after which ``designing()`` was true (a refresh designed in them)
        self.designed: list[int] = []
        self._designing = designing

    def step(self, y: float, setpoint: Any) -> float:
        clock = time.perf_counter_ns
        ctl = self._ctl
        inner = ctl.step
        before = getattr(ctl, "n_services", 0)
        t0 = clock()
        u = inner(y, setpoint)
        t1 = clock()
        k = self._k
        if k < self.times.size:
            self.times[k] = t1 - t0
            self._k = k + 1
            if getattr(ctl, "n_services", 0) != before:
                self.served.append(k)
            if self._designing is not None and self._designing():
                self.designed.append(k)
        return float(u)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._ctl, name)


def step_timing(
    engine: str,
    steps: int = 1_000_000,
    scenario: str = "noise",
    dt: float = 0.025,
    call_path: str | None = None,
) -> StepTiming:
    """``DMC.step`` of ``dmc_loop(engine=engine)`` timed over ``steps`` samples of ``scenario``
    (stretched to ``steps * dt`` seconds). ``call_path``: bind the C step through that path
    (``"cpython"``, ``"cffi"``, ``"ctypes"``: :func:`admc.codegen.call_path.using`), else the
    first available."""
    from contextlib import nullcontext

    from ...codegen.call_path import using
    from ...models.quadrotor import Quadrotor
    from ...sim.loops import dmc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    with using(call_path) if call_path else nullcontext():
        casc = dmc_loop(dt=dt, engine=engine)
    dmc = casc.outer
    timed = TimedStep(dmc, steps)
    casc.outer = timed
    simulate(Quadrotor(), casc, SCENARIOS[scenario].with_(t_end=steps * dt), dt=dt, seed=1)
    us = timed.times[: timed._k] * 1e-3
    return StepTiming(
        engine,
        scenario,
        int(us.size),
        float(np.median(us)),
        float(np.percentile(us, 99)),
        float(np.percentile(us, 99.99)),
        float(us.max()),
        dmc.n_solves / max(dmc.n_steps, 1),
        call_path_of(dmc),
    )


def floor_timing(calls: int = 1_000_000, realtime: bool = False) -> StepTiming:
    """The machine's own tail, for judging the step's: ``calls`` calls of a C function of
    fixed work (``admc_filter_riccati`` on the same design every call: the same iterations,
    ~3-5 µs) through ctypes, timed as :func:`step_timing` times ``DMC.step``
    (``perf_counter_ns`` around the call; the loop allocates nothing). Its p99.99 above its
    median is what the machine (timer interrupts, the hypervisor) adds to any call of that length;
    ``realtime``: inside :func:`admc.apps.bench.common.realtime` (the row's scenario says
    what was granted)."""
    import ctypes
    from contextlib import nullcontext

    from ...sim.c_cascade import compile_cascade
    from ...sim.loops import admc_loop
    from .common import realtime as realtime_block

    loop = admc_loop()
    c = compile_cascade(loop)
    if c is None:
        raise RuntimeError("admc bench codegen: no C compiler for the floor row")
    f = c._c.lib.admc_filter_riccati
    kf = loop.estimator  # its own design: the same work every call
    a = (ctypes.c_double * 9)(*kf.A.ravel())
    q = (ctypes.c_double * 3)(0.0, kf.rate_noise * kf.rate_noise, kf.force_rate * kf.force_rate)
    r = kf.sigma_y * kf.sigma_y
    out = (ctypes.c_double * 9)()
    times = np.zeros(calls, dtype=np.int64)
    clock = time.perf_counter_ns
    with realtime_block() if realtime else nullcontext("ordinary") as granted:
        scheduling = str(granted)
        for i in range(calls):
            t0 = clock()
            f(a, q, r, out)
            times[i] = clock() - t0
    us = times * 1e-3
    return StepTiming(
        "floor",
        f"fixed C work, {scheduling}",
        calls,
        float(np.median(us)),
        float(np.percentile(us, 99)),
        float(np.percentile(us, 99.99)),
        float(us.max()),
        math.nan,
        "ctypes",
    )


@dataclass(frozen=True)
class SimulateRate:
    """:func:`admc.simulate` steps/s (median, min, max over ``repeats``) of one loop."""

    loop: str
    scenario: str
    engine: str
    steps: int
    repeats: int
    median: float
    low: float
    high: float


#: The rows of :func:`simulate_rates` and :func:`deadline_misses`: label -> simulate's engine.
ENGINES = {"python": "python", "c per-sample": "c", "c whole-run": "c"}


def _loop(which: str, engine: str) -> tuple[Any, str]:
    """The controller and ``simulate``'s engine; the ADMC is flown as the DMC cascades are
    (``"c per-sample"``: the compiled CADMC called once per sample, ``"c whole-run"``: all of
    it in ``admc_run``; :mod:`.codegen_admc` also has ``admc_loop(engine="c")``, its DMC in C
    under the Python loop)."""
    from ...sim.loops import admc_loop, dmc_loop

    if which == "ADMC":
        return admc_loop(), ENGINES[engine]
    return (dmc_loop() if which == "DMC" else dmc_loop(sigma_y=0.02)), ENGINES[engine]


def _simulate(label: str, *args: Any, **kw: Any) -> Any:
    """``simulate`` as the row ``label`` runs it (``"c per-sample"``: no whole run)."""
    from contextlib import nullcontext

    from ...sim.c_run import per_sample_only
    from ...sim.simulate import simulate

    with per_sample_only() if label == "c per-sample" else nullcontext():
        return simulate(*args, **kw)


def interleaved_rates(
    loop: str,
    case: str,
    runs: dict[str, Callable[[int], Any]],
    repeats: int,
    on_row: Callable[[SimulateRate], None] | None = None,
) -> list[SimulateRate]:
    """Steps/s of each of ``runs`` (label -> ``run(seed)`` returning a trace, building its
    fresh controller and plant itself), interleaved within each repeat, the collector off
    and only the call timed; one :class:`SimulateRate` per label."""
    rates: dict[str, list[float]] = {label: [] for label in runs}
    n = 0
    for rep in range(repeats):
        for label, run in runs.items():
            gc.collect()
            gc.disable()
            try:
                t0 = time.perf_counter()
                tr = run(rep + 1)
                wall = time.perf_counter() - t0
            finally:
                gc.enable()
            n = len(tr)
            rates[label].append(n / wall)
    rows = []
    for label, r in rates.items():
        row = SimulateRate(
            loop,
            case,
            label,
            n,
            repeats,
            float(np.median(r)),
            float(np.min(r)),
            float(np.max(r)),
        )
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def simulate_rates(
    loops: tuple[str, ...] = ("DMC", "DMC+filter", "ADMC"),
    scenarios: tuple[str, ...] = ("hover", "disturbance"),
    repeats: int = 5,
    t_end: float = 60.0,
    on_row: Callable[[SimulateRate], None] | None = None,
) -> list[SimulateRate]:
    """Steps/s of ``simulate`` at dt = 25 ms, the engines interleaved within each repeat
    (a fresh controller and plant per run, not timed; the collector off)."""
    from ...models.quadrotor import Quadrotor
    from ...sim.scenarios import SCENARIOS

    def runner(which: str, engine: str, scenario: Any) -> Callable[[int], Any]:
        def run(seed: int) -> Any:
            (controller, loop_engine), plant = _loop(which, engine), Quadrotor()
            return _simulate(engine, plant, controller, scenario, seed=seed, engine=loop_engine)

        return run

    rows = []
    for which in loops:
        for case in scenarios:
            scenario = SCENARIOS[case].with_(t_end=t_end)
            runs = {engine: runner(which, engine, scenario) for engine in ENGINES}
            rows += interleaved_rates(which, case, runs, repeats, on_row)
    return rows


@dataclass(frozen=True)
class DeadlineRow:
    """Deadline misses of one loop at ``dt`` over ``steps`` samples."""

    loop: str
    engine: str
    dt: float
    steps: int
    misses: int
    median_us: float
    p99_us: float
    max_us: float
    scheduling: str = "ordinary"


#: Seconds of idle before each real-time run of :func:`deadline_misses`. Linux gives
#: ``SCHED_FIFO`` tasks at most ``sched_rt_runtime_us`` (950,000) of each
#: ``sched_rt_period_us`` (1 s) and then stops them for the rest of the period: runs flat out
#: back to back (a benchmark, not a loop that idles between its samples) were stopped for
#: 27-31 ms, measured 2026-12-21 (docs/performance.md). One idle second restores the budget.
RT_IDLE_S = 1.0


def deadline_misses(
    loops: tuple[str, ...] = ("DMC", "DMC+filter", "ADMC"),
    dt: float = 1e-4,
    steps: int = 60_000,
    scenario: str = "step",
    engines: tuple[str, ...] = tuple(ENGINES),
    realtime: bool = False,
) -> list[DeadlineRow]:
    """``simulate`` at ``dt`` for ``steps`` samples; the samples whose controller time
    (``Trace.compute_time``, the whole cascade sample) exceeds ``dt``. ``loops``: ``"DMC"``
    (``dmc_loop``), ``"DMC+filter"`` (σ_y = 2 cm), ``"ADMC"`` (``admc_loop``, σ_y = 2 cm).
    ``realtime``: each run inside :func:`admc.apps.bench.common.realtime` (``SCHED_FIFO``,
    memory locked, where granted; the row's ``scheduling`` says what was)."""
    from contextlib import nullcontext

    from ...models.quadrotor import Quadrotor
    from ...sim.loops import admc_loop, dmc_loop
    from ...sim.scenarios import SCENARIOS

    rows = []
    sc = SCENARIOS[scenario].with_(t_end=steps * dt)
    build = {
        "DMC": lambda: dmc_loop(dt=dt),
        "DMC+filter": lambda: dmc_loop(dt=dt, sigma_y=0.02),
        "ADMC": lambda: admc_loop(dt=dt, sigma_y=0.02),
    }
    from .common import realtime as realtime_block

    for which in loops:
        for engine in engines:
            controller = build[which]()
            plant = Quadrotor()
            block = realtime_block() if realtime else nullcontext("ordinary")
            if realtime:  # a rested real-time budget (RT_IDLE_S)
                time.sleep(RT_IDLE_S)
            with block as scheduling:
                tr = _simulate(engine, plant, controller, sc, dt=dt, seed=1, engine=ENGINES[engine])
            us = tr.compute_time * 1e6
            rows.append(
                DeadlineRow(
                    which,
                    engine,
                    dt,
                    len(tr),
                    int(np.count_nonzero(tr.deadline_miss)),
                    float(np.median(us)),
                    float(np.percentile(us, 99)),
                    float(us.max()),
                    scheduling,
                )
            )
    return rows


STEP_HEAD = (
    "| engine | scenario | steps | median µs | p99 µs | p99.99 µs | max µs | QP share |\n"
    "|---|---|---|---|---|---|---|---|"
)
RATE_HEAD = (
    "| loop | scenario | engine | steps | steps/s (median) | min – max |\n|---|---|---|---|---|---|"
)
DEADLINE_HEAD = (
    "| loop | engine | scheduling | dt | samples | misses | median µs | p99 µs | max µs |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def step_row(r: StepTiming) -> str:
    """One Markdown row of :data:`STEP_HEAD`."""
    return (
        f"| {r.engine} | {r.scenario} | {r.steps:,} | {r.median_us:.2f} | {r.p99_us:.2f} | "
        f"{r.p9999_us:.2f} | {r.max_us:.1f} | "
        f"{'–' if math.isnan(r.qp_share) else f'{r.qp_share:.0%}'} |"
    )


def rate_row(r: SimulateRate) -> str:
    """One Markdown row of :data:`RATE_HEAD`."""
    return (
        f"| {r.loop} | {r.scenario} | {r.engine} | {r.steps:,} | {r.median:,.0f} | "
        f"{r.low:,.0f} – {r.high:,.0f} |"
    )


def deadline_row(r: DeadlineRow) -> str:
    """One Markdown row of :data:`DEADLINE_HEAD`."""
    return (
        f"| {r.loop} | {r.engine} | {r.scheduling} | {r.dt:g} | {r.steps:,} | {r.misses} | "
        f"{r.median_us:.2f} | "
        f"{r.p99_us:.2f} | {r.max_us:.1f} |"
    )


def print_bench(steps: int = 1_000_000, repeats: int = 5) -> int:
    """``admc bench codegen``: the three tables, Markdown, with the machine and load."""
    import os

    from .codegen_checks import (
        ENGINE_HEAD,
        LOCKSTEP_HEAD,
        engine_row,
        lockstep,
        lockstep_row,
        qp_engines,
    )
    from .common import machine

    print(f"admc bench codegen — {machine()}, load average {os.getloadavg()[0]:.2f}")
    print(binding_note())
    print("\nDMC.step of dmc_loop() (p = 20, c = 5, thrust rows, DAQP), closed loop, 'noise'\n")
    print(STEP_HEAD, flush=True)
    for engine, n in (("c", steps), ("python", max(1, min(steps, 100_000)))):
        print(step_row(step_timing(engine, n)), flush=True)
    for rt in (False, True):  # the machine's own tail for a call of fixed work
        print(step_row(floor_timing(steps, realtime=rt)), flush=True)
    print(f"\nsimulate steps/s, dt = 25 ms, 600 s, {repeats} repeats, engines interleaved\n")
    print(RATE_HEAD, flush=True)
    simulate_rates(repeats=repeats, t_end=600.0, on_row=lambda r: print(rate_row(r), flush=True))
    print("\nthe QP engine: the QPs of dmc_loop() on 'noise', warm-started, solver's own clock\n")
    print(ENGINE_HEAD, flush=True)
    for erow in qp_engines():
        print(engine_row(erow), flush=True)
    print("\nthe C step against the Python step, lockstep, 1e5 closed-loop samples\n")
    print(LOCKSTEP_HEAD, flush=True)
    for lrow in lockstep():
        print(lockstep_row(lrow), flush=True)
    print("\ndeadline misses at dt = 1e-4 s, 60,000 samples ('step'), ordinary and real-time\n")
    print(DEADLINE_HEAD, flush=True)
    for rt in (False, True):
        for row in deadline_misses(realtime=rt):
            print(deadline_row(row), flush=True)
    print("\na 1,000-run study (20 s 'disturbance', 10 values of r x 100 replicates), 2 workers\n")
    print(STUDY_HEAD, flush=True)
    print(study_row(study_wall("c")), flush=True)
    return 0


@dataclass(frozen=True)
class StudyWall:
    """Wall time of one study of ``runs`` runs on ``workers`` local processes."""

    engine: str
    runs: int
    workers: int
    wall_s: float
    run_median_ms: float
    run_p99_ms: float
    ok: int


#: The study of docs/codegen.md ("In studies"): the 20 s ``disturbance`` case, DAQP, the default
#: cascade, 10 values of r × 100 replicates.
STUDY_R = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0)


def study_wall(
    engine: str, replicates: int = 100, workers: int = 2, chunk: int = 50, folder: Any = None
) -> StudyWall:
    """``run_study`` of the study :data:`STUDY_R` × ``replicates`` with ``engine`` (a fresh
    result file: every run is done), timed around the call (the workers' start included)."""
    import tempfile
    from pathlib import Path

    from ..study.runner import run_study
    from ..study.spec import Study

    study = Study(
        name=f"bench_{engine}",
        controller="dmc",
        scenarios=("disturbance",),
        grid={"r": STUDY_R},
        fixed={"solver": "daqp", "engine": engine},
        replicates=replicates,
    )
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        t0 = time.perf_counter()
        rows = run_study(study, Path(tmp) / "rows.csv", workers=workers, chunk=chunk)
        wall = time.perf_counter() - t0
    ms = rows["wall_time_s"].to_numpy() * 1e3
    return StudyWall(
        engine,
        len(rows),
        workers,
        wall,
        float(np.median(ms)),
        float(np.percentile(ms, 99)),
        int((rows["status"] == "ok").sum()),
    )


STUDY_HEAD = (
    "| engine | runs | workers | wall | runs/s | a run (median, p99) | ok |\n"
    "|---|---|---|---|---|---|---|"
)


def study_row(r: StudyWall) -> str:
    """One Markdown row of :data:`STUDY_HEAD`."""
    return (
        f"| `{r.engine!r}` | {r.runs:,} | {r.workers} | {r.wall_s:.1f} s | "
        f"{r.runs / r.wall_s:.0f} | {r.run_median_ms:.1f} ms, {r.run_p99_ms:.1f} ms | {r.ok} |"
    )
