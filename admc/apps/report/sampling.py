"""The report's sampling-time section (§4): the step at 0.1 s, 0.025 s and 1e-4 s
(:func:`admc.apps.paper.sampling_times`), its verdict and figure, and each controller's compute
time against its deadline (timings: HTML and timings.csv only)."""

from __future__ import annotations

import html
import math
from typing import Any

import numpy as np

from . import rules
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
    st["late_swing"] = [
        late_swing(st_traces[(f"step dt={r.dt:g}", r.controller)])
        if (f"step dt={r.dt:g}", r.controller) in st_traces
        else math.nan
        for r in st.itertuples()
    ]
    st["max_altitude"] = [
        float(st_traces[(f"step dt={r.dt:g}", r.controller)].altitude.max())
        if (f"step dt={r.dt:g}", r.controller) in st_traces
        else math.nan
        for r in st.itertuples()
    ]
    b.metrics["admc_minus_dmc_sampling"] = {
        key: float(np.max(np.abs(tr.altitude - st_traces[(key, "DMC")].altitude)))
        for (key, name), tr in sorted(st_traces.items())
        if name == "ADMC" and (key, "DMC") in st_traces
    }
    st_rows = st.to_dict(orient="records")
    for r in st_rows:
        b.timings.append(
            {"what": f"sampling dt={r['dt']:g} {r['controller']}"}
            | {k: r.get(k, math.nan) for k in TIMING_KEYS}
        )
    b.metrics["sampling_times"] = records(st)
    return st_rows, st_traces


#: The end of a run over which the late swing is measured (s).
LATE_S = 2.0


def late_swing(tr: Any, late: float = LATE_S) -> float:
    """The largest ``|h − h_sp|`` over the run's last ``late`` seconds (m): a loop that settled
    has ~0, an undamped oscillation its amplitude; NaN if those seconds start before the
    set-point step (a run too short to tell)."""
    t_step = (
        float(tr.t[np.flatnonzero(tr.setpoint != tr.setpoint[0])[0]])
        if np.any(tr.setpoint != tr.setpoint[0])
        else math.inf
    )
    if tr.t[-1] - late < t_step:
        return math.nan
    tail = tr.t >= tr.t[-1] - late
    return float(np.max(np.abs(tr.altitude[tail] - tr.setpoint[tail])))


PAPER_SAYS = (
    "“Too large a sampling interval prevents adequate capture of the plant dynamics leading "
    "to instability, while too small a sampling interval fails to allow for the full "
    "computation of the algorithm, again leading to poor performance” (0.1 s and 1e-4 s)."
)


def judge(st_rows: list[dict[str, Any]], step: float = 1.0) -> dict[str, str]:
    """§4's claim: the predictive loops (DMC, ADMC) fail at 0.1 s and at 1e-4 s, each part by
    :func:`.rules.loop_fails` on the late swing of the table; :func:`.rules.all_of` the two."""
    by = {(r["dt"], r["controller"]): r for r in st_rows}
    names = ("DMC", "ADMC")

    def swing(dt: float, name: str) -> float:
        return float(by.get((dt, name), {}).get("late_swing", math.nan))

    def peak(dt: float, name: str) -> float:
        return float(by.get((dt, name), {}).get("max_altitude", math.nan))

    def measured(dt: float) -> bool:  # a run that raised is a failure; a short run is no data
        return any(
            ("error" in by.get((dt, n), {}) and isinstance(by[(dt, n)]["error"], str))
            or math.isfinite(swing(dt, n))
            for n in names
        )

    judged = [dt for dt in (0.1, 1e-4) if measured(dt)]
    fails = {dt: all(rules.loop_fails(swing(dt, n), step) for n in names) for dt in judged}
    level = rules.all_of([fails[dt] for dt in judged])

    def part(dt: float) -> str:
        if dt not in fails:
            return "is not measured (the run ends before 2 s after the step)"
        return "fails" if fails[dt] else "works"

    return verdict(
        "§4, sampling time",
        PAPER_SAYS,
        "largest |h − h_sp| over the last 2 s (late swing), DMC / ADMC: "
        + "; ".join(
            f"{dt:g} s: {swing(dt, 'DMC'):.3g} / {swing(dt, 'ADMC'):.3g} m "
            f"(peak h {peak(dt, 'DMC'):.2f} / {peak(dt, 'ADMC'):.2f} m)"
            for dt in (0.1, 0.025, 1e-4)
        )
        + f". A loop fails when its late swing exceeds {rules.SWING_SHARE:.0%} of the 1 m step.",
        level,
        f"at 0.1 s the loop {part(0.1)}; at 1e-4 s it {part(1e-4)}",
        "At 0.1 s our DMC uses the loop's model sampled at 0.1 s, which captures the dynamics. "
        "At 1e-4 s the loop fails, but not for want of time to compute (see the compute times "
        "below): a 3,000-sample model covers 0.3 s of a 1 s response, and the swing is nearly "
        "undamped.",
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
            f"<td>{fmt(r.get('late_swing', math.nan))}</td>"
            f"<td>{fmt(r.get('max_altitude', math.nan))}</td>"
            f"<td>{fmt(r.get('compute_median_us', math.nan))}</td><td>{fmt(p99 * 1e6)}</td>"
            f"<td>{fmt(r.get('deadline_misses', math.nan))}</td><td>{bar(p99, r['dt'])}</td></tr>"
        )
    parts.append(
        "<table><thead><tr><th>dt (s)</th><th>controller</th><th>IAE (m·s)</th>"
        "<th>overshoot (%)</th>"
        "<th>late swing (m)</th><th>peak h (m)</th>"
        "<th>compute median µs</th><th>p99 µs</th><th>deadline misses</th><th>p99 vs deadline"
        "</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
    )
    return parts
