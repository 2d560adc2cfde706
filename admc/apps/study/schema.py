"""The columns of a study's result file: identity, outcome, metrics, margins, adaptive, timing.

Shared by the declaration (:mod:`.spec`: a setting may not take a column's name), the result
file (:mod:`.store`), the runner and the summaries; this module imports nothing of admc.
"""

from __future__ import annotations

#: Identity columns, first in every file (:meth:`admc.study.spec.Run.identity`).
IDENTITY = (
    "key",
    "study",
    "definition",
    "controller",
    "scenario",
    "replicate",
    "seed",
    "run_seed",
    "dither_seed",
    "dt",
    "t_end",
    "time_limit",
    "envelope",
    "version",
)
#: Outcome columns, after the settings.
OUTCOME = ("status", "error", "wall_time_s")
#: The statuses a row can have.
STATUSES = ("ok", "error", "diverged", "timeout")
#: Metric columns of every row (:meth:`admc.Trace.metrics`; nan when not ok or not defined).
METRICS = (
    "iae",
    "ise",
    "itae",
    "tracking_rmse",
    "overshoot",
    "rise_time",
    "settling_time",
    "steady_state_error",
    "recovery_time",
    "peak_deviation",
    "control_effort",
    "total_variation",
    "thrust_tv",
    "compute_median_us",
    "compute_p99_us",
    "compute_max_us",
    "deadline_misses",
    "max_abs_altitude",
    "limit_share",
    "oscillating",
)
#: With ``margins = true`` (:func:`admc.linear.cascade_margins`).
MARGINS = ("outer_gm_db", "outer_pm_deg", "sensor_pm_deg", "spectral_radius")
#: For ``controller = "admc"``: supervisor switches and the share of samples in disturbance mode.
ADAPTIVE = ("mode_switches", "disturbance_share")
#: Columns that depend on the machine's speed, not on the run: ignored when rows are compared.
TIMING = ("wall_time_s", "compute_median_us", "compute_p99_us", "compute_max_us", "deadline_misses")


def reserved_columns(study: object) -> set[str]:
    """Names a setting may not take (they are columns already)."""
    return {*IDENTITY, *OUTCOME, *METRICS, *MARGINS, *ADAPTIVE}
