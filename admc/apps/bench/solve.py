"""``admc bench solve``: per-step time of :meth:`admc.DMC.step` in a constrained closed-loop replay.

For each backend and horizon pair the controller runs a closed loop on the paper's ARX plant
(eqs 6-7, with a deliberate gain and pole mismatch) tracking a square-wave set-point under thrust
and slew limits chosen so that the bounds are active on a good share of the steps. Each call of
``DMC.step`` is timed with ``time.perf_counter_ns``; afterwards every 10th recorded instant is
re-solved by an exact reference — DAQP (dual active set, exact to rounding), or qpOASES for
DAQP's own rows — and the largest error of the first move is reported.
"""

from __future__ import annotations

import gc
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...dmc.controller import DMC
from ...dmc.problem import Constraints, DMCProblem
from ...dmc.solve import available_solvers, solve
from ...models.arx import ARXModel

HORIZONS = ((5, 5), (20, 10), (60, 20), (200, 50))
#: Plant used in the replay: the paper's ARX with a mismatch, so the loop is not trivial.
PLANT_A = (-1.80, 0.8050)
PLANT_B = (0.0050,)
CONSTRAINTS = Constraints(u_min=-1.2, u_max=1.2, du_min=-0.1, du_max=0.1)


@dataclass(frozen=True)
class BenchRow:
    """One line of the benchmark table (times in microseconds)."""

    solver: str
    p: int
    c: int
    steps: int
    median_us: float
    p99_us: float
    max_us: float
    qp_median_us: float
    qp_p99_us: float
    active_share: float
    fallbacks: int
    max_first_move_error: float


def _setpoint(k: int) -> float:
    return (1.0, 0.0, -0.8, 0.3)[(k // 100) % 4]


def replay(
    solver: str, p: int, c: int, steps: int = 2000, r: float = 1e-2, reference: str | None = None
) -> BenchRow:
    """Run the closed loop once with ``solver`` and time every ``DMC.step``."""
    model = ARXModel.paper()
    n_model = max(p + 1, 300)
    s = model.step_response(n_model)
    settings = {"eps_abs": 1e-6, "eps_rel": 1e-6} if solver == "osqp" else {}
    dmc = DMC(s, p, c, r, constraints=CONSTRAINTS, solver=solver, solver_settings=settings)
    na, nb = len(PLANT_A), len(PLANT_B)
    y_hist = [0.0] * na
    u_hist = [0.0] * nb
    times = np.empty(steps)
    qp_step = np.zeros(steps, dtype=bool)
    records = []
    active = 0
    for k in range(steps):
        y = y_hist[-1]
        sp = _setpoint(k)
        y0 = dmc.free_response if reference else None
        u_prev = dmc.u_prev
        t0 = time.perf_counter_ns()
        u = dmc.step(y, sp)
        times[k] = time.perf_counter_ns() - t0
        qp_step[k] = not dmc.last_fast_path
        active += qp_step[k]
        if y0 is not None:
            if k == 0:
                y0[:] = y
            records.append((y, y0[1 : p + 1] + (y - y0[0]), sp, u_prev, u - u_prev))
        u_hist.append(u)
        y_next = -sum(PLANT_A[i] * y_hist[-1 - i] for i in range(na))
        y_next += sum(PLANT_B[j] * u_hist[-1 - j] for j in range(nb))
        y_hist.append(y_next)
    err = float("nan")
    if reference:
        errs = []
        for y, f, sp, u_prev, move in records[:: max(1, len(records) // 200)]:
            prob = DMCProblem(s, p, c, r, y, f, sp, u_prev, constraints=CONSTRAINTS)
            ref = solve(prob, solver=reference, fast_path=False)
            errs.append(abs(move - ref.du[0]))
        err = float(np.max(errs))
    skip = min(50, steps // 10)
    warm = times[skip:] / 1e3
    qp_times = warm[qp_step[skip:]]
    qp_med = float(np.median(qp_times)) if qp_times.size else float("nan")
    qp_p99 = float(np.percentile(qp_times, 99)) if qp_times.size else float("nan")
    return BenchRow(
        solver,
        p,
        c,
        warm.size,
        float(np.median(warm)),
        float(np.percentile(warm, 99)),
        float(warm.max()),
        qp_med,
        qp_p99,
        active / steps,
        dmc.n_fallbacks,
        err,
    )


def run(
    solvers: list[str] | None = None,
    horizons: tuple[tuple[int, int], ...] = HORIZONS,
    steps: int = 2000,
    check: bool = True,
    on_row: Callable[[BenchRow, int, int], None] | None = None,
) -> list[BenchRow]:
    """Benchmark every backend (default: :func:`admc.available_solvers`) at every horizon pair.

    ``on_row(row, done, total)`` is called as each row finishes (the CLI prints it).
    """
    names = solvers or available_solvers()
    rows: list[BenchRow] = []
    total = len(horizons) * len(names)
    for p, c in horizons:
        for name in names:
            # DAQP (dual active set) is exact to rounding; DAQP's own row is checked by qpOASES
            reference = None
            if check:
                reference = "casadi:qpoases" if name == "daqp" else "daqp"
            gc.collect()
            gc.disable()
            try:
                rows.append(replay(name, p, c, steps=steps, reference=reference))
            finally:
                gc.enable()
            if on_row is not None:
                on_row(rows[-1], len(rows), total)
    return rows


def machine() -> str:
    """A one-line description of this machine."""
    import os

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


#: The Markdown table's header (two lines).
MARKDOWN_HEAD = (
    "| solver | p | c | median µs | p99 µs | max µs | QP-step median µs | QP-step p99 µs "
    "| QP share | fallbacks | max abs Δu(k) error |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|"
)


def markdown_row(r: BenchRow) -> str:
    """One row of the Markdown table."""
    return (
        f"| {r.solver} | {r.p} | {r.c} | {r.median_us:.1f} | {r.p99_us:.1f} | {r.max_us:.0f} | "
        f"{r.qp_median_us:.1f} | {r.qp_p99_us:.1f} | "
        f"{r.active_share:.0%} | {r.fallbacks} | {r.max_first_move_error:.1e} |"
    )


def to_markdown(rows: list[BenchRow]) -> str:
    """The table as Markdown."""
    return "\n".join([MARKDOWN_HEAD, *(markdown_row(r) for r in rows)])


# --------------------------------------------------------------------------- the plant and the loop

#: The loops of ``admc bench simulate`` and the scenarios they fly.
LOOPS = ("PID", "DMC", "ADMC")
LOOP_SCENARIOS = ("hover", "disturbance")


@dataclass(frozen=True)
class LoopRow:
    """One loop on one scenario: :func:`admc.simulate` throughput and where its time goes.

    ``steps_per_s`` is the median over repeats of samples / wall time of the whole
    ``simulate`` call. The shares come from a second run of each repeat whose plant times its
    own ``step`` calls: medians of controller time (``Trace.compute_time``), plant time and
    the rest (the loop itself, the scenario profiles, the trace) over that run's wall time.
    ``steps_per_cpu_s`` divides by the process's CPU time instead (``time.process_time``),
    which other programs on a shared machine disturb less than the wall time.
    """

    loop: str
    scenario: str
    steps: int
    repeats: int
    steps_per_s: float
    steps_per_s_min: float
    steps_per_s_max: float
    steps_per_cpu_s: float
    controller_share: float
    plant_share: float
    loop_share: float
    plant_backend: str


def _make_loop(which: str, solver: str | None) -> object:
    from ...sim.loops import admc_loop, dmc_loop, pid_loop

    if which == "PID":
        return pid_loop()
    kwargs: dict[str, Any] = {} if solver is None else {"solver": solver}
    return dmc_loop(**kwargs) if which == "DMC" else admc_loop(**kwargs)


def _timed_plant() -> Any:
    """A :class:`admc.Quadrotor` that adds the wall time of each ``step`` to ``.elapsed_ns``."""
    from ...models.quadrotor import Quadrotor

    class TimedQuadrotor(Quadrotor):
        elapsed_ns = 0

        def step(self, u_cmd: Any, dt: float, disturbance: float = 0.0) -> Any:
            t0 = time.perf_counter_ns()
            x = super().step(u_cmd, dt, disturbance)
            self.elapsed_ns += time.perf_counter_ns() - t0
            return x

    return TimedQuadrotor()


def simulate_throughput(
    loops: tuple[str, ...] = LOOPS,
    scenarios: tuple[str, ...] = LOOP_SCENARIOS,
    repeats: int = 5,
    t_end: float = 60.0,
    solver: str | None = None,
    on_row: Callable[[LoopRow, int, int], None] | None = None,
) -> list[LoopRow]:
    """``admc bench simulate``: steps/s of :func:`admc.simulate` per loop and scenario.

    Each repeat builds a fresh controller and plant (not timed) and times one ``simulate``
    call of ``t_end`` seconds at dt = 25 ms with the garbage collector off. ``solver`` is the
    QP backend of DMC and ADMC (default: the loops' own).
    """
    from ...models.quadrotor import Quadrotor
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    rows: list[LoopRow] = []
    total = len(loops) * len(scenarios)
    for which in loops:
        for case in scenarios:
            scenario = SCENARIOS[case].with_(t_end=t_end)
            rates, cpu_rates, ctl, plant_share = [], [], [], []
            backend = ""
            for rep in range(repeats):
                # one plain run for the rate, one with the plant's steps timed for the shares
                for timed in (False, True):
                    controller = _make_loop(which, solver)
                    plant: Any = _timed_plant() if timed else Quadrotor()
                    backend = plant.backend
                    gc.collect()
                    gc.disable()
                    try:
                        t0, c0 = time.perf_counter(), time.process_time()
                        tr = simulate(plant, controller, scenario, seed=rep + 1)
                        wall = time.perf_counter() - t0
                        cpu = time.process_time() - c0
                    finally:
                        gc.enable()
                    if timed:
                        ctl.append(float(np.sum(tr.compute_time)) / wall)
                        plant_share.append(plant.elapsed_ns * 1e-9 / wall)
                    else:
                        rates.append(len(tr) / wall)
                        cpu_rates.append(len(tr) / max(cpu, 1e-9))
            c_share, p_share = float(np.median(ctl)), float(np.median(plant_share))
            rows.append(
                LoopRow(
                    which,
                    case,
                    len(tr),
                    repeats,
                    float(np.median(rates)),
                    float(np.min(rates)),
                    float(np.max(rates)),
                    float(np.median(cpu_rates)),
                    c_share,
                    p_share,
                    max(0.0, 1.0 - c_share - p_share),
                    backend,
                )
            )
            if on_row is not None:
                on_row(rows[-1], len(rows), total)
    return rows


#: The Markdown table of ``admc bench simulate`` (two lines).
LOOP_MARKDOWN_HEAD = (
    "| loop | scenario | steps | steps/s (median) | min – max | steps/CPU-s | controller "
    "| plant | loop |\n"
    "|---|---|---|---|---|---|---|---|---|"
)


def loop_markdown_row(r: LoopRow) -> str:
    """One row of the ``bench simulate`` table."""
    return (
        f"| {r.loop} | {r.scenario} | {r.steps} | {r.steps_per_s:,.0f} | "
        f"{r.steps_per_s_min:,.0f} – {r.steps_per_s_max:,.0f} | {r.steps_per_cpu_s:,.0f} | "
        f"{r.controller_share:.0%} | "
        f"{r.plant_share:.0%} | {r.loop_share:.0%} |"
    )


@dataclass(frozen=True)
class PlantRow:
    """Per-call time of one way of stepping the plant (microseconds)."""

    variant: str
    calls: int
    median_us: float
    p99_us: float
    max_us: float


def _timed_calls(step: Callable[[float, float], object], calls: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    thrust = (5.3955 + 0.5 * rng.standard_normal(calls)).tolist()
    force = (0.2 * rng.standard_normal(calls)).tolist()
    times = np.empty(calls)
    clock = time.perf_counter_ns
    for k in range(calls):
        t0 = clock()
        step(thrust[k], force[k])
        times[k] = clock() - t0
    return times / 1e3


def plant_timing(calls: int = 20000, warmup: int = 500) -> list[PlantRow]:
    """``admc bench plant``: :meth:`admc.Quadrotor.step` per call, and what it replaced.

    Rows: the generated-C step (when a compiler is at hand), the same CasADi function run by
    CasADi's evaluator, and the textbook route of the step before issue 10 (``limit_input``
    with the mixer rebuilt and solved, then the RK4 ``Function`` called as ``f(x, u, p, dt)``
    and converted to numpy). A scalar thrust near hover with a random force, dt = 25 ms; the
    vehicle is reset every 1,000 calls so that it stays near hover.
    """
    from ...models.quadrotor import Quadrotor, mixer_matrix, rk4_step_function

    dt = 0.025
    rows: list[PlantRow] = []
    Step = Callable[[float, float], object]
    variants: list[tuple[str, Step, Callable[[], object]]] = []
    for codegen in (True, False):
        plant = Quadrotor(codegen=codegen)
        if codegen and plant.backend != "c":
            continue

        def step(u: float, d: float, plant: Quadrotor = plant) -> object:
            return plant.step(u, dt, d)

        def reset(plant: Quadrotor = plant) -> object:
            return plant.reset(1.0)

        variants.append((f"Quadrotor.step ({plant.backend})", step, reset))

    params = Quadrotor(codegen=False).params
    rk4 = rk4_step_function(params)
    hover = Quadrotor(codegen=False)
    state: dict[str, Any] = {}

    def textbook_reset() -> object:
        hover.reset(1.0)
        state["x"], state["u1"] = hover.state, hover.last_thrust
        return state["x"]

    def textbook(u: float, d: float) -> object:
        cmd = np.array([u, 0.0, 0.0, 0.0])
        rate = params.thrust_slew_rate * dt
        u1 = min(max(cmd[0], 0.0), params.max_thrust)
        cmd[0] = min(max(u1, state["u1"] - rate), state["u1"] + rate)
        w2 = np.linalg.solve(mixer_matrix(params), cmd)
        w2 = np.clip(w2, 0.0, params.max_rotor_speed**2)
        applied = mixer_matrix(params) @ w2
        x = np.asarray(rk4(state["x"], applied, np.array([params.mass, d]), dt)).ravel()
        state["x"], state["u1"] = x, float(applied[0])
        return x.copy()

    variants.append(("before: limit_input + RK4 f(x, u, p, dt)", textbook, textbook_reset))
    for name, call, restart in variants:
        chunks = []
        gc.collect()
        gc.disable()
        try:
            restart()
            _timed_calls(call, warmup)
            for i in range(0, calls, 1000):
                restart()
                chunks.append(_timed_calls(call, min(1000, calls - i)))
        finally:
            gc.enable()
        times = np.concatenate(chunks)
        rows.append(
            PlantRow(
                name,
                times.size,
                float(np.median(times)),
                float(np.percentile(times, 99)),
                float(times.max()),
            )
        )
    return rows


PLANT_MARKDOWN_HEAD = "| variant | calls | median µs | p99 µs | max µs |\n|---|---|---|---|---|"


def plant_markdown_row(r: PlantRow) -> str:
    """One row of the ``bench plant`` table."""
    return f"| {r.variant} | {r.calls} | {r.median_us:.2f} | {r.p99_us:.2f} | {r.max_us:.0f} |"
