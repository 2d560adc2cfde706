"""The report's backends section: each available QP backend's time per DMC step against the
paper's 25 ms sampling time (:func:`admc.apps.bench.solve.run`, the ``admc bench solve``
replay); timings, so in the HTML and timings.csv only."""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

from .common import Build
from .html import bar

#: Horizon pairs of the backend timing.
BENCH_HORIZONS = ((20, 5), (60, 20))


def run(b: Build, horizons: Sequence[tuple[int, int]], steps: int) -> list[Any]:
    """``steps`` replayed DMC steps per backend and (p, c): one timing row each."""
    from ...dmc.solve import available_solvers
    from ..bench import solve as bench

    names = available_solvers()
    jobs = [(p, c, n) for p, c in horizons for n in names]
    bench_rows = []
    for i, (p, c, name) in enumerate(jobs, start=1):
        bench_rows += bench.run(solvers=[name], horizons=((p, c),), steps=steps, check=False)
        b.tick("bench", i, len(jobs))
    return bench_rows


def timing_rows(bench_rows: list[Any]) -> list[dict[str, Any]]:
    """The rows' lines of timings.csv."""
    return [
        {"what": f"bench {b.solver} p={b.p} c={b.c}"}
        | {"compute_median_us": b.median_us, "compute_p99_us": b.p99_us}
        | {"compute_max_us": b.max_us}
        for b in bench_rows
    ]


def section(bench_rows: list[Any], bench_steps: int) -> list[str]:
    """The section's HTML: median, p99 and max per backend and (p, c), p99 against 25 ms."""
    parts = ["<h2 id='bench'>Each backend's time per DMC step against the 25 ms budget</h2>"]
    parts.append(
        f"<p class='timing'>Timing, this machine: <code>admc bench solve</code>'s replay, "
        f"{bench_steps} steps per row, the paper's ARX with thrust and slew limits active "
        "on about half the steps. Bar: p99 on a log scale from 1 µs to 25 ms.</p>"
    )
    rows = [
        f"<tr><td>{html.escape(b.solver)}</td><td>{b.p}</td><td>{b.c}</td>"
        f"<td>{b.median_us:.1f}</td><td>{b.p99_us:.1f}</td><td>{b.max_us:.0f}</td>"
        f"<td>{b.active_share:.0%}</td><td>{bar(b.p99_us * 1e-6)}</td></tr>"
        for b in bench_rows
    ]
    parts.append(
        "<table><thead><tr><th>solver</th><th>p</th><th>c</th><th>median µs</th><th>p99 µs</th>"
        "<th>max µs</th><th>QP share</th><th>p99 vs 25 ms</th></tr></thead><tbody>"
        + "".join(rows)
        + "</tbody></table>"
    )
    return parts
