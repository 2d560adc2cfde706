"""How long a study will take, before any of it runs: run counts, samples and rough rates.

``admc study check`` and ``admc study run`` print this first. The rates are per sample of the
closed loop and per controller build, measured with :func:`admc.study.run_point` on this
project's reference machine (2 shared cores, docs/studies.md); a faster or busier machine
changes them by a small factor, which is the precision an estimate needs to tell minutes from
hours.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .spec import Study

#: Seconds per closed-loop sample, one worker (run_point on the step scenario).
SAMPLE_SECONDS = {"pid": 30e-6, "dmc": 420e-6, "admc": 800e-6}
#: Seconds to build one grid point's controller (what check_settings does per point).
BUILD_SECONDS = {"pid": 0.1e-3, "dmc": 21e-3, "admc": 110e-3}


def samples(study: Study) -> int:
    """Closed-loop samples of the whole study (every run's ``t_end / dt``)."""
    from ...sim.scenarios import SCENARIOS

    def per_point(dt: float, t_end: float | None) -> float:
        return sum((t_end or SCENARIOS[s].t_end) / dt for s in study.scenarios)

    if "dt" not in study.grid and "t_end" not in study.grid:
        s = study.fixed
        dt = float(s.get("dt", study.dt))
        t_end = s.get("t_end", study.t_end)
        total = study.n_points * per_point(dt, None if t_end is None else float(t_end))
    else:
        total = 0.0
        for point in study.grid_points():
            s = study.settings(point)
            t_end = s.get("t_end", study.t_end)
            total += per_point(float(s.get("dt", study.dt)), None if t_end is None else t_end)
    return math.ceil(total * study.replicates)


def run_seconds(study: Study, workers: int = 1) -> float:
    """Rough wall time of every run on ``workers`` processes."""
    return samples(study) * SAMPLE_SECONDS[study.controller] / max(1, workers)


def check_seconds(study: Study, points: int | None = None) -> float:
    """Rough time to build ``points`` grid points' controllers (default: all of them)."""
    n = study.n_points if points is None else points
    return n * BUILD_SECONDS[study.controller]


def duration(seconds: float) -> str:
    """``0.4 s``, ``12 s``, ``7 min``, ``3.2 h``, ``4.1 days``."""
    if seconds < 10:
        return f"{seconds:.1g} s" if seconds < 1 else f"{seconds:.0f} s"
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"
