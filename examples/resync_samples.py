"""How long the filter flies on its model before it believes a jumped sensor again.

Prints docs/adaptive.md's ``resync_samples`` table ("Sensor faults"): for the filtered DMC
(``dmc_loop(sigma_y=..., alpha=0.7, filter={"resync_samples": n})``) on the drift, NaN-burst
and stuck-sensor cases at 1 and 2 cm, seeds 0-31: the peak |h − h_sp| after the onset, median
(worst), the seeds on which it is above the PID alone's, and the largest excess. The runs go
through the C engine where a compiler exists (the same traces to rounding). About a minute.

    python examples/resync_samples.py
"""

from __future__ import annotations

import numpy as np

from admc import SCENARIOS, Quadrotor, simulate
from admc.apps.bench.cases import SIGMA_FLOOR, run_metrics
from admc.sim.loops import dmc_loop, pid_loop

SEEDS = range(32)
CASES = [("drift", 0.01), ("drift", 0.02), ("nan_burst", 0.02), ("stuck", 0.02)]
RESYNC = (8, 6, 4, 3, 2, 1)


def main() -> None:
    print("| resync_samples | " + " | ".join(f"{c} {n * 100:g} cm" for c, n in CASES) + " |")
    print("|---" * (len(CASES) + 1) + "|")
    pid = {}
    for case, noise in CASES:
        sc = SCENARIOS[case].with_(noise_std=noise)
        pid[case, noise] = np.array(
            [
                run_metrics(simulate(Quadrotor(), pid_loop(), sc, seed=s), sc, noise)["peak"]
                for s in SEEDS
            ]
        )
    for n in RESYNC:
        cells = []
        for case, noise in CASES:
            sc = SCENARIOS[case].with_(noise_std=noise)
            sigma = max(noise, SIGMA_FLOOR)
            peaks = np.array(
                [
                    run_metrics(
                        simulate(
                            Quadrotor(),
                            dmc_loop(
                                solver="daqp",
                                sigma_y=sigma,
                                alpha=0.7,
                                filter={"resync_samples": n},
                            ),
                            sc,
                            seed=s,
                            engine="c",
                        ),
                        sc,
                        noise,
                    )["peak"]
                    for s in SEEDS
                ]
            )
            excess = peaks - pid[case, noise]
            cells.append(
                f"{np.median(peaks):.3f} ({peaks.max():.3f}), {int((excess > 0).sum())}, "
                f"{100 * excess.max():.1f} cm"
            )
        print(f"| {n}{' (default)' if n == 8 else ''} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
