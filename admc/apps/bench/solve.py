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
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...dmc.controller import DMC
from ...dmc.problem import DMCProblem
from ...dmc.solve import available_solvers, solve
from ...models.arx import ARXModel
from .common import CONSTRAINTS, PLANT_A, PLANT_B, setpoint

HORIZONS = ((5, 5), (20, 10), (60, 20), (200, 50))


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
        sp = setpoint(k)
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
