"""``admc bench plant``: the time per call of :meth:`admc.Quadrotor.step`, and of what it
replaced (the textbook route of the step before issue 10)."""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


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
