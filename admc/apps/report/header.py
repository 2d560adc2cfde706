"""The report's header: admc's and its dependencies' versions, the machine, the seeds, the
settings of this build, the files of the folder and the table of contents."""

from __future__ import annotations

import html
from collections.abc import Sequence
from importlib import metadata
from typing import Any

PACKAGES = (
    "numpy",
    "scipy",
    "casadi",
    "osqp",
    "daqp",
    "qpsolvers",
    "control",
    "matplotlib",
    "pandas",
)


def versions() -> dict[str, str]:
    """admc's version and each of ``PACKAGES``' ("not installed" if absent)."""
    from ... import __version__

    out = {"admc": __version__}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def metrics(
    seeds: int,
    trace_seed: int,
    cases: Sequence[str],
    t_end_fine: float,
    heatmap_p: Sequence[int],
    heatmap_r: Sequence[float],
    margins_n_freq: int,
) -> dict[str, Any]:
    """The start of metrics.json: the versions, the seeds and the settings of this build."""
    return {
        "versions": versions(),
        "seeds": {"statistics": list(range(seeds)), "traces": trace_seed},
        "settings": {
            "dt": 0.025,
            "statistics_cases": list(cases),
            "t_end_fine": t_end_fine,
            "heatmap_p": list(heatmap_p),
            "heatmap_r": list(heatmap_r),
            "margins_n_freq": margins_n_freq,
        },
    }


def section(m: dict[str, Any], machine: str) -> list[str]:
    """The header's HTML from metrics.json's start ``m`` and the machine's description."""
    ver = m["versions"]
    s = m["seeds"]
    return [
        "<header><h1>admc: PID vs DMC vs ADMC on the quadrotor's altitude</h1>",
        "<p>Chikasha &amp; Dube, <i>Adaptive Model Predictive Control of a Quadrotor</i> "
        "(IFAC 2017), reproduced and extended. Every number below is from this run, except "
        "the adaptive benchmark's (read from the committed CSV).</p><dl>",
        f"<dt>admc</dt><dd>{html.escape(ver['admc'])}</dd>",
        "<dt>packages</dt><dd>"
        + ", ".join(f"{k} {html.escape(val)}" for k, val in ver.items() if k != "admc")
        + "</dd>",
        f"<dt>machine</dt><dd>{html.escape(machine)}</dd>",
        f"<dt>seeds</dt><dd>statistics: {len(s['statistics'])} seeds (0-"
        f"{len(s['statistics']) - 1}); single traces: seed {s['traces']}</dd>",
        "<dt>files</dt><dd><a href='metrics.json'>metrics.json</a> (deterministic), "
        "<a href='timings.csv'>timings.csv</a> (wall clock), "
        "<a href='seed_statistics.csv'>seed_statistics.csv</a>, "
        "<a href='seed_runs.csv'>seed_runs.csv</a>, traces below</dd></dl>",
        "<nav><a href='#summary'>summary</a><a href='#rls'>Figs 4-5</a>"
        "<a href='#cases'>Figs 7-10 and plant changes</a>"
        "<a href='#sampling'>sampling time</a><a href='#solvers'>QP vs closed form</a>"
        "<a href='#bench'>backends</a><a href='#heatmap'>horizon / weight</a>"
        "<a href='#stats'>seed statistics</a>"
        "<a href='#adaptive-benchmark'>adaptive benchmark</a><a href='#margins'>margins</a>"
        "<a href='#traces'>traces</a></nav></header>",
    ]
