"""The report's traces: every closed-loop trace and RLS history as a CSV file under traces/
(:meth:`admc.sim.trace.Trace.to_pandas`), and the page's list of them."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any


def write(
    root: Path,
    s4_traces: dict[tuple[str, str], Any],
    cf_traces: dict[str, Any],
    st_traces: dict[tuple[str, str], Any],
    rls_hist: dict[float, dict[str, Any]],
) -> list[str]:
    """The CSV files of the §4 cases, the closed form vs QP, the sampling times (the 1e-4 s runs
    every 25th sample) and the RLS histories; their paths relative to ``root``."""
    import pandas as pd

    csvs = []
    for (case, name), tr in list(s4_traces.items()) + [
        (("solver " + k, "DMC"), v) for k, v in cf_traces.items()
    ]:
        fname = f"traces/{case.replace(' ', '_')}_{name}.csv"
        tr.to_pandas().to_csv(root / fname, float_format="%.9g")
        csvs.append(fname)
    for (key, name), tr in st_traces.items():
        df = tr.to_pandas()
        if len(df) > 5000:  # the 1e-4 s runs: every 25th sample (2.5 ms)
            df = df.iloc[::25]
        fname = f"traces/{key.replace(' ', '_').replace('=', '')}_{name}.csv"
        df.to_csv(root / fname, float_format="%.9g")
        csvs.append(fname)
    for rho, h in rls_hist.items():
        fname = f"traces/rls_rho{rho:g}.csv"
        pd.DataFrame(
            {
                "t": h["t"],
                "command": h["command"],
                "altitude": h["altitude"],
                "a1": h["theta"][:, 0],
                "a2": h["theta"][:, 1],
                "b1": h["theta"][:, 2],
            }
        ).to_csv(root / fname, index=False, float_format="%.9g")
        csvs.append(fname)
    return csvs


def section(csvs: list[str]) -> list[str]:
    """The page's last section: a link to each CSV file."""
    parts = ["<h2 id='traces'>Traces (CSV)</h2>"]
    parts.append(
        "<p>One row per sample (<code>Trace.to_pandas</code>); the <code>compute_time</code> "
        "column is wall-clock time on this machine. The 1e-4 s runs keep every 25th sample.</p>"
        "<ul>"
    )
    parts += [f"<li><a href='{html.escape(c)}'>{html.escape(c)}</a></li>" for c in csvs]
    parts.append("</ul>")
    return parts
