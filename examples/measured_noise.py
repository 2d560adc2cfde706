"""The measured-noise schedule against the declared design when the declaration is wrong.

Prints docs/adaptive.md's table (item 7, "The measured noise"): for each (actual noise,
declared noise) pair and case, the IAE median (range) over seeds 0-7 and the oscillating runs
of the physical ADMC with ``noise="declared"`` (the declaration believed), ``noise="measured"``
(the default) and the declaration made right (the actual noise, floored at 5 mm as the
benchmark's filters are). About 4 minutes on one core.

    python examples/measured_noise.py
"""

from __future__ import annotations

import numpy as np

from admc import SCENARIOS, Quadrotor, admc_loop, simulate
from admc.apps.bench.cases import SIGMA_FLOOR, run_metrics

SEEDS = range(8)
PAIRS = [(0.02, 0.005), (0.0, 0.02), (0.005, 0.02), (0.01, 0.01)]
CASES = ["hover", "payload", "thrust_loss40"]


def main() -> None:
    for actual, declared in PAIRS:
        for case in CASES:
            scenario = SCENARIOS[case].with_(noise_std=actual)
            settings = {
                "believed": {"sigma_y": declared, "noise": "declared"},
                "measured": {"sigma_y": declared, "noise": "measured"},
                "right": {"sigma_y": max(actual, SIGMA_FLOOR), "noise": "declared"},
            }
            cells = []
            for label, kwargs in settings.items():
                iae, osc = [], 0
                for seed in SEEDS:
                    ctl = admc_loop(solver="daqp", **kwargs)
                    trace = simulate(Quadrotor(), ctl, scenario, seed=seed)
                    m = run_metrics(trace, scenario, actual)
                    iae.append(m["iae"])
                    osc += int(m["oscillating"])
                a = np.array(iae)
                cells.append(f"{label} {np.median(a):.3f} ({a.min():.3f}-{a.max():.3f}) osc {osc}")
            pair = f"{actual * 1e3:.0f} mm / {declared * 1e3:.0f} mm"
            print(f"{pair} {case:13s} " + " | ".join(cells))


if __name__ == "__main__":
    main()
