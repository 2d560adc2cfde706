"""The refinement behind today's ``admc.ROBUST_TUNING`` (docs/adaptive.md, "The robust tuning").

The first robust tuning (:data:`FIRST`, found by examples/robust_search.py) met 45° / 6 dB at
both breaks but oscillated on payload +80 % at 2 cm of noise. This search, Optuna's TPE about
it, keeps the margins as hard constraints (phase >= 45°, gain >= 6 dB at the command and at the
sensor break at a declared noise of 5 mm, 1 cm and 2 cm) and adds one: no sustained
oscillation (:func:`admc.sim.metrics.oscillating`) of the robust DMC on payload +80 % at 2 cm
over seeds 0-31. The objective is the worst ratio, over the plant-change and no-change cases
of :data:`CASES` at 0, 1 and 2 cm (seeds 0-5), of a row's median IAE to the first tuning's:
no row may get much worse. The runs fly the C engine (``simulate(..., engine="c")``); a trial
failing a constraint gets a constant above every feasible objective (10 + the shortfall for
the margins, 5 + the oscillating runs).

Run (about 6 s a trial on one core)::

    python examples/robust_refine.py --seconds 1080

The committed tuning is the best trial (1.034) rounded: ω 3.35, ζ 1.47, a 0.34, N 22, α 0.64,
r 15, rate noise 0.06.
"""

from __future__ import annotations

import argparse
import copy
import time
from typing import Any

import numpy as np
import optuna

from admc import SCENARIOS, Quadrotor, dmc_loop, simulate
from admc.apps.bench.cases import run_metrics
from admc.models.linear import cascade_margins
from admc.sim.presets import ROBUST_TUNING_FIRST

#: The first robust tuning (examples/robust_search.py's best).
FIRST: dict[str, Any] = ROBUST_TUNING_FIRST
CASES = (
    "disturbance",
    "payload",
    "payload50",
    "thrust_loss",
    "thrust_loss40",
    "step",
    "hover",
    "gust",
    "ramp",
)
NOISE = (0.0, 0.01, 0.02)
DECLARED = (0.005, 0.01, 0.02)
PID_KNOBS = ("omega", "zeta", "real_pole", "n_filter")


def tuning(knobs: dict[str, float]) -> dict[str, Any]:
    """:data:`FIRST` with ``knobs`` (the PID's, ``alpha``, ``r``, ``rate_noise``) replaced."""
    t = copy.deepcopy(FIRST)
    for k, v in knobs.items():
        if k in PID_KNOBS:
            t["pid_tuning"][k] = v
        elif k == "rate_noise":
            t["filter"]["rate_noise"] = v
        else:
            t[k] = v
    return t


def fly(t: dict[str, Any], case: str, noise: float, seed: int) -> dict[str, float]:
    scenario = SCENARIOS[case].with_(noise_std=noise)
    ctl = dmc_loop(solver="daqp", sigma_y=max(noise, 0.005), **t)
    trace = simulate(Quadrotor(), ctl, scenario, seed=seed, engine="c")
    return run_metrics(trace, scenario, noise)


def worst_margins(t: dict[str, Any], declared: tuple[float, ...]) -> tuple[float, float]:
    pm, gm = np.inf, np.inf
    for sigma_y in declared:
        m = cascade_margins(dmc_loop(sigma_y=sigma_y, **t))
        pm, gm = min(pm, m.worst_phase_margin), min(gm, m.worst_gain_margin_db)
    return float(pm), float(gm)


def median_iaes(t: dict[str, Any]) -> dict[tuple[str, float], float]:
    out = {}
    for case in CASES:
        for noise in NOISE:
            random = noise > 0 or SCENARIOS[case].gust_std > 0
            seeds = range(6) if random else range(1)
            out[(case, noise)] = float(np.median([fly(t, case, noise, s)["iae"] for s in seeds]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1080.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    base = median_iaes(FIRST)

    def objective(trial: optuna.Trial) -> float:
        knobs = {
            "omega": trial.suggest_float("omega", 2.8, 4.0),
            "zeta": trial.suggest_float("zeta", 1.2, 1.9),
            "real_pole": trial.suggest_float("real_pole", 0.3, 0.45),
            "n_filter": trial.suggest_float("n_filter", 15, 24),
            "alpha": trial.suggest_float("alpha", 0.6, 0.88),
            "r": trial.suggest_float("r", 5, 15),
            "rate_noise": trial.suggest_float("rate_noise", 0.04, 0.4, log=True),
        }
        try:
            return score(tuning(knobs))
        except Exception:  # a tuning the loop cannot be built or linearised for
            return 20.0

    def score(t: dict[str, Any]) -> float:
        pm, gm = worst_margins(t, DECLARED[:1])  # the binding one first
        if pm < 45.0 or gm < 6.0:
            return 10.0 + max(45.0 - pm, 0.0) + max(6.0 - gm, 0.0)
        osc = sum(fly(t, "payload80", 0.02, s)["oscillating"] for s in range(32))
        if osc > 0:
            return 5.0 + osc
        pm, gm = worst_margins(t, DECLARED[1:])
        if pm < 45.0 or gm < 6.0:
            return 8.0 + max(45.0 - pm, 0.0)
        iae = median_iaes(t)
        return max(iae[k] / base[k] for k in base if base[k] > 0)

    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=args.seed))
    study.enqueue_trial(
        {**FIRST["pid_tuning"], "n_filter": 22.0, "alpha": 0.72, "r": 9.5, "rate_noise": 0.1}
    )
    start = time.time()
    while time.time() - start < args.seconds:
        study.optimize(objective, n_trials=1)
        t = study.trials[-1]
        print(f"{t.number} {t.value:.4f} {t.params}", flush=True)
    print("best", study.best_value, study.best_params)


if __name__ == "__main__":
    main()
