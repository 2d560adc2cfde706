"""Named tunings of the loops (:mod:`admc.sim.loops`), beside their defaults there."""

from __future__ import annotations

from typing import Any

#: The robust tuning of the filtered cascades (docs/adaptive.md, "The robust tuning"): phase
#: margin >= 45° and gain margin >= 6 dB at the command *and* at the sensor break, with the
#: filter in the loop, at every declared noise from 5 mm to 2 cm — what the default (25.6° at
#: the sensor) does not have — at about twice the default's IAE. Found by a constrained search
#: (Optuna TPE, 200 trials, margins as hard constraints, the IAE over 5 cases x 3 noise levels
#: as the objective). The PID flies on the raw altimeter (``filter_pid=False``): on the
#: filter's estimate its lag costs the sensor break 15-25°; the filter serves eq. (19)'s
#: correction; r = 9.5 keeps the DMC's own gain low at the PID's crossover. Use
#: ``dmc_loop(sigma_y=s, **ROBUST_TUNING)``, ``admc_loop(sigma_y=s, **ROBUST_ADMC)``.
ROBUST_TUNING: dict[str, Any] = {
    "pid_tuning": {"omega": 3.3, "zeta": 1.45, "real_pole": 0.33, "n_filter": 27.0},
    "alpha": 0.72,
    "r": 9.5,
    "filter_pid": False,
    "filter": {"rate_noise": 0.1},
}
#: :data:`ROBUST_TUNING` for the ``physical`` ADMC: the quiet adaptation at every noise level
#: (``quiet_sigma=0``: no force feed-forward, no fast gain; the model refreshed past a 50 %
#: change of the effective mass), so every mode has the filtered DMC's margins; the filter
#: kept at the declared noise (``noise="declared"``: the margins were found for σ_y 5 mm-2 cm,
#: and a re-design for a quieter sensor would leave that range).
ROBUST_ADMC: dict[str, Any] = {**ROBUST_TUNING, "quiet_sigma": 0.0, "noise": "declared"}
