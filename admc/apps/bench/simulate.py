"""``admc bench simulate``: :func:`admc.simulate` throughput per loop and scenario, and where
its time goes (controller, plant, the loop itself)."""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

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
