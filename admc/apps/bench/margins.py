"""``admc bench margins``: the time of one :func:`admc.linear.cascade_margins` call, fast
against the reference path, and how far apart their answers are.

The call is timed on the default cascade (``dmc_loop()``, 800 frequencies) as a whole: the
blocks built, both loop breaks evaluated, the crossings refined and the closed loop's
eigenvalues taken. Wall time and the process's CPU time are both kept, with the machine's load
average before and after: on a loaded machine the wall time says more about the neighbours
than about the code.
"""

from __future__ import annotations

import gc
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

#: The cascades whose margins :func:`margins_agreement` compares: (name, factory, mode).
CASES: tuple[tuple[str, str, dict[str, Any], bool | None], ...] = (
    ("dmc_loop()", "dmc", {}, None),
    ("dmc_loop(sigma_y=0.02, alpha=0.7)", "dmc", {"sigma_y": 0.02, "alpha": 0.7}, None),
    ("admc_loop(physical, sigma_y=0.005), nominal", "admc", {"sigma_y": 0.005}, False),
    ("admc_loop(physical, sigma_y=0.005), disturbance", "admc", {"sigma_y": 0.005}, True),
    ("admc_loop(force), nominal", "admc", {"variant": "force"}, False),
    ("admc_loop(force), disturbance", "admc", {"variant": "force"}, True),
    ('dmc_loop("paper", p=5, c=5)', "dmc", {"model": "paper", "p": 5, "c": 5}, None),
)


@dataclass(frozen=True)
class MarginsRow:
    """Per-call time of one ``cascade_margins`` method (seconds) and the load around it."""

    method: str
    calls: int
    median_s: float
    p99_s: float
    max_s: float
    cpu_median_s: float
    load_before: float
    load_after: float


@dataclass(frozen=True)
class AgreementRow:
    """The largest difference, fast minus reference, over both loop breaks of one cascade."""

    case: str
    gain_db: float
    phase_deg: float
    crossover_rel: float
    spectral_radius: float


def _timed(call: Callable[[], object], calls: int) -> tuple[np.ndarray, np.ndarray]:
    wall, cpu = np.empty(calls), np.empty(calls)
    for k in range(calls):
        t0, c0 = time.perf_counter(), time.process_time()
        call()
        wall[k], cpu[k] = time.perf_counter() - t0, time.process_time() - c0
    return wall, cpu


def margins_timing(
    calls: int = 100, reference_calls: int = 5, n_freq: int = 800
) -> list[MarginsRow]:
    """Time ``cascade_margins(dmc_loop(), n_freq=n_freq)`` ``calls`` times with the fast
    method and ``reference_calls`` times with ``method="interconnect"`` (none if 0), after
    one untimed call each (imports, caches)."""
    from ...models.linear import cascade_margins
    from ...sim.loops import dmc_loop

    cascade = dmc_loop()
    rows = []
    for method, n in (("fast", calls), ("interconnect", reference_calls)):
        if n <= 0:
            continue

        def call(method: str = method) -> object:
            return cascade_margins(cascade, n_freq=n_freq, method=method)

        call()
        gc.collect()
        before = os.getloadavg()[0]
        wall, cpu = _timed(call, n)
        after = os.getloadavg()[0]
        rows.append(
            MarginsRow(
                method,
                n,
                float(np.median(wall)),
                float(np.percentile(wall, 99)),
                float(wall.max()),
                float(np.median(cpu)),
                before,
                after,
            )
        )
    return rows


def _diff(a: float, b: float) -> float:
    if math.isinf(a) or math.isinf(b) or math.isnan(a) or math.isnan(b):
        return 0.0 if a == b or (math.isnan(a) and math.isnan(b)) else math.inf
    return abs(a - b)


def margins_agreement(n_freq: int = 800) -> list[AgreementRow]:
    """Fast against reference ``cascade_margins`` on the shipped cascades (:data:`CASES`)."""
    from ...models.linear import cascade_margins
    from ...sim.loops import admc_loop, dmc_loop

    rows = []
    for name, kind, kwargs, mode in CASES:
        cascade = dmc_loop(**kwargs) if kind == "dmc" else admc_loop(**kwargs)
        fast = cascade_margins(cascade, feed_forward=mode, n_freq=n_freq)
        ref = cascade_margins(cascade, feed_forward=mode, n_freq=n_freq, method="interconnect")
        gain = phase = rel = 0.0
        for brk in ("outer", "sensor"):
            a, b = getattr(fast, brk), getattr(ref, brk)
            gain = max(
                gain,
                _diff(a.gain_margin_db, b.gain_margin_db),
                _diff(a.lower_gain_margin_db, b.lower_gain_margin_db),
            )
            phase = max(phase, _diff(a.phase_margin, b.phase_margin))
            if math.isfinite(b.crossover_frequency):
                d = _diff(a.crossover_frequency, b.crossover_frequency)
                rel = max(rel, d / b.crossover_frequency)
        rho = abs(fast.spectral_radius - ref.spectral_radius)
        rows.append(AgreementRow(name, gain, phase, rel, rho))
    return rows


TIMING_MARKDOWN_HEAD = (
    "| method | calls | median s | p99 s | max s | CPU median s | load before | load after |\n"
    "|---|---|---|---|---|---|---|---|"
)
AGREEMENT_MARKDOWN_HEAD = (
    "| cascade | max Δ gain margin dB | max Δ phase margin ° | max rel. Δ crossover "
    "| Δ spectral radius |\n|---|---|---|---|---|"
)


def timing_markdown_row(r: MarginsRow) -> str:
    """One row of the timing table."""
    return (
        f"| {r.method} | {r.calls} | {r.median_s:.3f} | {r.p99_s:.3f} | {r.max_s:.3f} "
        f"| {r.cpu_median_s:.3f} | {r.load_before:.1f} | {r.load_after:.1f} |"
    )


def agreement_markdown_row(r: AgreementRow) -> str:
    """One row of the agreement table."""
    return (
        f"| `{r.case}` | {r.gain_db:.1e} | {r.phase_deg:.1e} | {r.crossover_rel:.1e} "
        f"| {r.spectral_radius:.1e} |"
    )


def print_margins_bench(
    calls: int = 100, reference_calls: int = 5, agreement: bool = True, out: TextIO | None = None
) -> int:
    """``admc bench margins``: the machine, the timing table and (``agreement``) the
    agreement table, in markdown, on ``out`` (stdout); returns the exit code 0."""
    from .common import machine

    out = out or sys.stdout
    print(f"admc bench margins — {machine()}", file=out)
    print(f"load average (1, 5, 15 min): {os.getloadavg()}", file=out, flush=True)
    print(TIMING_MARKDOWN_HEAD, file=out)
    for row in margins_timing(calls, reference_calls):
        print(timing_markdown_row(row), file=out, flush=True)
    if agreement:
        print(file=out)
        print(AGREEMENT_MARKDOWN_HEAD, file=out)
        for a in margins_agreement():
            print(agreement_markdown_row(a), file=out, flush=True)
    return 0
