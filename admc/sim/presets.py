"""Named tunings of the loops (:mod:`admc.sim.loops`), beside their defaults there."""

from __future__ import annotations

from typing import Any

#: The robust tuning of the filtered cascades (docs/adaptive.md, "The robust tuning"): phase
#: margin >= 45° and gain margin >= 6 dB at the command *and* at the sensor break, with the
#: filter in the loop, at every declared noise from 5 mm to 2 cm — what the default (25.6° at
#: the sensor) does not have — at about twice the default's IAE. Found by a constrained search
#: (Optuna TPE, 200 trials, margins as hard constraints, the IAE over 5 cases x 3 noise levels
#: as the objective), then refined (examples/robust_refine.py: 178 trials about that point, the
#: margins and no sustained oscillation of this DMC on payload +80 % at 2 cm over 32 seeds as
#: constraints, the worst ratio of a benchmark row's median IAE to the first tuning's as the
#: objective): a smaller derivative filter N (22, was 27), whose noise had kept the thrust
#: on its limit there, with r, α and the filter's rate noise giving the phase back. The PID
#: flies on the raw altimeter (``filter_pid=False``): on the filter's estimate its lag costs
#: the sensor break 15-25°; the filter serves eq. (19)'s correction; a large r keeps the
#: DMC's own gain low at the PID's crossover. Use ``dmc_loop(sigma_y=s, **ROBUST_TUNING)``,
#: ``admc_loop(sigma_y=s, **ROBUST_ADMC)``.
ROBUST_TUNING: dict[str, Any] = {
    "pid_tuning": {"omega": 3.35, "zeta": 1.47, "real_pole": 0.34, "n_filter": 22.0},
    "alpha": 0.64,
    "r": 15.0,
    "filter_pid": False,
    "filter": {"rate_noise": 0.06},
}
#: :data:`ROBUST_TUNING` for the ``physical`` ADMC: the quiet adaptation at every noise level
#: (``quiet_sigma=0``: no force feed-forward, no fast gain; the model refreshed past a 50 %
#: change of the effective mass), so every mode has the filtered DMC's margins; the filter
#: kept at the declared noise (``noise="declared"``: the margins were found for σ_y 5 mm-2 cm,
#: and a re-design for a quieter sensor would leave that range); the PID's derivative filter
#: scaled with its gains at a refresh (``scale_filter=True``: :math:`T_f \cdot M/m_0`, so the
#: raw-sensor derivative's noise gain :math:`k_d/T_f` stays the nominal design's; without it the
#: noise scaled by :math:`M/m_0` kept the thrust on a limit and the loop oscillating at 2 cm on
#: payload +50 %, +80 % and thrust loss 40 %: docs/adaptive.md, "The robust tuning").
ROBUST_ADMC: dict[str, Any] = {
    **ROBUST_TUNING,
    "quiet_sigma": 0.0,
    "noise": "declared",
    "scale_filter": True,
}
#: The first robust tuning (2026-12-20, examples/robust_search.py's best: N = 27), which
#: :data:`ROBUST_TUNING` refined. Kept to reproduce docs/adaptive.md's "before" figures: it
#: meets the same margins, and oscillates at 2 cm on payload +80 % (2 of 32 seeds as
#: DMC-robust; as ADMC-robust without ``scale_filter`` 6, and 3 on payload +50 %, 4 on thrust
#: loss 40 %). Not a recommended setting.
ROBUST_TUNING_FIRST: dict[str, Any] = {
    "pid_tuning": {"omega": 3.3, "zeta": 1.45, "real_pole": 0.33, "n_filter": 27.0},
    "alpha": 0.72,
    "r": 9.5,
    "filter_pid": False,
    "filter": {"rate_noise": 0.1},
}
