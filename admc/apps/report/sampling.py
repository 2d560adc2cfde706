"""The report's sampling-time section (§4): the step at 0.1 s, 0.025 s and 1e-4 s
(:func:`admc.apps.paper.sampling_times`), its verdict and figure, and each controller's compute
time against its deadline (timings: HTML and timings.csv only)."""

from __future__ import annotations

import html
import math
from typing import Any

from .common import TIMING_KEYS, Build, records, verdict
from .figures import sampling_figure
from .html import bar, figure, fmt, verdict_box


def run(
    b: Build, seed: int, t_end_fine: float
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], Any]]:
    """The study's rows (its compute times go to timings.csv) and traces by (dt, controller)."""
    from .. import paper

    st_traces: dict[tuple[str, str], Any] = {}
    st = paper.sampling_times(
        seed=seed,
        t_end_fine=t_end_fine,
        traces=st_traces,
        progress=lambda d, t: b.tick("sampling times", d, t),
    )
    st_rows = st.to_dict(orient="records")
    for r in st_rows:
        b.timings.append(
            {"what": f"sampling dt={r['dt']:g} {r['controller']}"}
            | {k: r.get(k, math.nan) for k in TIMING_KEYS}
        )
    b.metrics["sampling_times"] = records(st)
    return st_rows, st_traces


def judge(st_rows: list[dict[str, Any]]) -> dict[str, str]:
    """§4's claim on the sampling time beside DMC's overshoot at 0.1 s and 1e-4 s."""
    by = {(r["dt"], r["controller"]): r for r in st_rows}
    coarse, fine = by.get((0.1, "DMC"), {}), by.get((1e-4, "DMC"), {})
    return verdict(
        "§4, sampling time",
        "Too large a sampling time destabilises the loop; too small leaves no time to compute.",
        f"DMC overshoot {coarse.get('overshoot', math.nan):.3g} % at 0.1 s, "
        f"{fine.get('overshoot', math.nan):.3g} % at 1e-4 s (compute times: table below).",
        "does not hold at 0.1 s; at 1e-4 s the loop degrades"
        if coarse.get("overshoot", math.inf) < 5
        else "holds at 0.1 s",
        "At 0.1 s our DMC uses the loop's model at 0.1 s; at 1e-4 s a 3,000-sample model covers "
        "0.3 s of a 1 s response.",
    )


def draw(b: Build, st_traces: dict[tuple[str, str], Any]) -> None:
    """The altitude at each sampling time into fig/sampling_times.png."""
    sampling_figure(st_traces, b.root / "fig" / "sampling_times.png")
    b.figs["sampling"] = "fig/sampling_times.png"


def section(st_rows: list[dict[str, Any]], v: dict[str, str], figs: dict[str, str]) -> list[str]:
    """The section's HTML: the verdict, the figure, the compute times against each deadline."""
    parts = ["<h2 id='sampling'>Sampling time (§4): 0.1 s, 0.025 s, 1e-4 s</h2>"]
    parts.append(verdict_box(v))
    parts.append(figure(figs["sampling"], "sampling times"))
    parts.append(
        "<p class='timing'>Timing, this machine (wall clock of <code>controller.step</code>; "
        "not in metrics.json). Bar: p99 on a log scale from 1 µs to the deadline (red: over it)."
        "</p>"
    )
    rows = []
    for r in st_rows:
        p99 = r.get("compute_p99_us", math.nan) * 1e-6
        rows.append(
            f"<tr><td>{r['dt']:g}</td><td>{html.escape(r['controller'])}</td>"
            f"<td>{fmt(r.get('iae', math.nan))}</td><td>{fmt(r.get('overshoot', math.nan))}</td>"
            f"<td>{fmt(r.get('compute_median_us', math.nan))}</td><td>{fmt(p99 * 1e6)}</td>"
            f"<td>{fmt(r.get('deadline_misses', math.nan))}</td><td>{bar(p99, r['dt'])}</td></tr>"
        )
    parts.append(
        "<table><thead><tr><th>dt (s)</th><th>controller</th><th>IAE</th><th>overshoot %</th>"
        "<th>compute median µs</th><th>p99 µs</th><th>deadline misses</th><th>p99 vs deadline"
        "</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
    )
    return parts
