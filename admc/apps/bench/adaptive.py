"""``admc bench adaptive``: where the time of :meth:`admc.AdaptiveDMC.step` goes.

The RLS variant of ADMC (:class:`admc.AdaptiveDMC`: RLS, pole supervisor, step responses from
the estimates) runs at ``p = c = 5`` with DAQP on the paper's ARX plant (eqs 6-7) with the gain
and pole mismatch of ``admc bench solve``, tracking its square wave under the same thrust and
slew limits, with a 2 cm PRBS dither and a step input disturbance on every other 25 s window
(so the supervisor enters ``disturbance`` mode and the model is refreshed from the estimates).

Two passes over the same replay: the first times each whole ``step`` (``perf_counter_ns``); the
second wraps each part (RLS update, pole check, supervisor, model refresh/swap, the DMC step,
the history record) in its own timer, which adds ~0.1 µs per part. Refresh steps (a model
prepared or swapped in) are reported apart.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...adaptive import MEASURED_RULE, AdaptiveDMC
from .common import CONSTRAINTS, PLANT_A, PLANT_B, setpoint

PARTS = ("rls", "poles", "supervisor", "model", "dmc", "record")


@dataclass(frozen=True)
class AdaptiveBench:
    """Result of :func:`run` (times in µs)."""

    steps: int
    median_us: float
    p99_us: float
    max_us: float
    refresh_steps: int
    refresh_median_us: float
    refresh_p99_us: float
    other_median_us: float
    other_p99_us: float
    disturbance_share: float
    switches: int
    model_updates: int
    parts: dict[str, tuple[float, float]]  # part -> (median, p99) per step

    def to_markdown(self) -> str:
        """Two Markdown tables: the whole step, and its parts."""
        lines = [
            "| steps | median µs | p99 µs | max µs | refresh steps | refresh median µs "
            "| refresh p99 µs | other steps median µs | other p99 µs | disturbance share "
            "| switches | model updates |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
            f"| {self.steps} | {self.median_us:.1f} | {self.p99_us:.1f} | {self.max_us:.0f} "
            f"| {self.refresh_steps} | {self.refresh_median_us:.1f} | {self.refresh_p99_us:.1f} "
            f"| {self.other_median_us:.1f} | {self.other_p99_us:.1f} "
            f"| {self.disturbance_share:.0%} | {self.switches} | {self.model_updates} |",
            "",
            "| part | median µs | p99 µs |",
            "|---|---|---|",
        ]
        lines += [f"| {k} | {m:.2f} | {q:.2f} |" for k, (m, q) in self.parts.items()]
        return "\n".join(lines)


def _controller(solver: str) -> AdaptiveDMC:
    return AdaptiveDMC(
        p=5,
        c=5,
        r=0.01,
        constraints=CONSTRAINTS,
        solver=solver,
        supervisor=MEASURED_RULE,
        dither=0.02,
    )


def _replay(
    ctl: AdaptiveDMC, steps: int, on_step: Callable[[int], None] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    y_hist = [0.0, 0.0]
    u_hist = [0.0]
    times = np.empty(steps)
    refresh = np.zeros(steps, dtype=bool)
    step = ctl.step
    for k in range(steps):
        y = y_hist[-1]
        sp = setpoint(k)
        n_updates = ctl.n_model_updates
        pending = ctl._pending
        t0 = time.perf_counter_ns()
        u = step(y, sp)
        times[k] = time.perf_counter_ns() - t0
        refresh[k] = ctl.n_model_updates != n_updates or (
            ctl._pending is not None and ctl._pending is not pending
        )
        if on_step is not None:
            on_step(k)
        u_hist.append(u)
        d = 0.3 if (k // 1000) % 2 == 1 else 0.0  # a step input disturbance, on and off
        y_next = -PLANT_A[0] * y_hist[-1] - PLANT_A[1] * y_hist[-2]
        y_next += PLANT_B[0] * (u_hist[-1] + d)
        y_hist.append(y_next)
    return times / 1e3, refresh


class _TimedRLS:
    """Forwards the RLS calls the controller makes, timing ``_step`` (the update)."""

    def __init__(self, rls: Any, acc: list[int]) -> None:
        self._rls = rls
        self._acc = acc

    def _step(self, h: list[float], y: float) -> Any:
        t0 = time.perf_counter_ns()
        out = self._rls._step(h, y)
        self._acc[0] += time.perf_counter_ns() - t0
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rls, name)


def _timed(fn: Callable[..., Any], acc: list[int]) -> Callable[..., Any]:
    def wrapper(*args: Any) -> Any:
        t0 = time.perf_counter_ns()
        out = fn(*args)
        acc[0] += time.perf_counter_ns() - t0
        return out

    return wrapper


def run(steps: int = 4000, solver: str = "daqp") -> AdaptiveBench:
    """Run both passes and summarise (the first 50 steps are warm-up, left out)."""
    gc.collect()
    gc.disable()
    try:
        ctl = _controller(solver)
        times, refresh = _replay(ctl, steps)
        n_dist = int((ctl.history["mode"] == "disturbance").sum())
        switches, updates = len(ctl.switch_times), ctl.n_model_updates

        # second pass: every part in its own timer
        timed = _controller(solver)
        accs = {name: [0] for name in PARTS}
        per_step = {name: np.zeros(steps) for name in PARTS}
        timed.rls = _TimedRLS(timed.rls, accs["rls"])  # type: ignore[assignment]
        timed._valid_poles = _timed(timed._valid_poles, accs["poles"])  # type: ignore[method-assign]
        timed.supervisor.update = _timed(timed.supervisor.update, accs["supervisor"])
        timed._apply_mode = _timed(timed._apply_mode, accs["model"])  # type: ignore[method-assign]
        timed.dmc.step = _timed(timed.dmc.step, accs["dmc"])  # type: ignore[method-assign]
        timed._record = _timed(timed._record, accs["record"])  # type: ignore[method-assign]

        def collect(k: int) -> None:
            for name, acc in accs.items():
                per_step[name][k] = acc[0] / 1e3
                acc[0] = 0

        _replay(timed, steps, collect)
    finally:
        gc.enable()
    skip = min(50, steps // 10)
    w, ref = times[skip:], refresh[skip:]

    def stats(x: np.ndarray) -> tuple[float, float]:
        if not x.size:
            return float("nan"), float("nan")
        return float(np.median(x)), float(np.percentile(x, 99))

    parts = {name: stats(v[skip:]) for name, v in per_step.items()}
    return AdaptiveBench(
        steps=int(w.size),
        median_us=float(np.median(w)),
        p99_us=float(np.percentile(w, 99)),
        max_us=float(w.max()),
        refresh_steps=int(ref.sum()),
        refresh_median_us=stats(w[ref])[0],
        refresh_p99_us=stats(w[ref])[1],
        other_median_us=stats(w[~ref])[0],
        other_p99_us=stats(w[~ref])[1],
        disturbance_share=n_dist / steps,
        switches=switches,
        model_updates=updates,
        parts=parts,
    )
