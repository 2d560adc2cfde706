"""The search behind ``admc.ROBUST_TUNING`` (docs/adaptive.md, "The robust tuning").

A constrained search of the filtered cascade's tuning with Optuna's TPE: hard constraints
phase margin >= 45° and gain margin >= 6 dB at the command and at the sensor break
(:func:`admc.linear.cascade_margins`, the filter in the loop) at a declared noise of 5 mm, 1 cm
and 2 cm; objective the mean log IAE ratio to the default filtered DMC
(``dmc_loop(sigma_y, alpha=0.7)``) over the 1 N force, payload +50 %, thrust loss 25 %, the
2 cm step and the hover, at 0, 1 and 2 cm of noise, seeds 0-1. Trials whose margins fall
short by more than 3° are not flown (their objective is a constant 5).

Run (resumable: the trials are in the SQLite file)::

    python examples/robust_search.py --trials 200 --storage robust.db [--wide]

``--wide`` adds p, c and the filter's force_rate to the box.
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import optuna

from admc import SCENARIOS, Quadrotor, dmc_loop, simulate
from admc.apps.bench.cases import run_metrics
from admc.models.linear import cascade_margins

CASES = ("disturbance", "payload50", "thrust_loss", "step", "hover")
NOISE = (0.0, 0.01, 0.02)
SEEDS = (0, 1)
DECLARED = (0.005, 0.01, 0.02)


def cascade(tuning: dict[str, Any], sigma_y: float) -> Any:
    """The filtered DMC of ``tuning`` (empty: the default, α 0.7) at a declared noise."""
    t = dict(tuning)
    pid = {k: t.pop(k) for k in ("omega", "zeta", "real_pole", "n_filter") if k in t}
    flt = {k: t.pop(k) for k in ("rate_noise", "force_rate") if k in t}
    if "force_rate" in flt:
        flt["force_rate_fast"] = max(flt["force_rate"], 0.4)
    t.setdefault("alpha", 0.7)
    return dmc_loop(solver="daqp", sigma_y=sigma_y, pid_tuning=pid, filter=flt, **t)


def fly(args: tuple[dict[str, Any], str, float, int]) -> tuple[str, float, int, float]:
    tuning, case, noise, seed = args
    sc = SCENARIOS[case].with_(noise_std=noise)
    trace = simulate(Quadrotor(), cascade(tuning, max(noise, 0.005)), sc, seed=seed)
    return case, noise, seed, run_metrics(trace, sc, noise)["iae"]


def runs(tuning: dict[str, Any]) -> list[tuple[dict[str, Any], str, float, int]]:
    return [
        (tuning, case, noise, seed)
        for case in CASES
        for noise in NOISE
        if not (case == "hover" and noise == 0)  # a noise-free hover has IAE 0
        for seed in (SEEDS if noise > 0 else SEEDS[:1])
    ]


def worst_margins(tuning: dict[str, Any]) -> tuple[float, float]:
    pm, gm = math.inf, math.inf
    for sigma_y in DECLARED:
        m = cascade_margins(cascade(tuning, sigma_y))
        pm, gm = min(pm, m.worst_phase_margin), min(gm, m.worst_gain_margin_db)
    return pm, gm


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--storage", default="robust.db")
    ap.add_argument("--wide", action="store_true")
    args = ap.parse_args()
    pool = ProcessPoolExecutor(2)
    base = {r[:3]: r[3] for r in pool.map(fly, runs({}))}

    def objective(trial: optuna.Trial) -> float:
        tuning: dict[str, Any] = {
            "omega": trial.suggest_float("omega", 0.8, 4.0, log=True),
            "zeta": trial.suggest_float("zeta", 0.6, 2.0),
            "real_pole": trial.suggest_float("real_pole", 0.3, 2.0, log=True),
            "n_filter": trial.suggest_float("n_filter", 4, 40, log=True),
            "alpha": trial.suggest_float("alpha", 0.3, 0.95),
            "r": trial.suggest_float("r", 1e-3, 10, log=True),
            "rate_noise": trial.suggest_float("rate_noise", 1e-3, 10, log=True),
            "filter_pid": trial.suggest_categorical("filter_pid", [True, False]),
        }
        if args.wide:
            tuning["p"] = trial.suggest_int("p", 8, 60)
            tuning["c"] = trial.suggest_int("c", 1, 8)
            tuning["force_rate"] = trial.suggest_float("force_rate", 0.01, 1.0, log=True)
        try:
            pm, gm = worst_margins(tuning)
        except Exception:  # a tuning the loop cannot be built or linearised for
            pm, gm = -90.0, -20.0
        trial.set_constraint("phase_margin", 45.0 - pm)  # > 0: violated
        trial.set_constraint("gain_margin", 6.0 - gm)
        if pm < 42 or gm < 5:
            return 5.0
        logs = [math.log(iae / base[(c, n, s)]) for c, n, s, iae in pool.map(fly, runs(tuning))]
        return float(np.mean(logs))

    sampler = optuna.samplers.TPESampler(seed=1)
    study = optuna.create_study(
        direction="minimize",
        sampler=sampler,
        storage=f"sqlite:///{args.storage}",
        study_name="robust",
        load_if_exists=True,
    )
    study.optimize(objective, n_trials=args.trials)
    feasible = [
        t
        for t in study.trials
        if t.value is not None and max(t.constraints.values(), default=1.0) <= 0
    ]
    for t in sorted(feasible, key=lambda t: t.value)[:5]:
        print(f"{math.exp(t.value):.3f}x the default's IAE", t.params)


if __name__ == "__main__":
    main()
