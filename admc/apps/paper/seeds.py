"""Seed statistics: every controller on every case over many seeds, and their summary.

Ours and the paper's exact configuration (p = c = 5, eqs 6-7) on §4's cases and the plant
changes it leaves out, with the supervisor's switches scored against each event.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ...models.quadrotor import Quadrotor
from ...sim.loops import admc_loop, dmc_loop, pid_loop
from ...sim.scenarios import SCENARIOS, Scenario
from ...sim.simulate import simulate

#: Every comparison case of :func:`seed_statistics`: §4's and the plant changes it leaves out.
STAT_CASES = (
    "step",
    "ramp",
    "sinusoid",
    "disturbance",
    "noise",
    "payload",
    "payload50",
    "thrust_loss",
    "gust",
    "hover",
)
#: Controllers of the statistics: ours and the paper's exact configuration (p = c = 5, eqs 6-7).
#: Factories of ``(dt, seed)``; the seed draws the paper variant's dither.
STAT_CONTROLLERS: dict[str, Callable[[float, int], Any]] = {
    "PID": lambda dt, seed: pid_loop(dt),
    "DMC": lambda dt, seed: dmc_loop(dt=dt, solver="daqp"),
    "DMC+filter": lambda dt, seed: dmc_loop(dt=dt, solver="daqp", sigma_y=0.02, alpha=0.7),
    "ADMC": lambda dt, seed: admc_loop(dt=dt, solver="daqp"),
    "ADMC-force": lambda dt, seed: admc_loop(dt=dt, solver="daqp", variant="force"),
    "DMC-paper": lambda dt, seed: dmc_loop("paper", dt=dt, solver="daqp", p=5, c=5, alpha=0.0),
    "ADMC-paper": lambda dt, seed: admc_loop(
        dt=dt, variant="paper", solver="daqp", p=5, c=5, alpha=0.0, dither_seed=seed
    ),
}


#: The controllers of the report's statistics (the force variant is kept for its own tests).
DEFAULT_STAT_CONTROLLERS = tuple(c for c in STAT_CONTROLLERS if c != "ADMC-force")


def _event_window(sc: Scenario) -> tuple[float, float] | None:
    """When the plant is disturbed: the step force, the payload, the thrust loss or the gust."""
    if sc.disturbance:
        return sc.t_dist, sc.t_dist + sc.dist_duration
    if sc.mass_change is not None:
        return sc.t_mass, math.inf
    if sc.thrust_efficiency is not None:
        return sc.t_thrust, math.inf
    if sc.gust_std:
        return sc.t_gust, sc.t_gust + sc.gust_duration
    return None


def _stat_run(job: tuple[str, str, int, float, float]) -> dict[str, Any]:
    """One (case, controller, seed) run as plain data: metrics and the supervisor's record."""
    case, name, seed, dt, noise = job
    sc = SCENARIOS[case]
    if noise:
        sc = sc.with_(noise_std=max(sc.noise_std, noise))
    ctl = STAT_CONTROLLERS[name](dt, seed)
    tr = simulate(Quadrotor(), ctl, sc, dt=dt, seed=seed)
    window = _event_window(sc)
    m = tr.metrics(t_dist=window[0] if window else None)
    switches = [(k * dt, mode) for k, mode in getattr(ctl, "switch_times", [])]
    row: dict[str, Any] = {
        "case": case,
        "noise": noise,
        "controller": name,
        "seed": seed,
        "iae": m["iae"],
        "overshoot": m["overshoot"],
        "peak_deviation": m.get("peak_deviation", math.nan),
        "altitude_std": float(np.std(tr.altitude - tr.setpoint)),
        "thrust_tv": m["thrust_tv"],
        "switches": len(switches),
    }
    # the supervisor against the event: false switches, detection delay, return time
    false, delay, ret = 0, math.nan, math.nan
    for t, mode in switches:
        if window is None or t < window[0]:
            false += 1
        elif mode == "disturbance" and math.isnan(delay):
            delay = t - window[0]
        elif mode == "nominal" and t >= window[1] and math.isnan(ret):
            ret = t - window[1]
        elif mode == "nominal" and t < window[1] and not sc.gust_std:
            false += 1  # left the disturbance mode while a step disturbance lasted
    row.update({"false_switches": false, "detection_delay": delay, "return_time": ret})
    return row


def seed_statistics(
    seeds: int = 16,
    noise_levels: tuple[float, ...] = (0.0, 0.01, 0.02),
    dt: float = 0.025,
    cases: tuple[str, ...] = STAT_CASES,
    controllers: tuple[str, ...] = DEFAULT_STAT_CONTROLLERS,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """Every controller on every case over ``seeds`` seeds (noise, gust and dither draws).

    ``noise_levels``: the case as defined (0.0) and with at least each of these sensor noises
    (m; default 1 and 2 cm, Fig. 10's level), so that every comparison is a distribution. A
    run with nothing random in it (a noise-free case without gust, a controller without
    dither) is run once: every seed gives
    the same trace. The paper's configurations (``*-paper``) run on the cases as defined only.
    Returns one row per run (pandas); see :func:`summarize_statistics`. Runs go to a process
    pool of ``workers`` (default: the CPUs).
    """
    import os
    from concurrent.futures import ProcessPoolExecutor

    import pandas as pd

    from ..._validate import MAX_SEEDS, size

    seeds = size("seeds", seeds, MAX_SEEDS, "the number of seeds")
    jobs = []
    for noise in noise_levels:
        for case in cases:
            sc = SCENARIOS[case]
            if noise and sc.noise_std >= noise:
                continue  # already noisy: the clean family has it
            for name in controllers:
                if noise and name.endswith("-paper"):
                    continue  # the paper's configuration: its own clean family only
                random = sc.noise_std > 0 or sc.gust_std > 0 or noise > 0
                if not random and name != "ADMC-paper":
                    jobs.append((case, name, 0, dt, noise))  # deterministic: one run is all
                else:
                    jobs.extend((case, name, seed, dt, noise) for seed in range(seeds))
    rows: list[dict[str, Any]] = []
    from ..interrupt import ignore_sigint

    n = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=n, initializer=ignore_sigint) as pool:
        for i, row in enumerate(pool.map(_stat_run, jobs, chunksize=4), start=1):
            rows.append(row)
            if progress is not None:
                progress(i, len(jobs))
    return pd.DataFrame(rows)


def summarize_statistics(runs: Any) -> Any:
    """Per (noise, case, controller): median IAE and its 10-90 % range, the paired per-seed
    IAE ratio to DMC (median and worst seed), altitude std, thrust TV, and the supervisor's
    switches, false switches, detection delay and return time (medians; max where a count)."""
    import pandas as pd

    out = []
    for (noise, case, name), g in runs.groupby(["noise", "case", "controller"], sort=False):
        base = runs[(runs.noise == noise) & (runs.case == case) & (runs.controller == "DMC")]
        b = base.set_index("seed")["iae"]
        own = g.set_index("seed")["iae"]
        paired = own / (b.reindex(own.index) if len(b) > 1 else float(b.iloc[0]))
        out.append(
            {
                "noise": noise,
                "case": case,
                "controller": name,
                "iae_median": float(g.iae.median()),
                "iae_p10": float(g.iae.quantile(0.1)),
                "iae_p90": float(g.iae.quantile(0.9)),
                "iae_max_over_min": float(g.iae.max() / g.iae.min())
                if g.iae.min() > 0
                else math.nan,
                "ratio_to_dmc_median": float(paired.median()),
                "ratio_to_dmc_worst": float(paired.max()),
                "worst_vs_dmc_worst": float(g.iae.max() / base.iae.max()),
                "altitude_std_median": float(g.altitude_std.median()),
                "thrust_tv_median": float(g.thrust_tv.median()),
                "switches_max": int(g.switches.max()),
                "false_switches_total": int(g.false_switches.sum()),
                "detection_delay_max": float(g.detection_delay.max()),
                "return_time_max": float(g.return_time.max()),
                "runs": len(g),
            }
        )
    return pd.DataFrame(out)
