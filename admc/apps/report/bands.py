"""The case figures' seed bands: for each §4 case with something random in it (sensor noise, a
gust), each controller's altitude over seeds 0 … seeds−1, reduced to its 10 % and 90 %
quantiles per sample and drawn behind the single trace (seed 1). A noise-free case gives the
same trace for every seed: it has no band."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .common import Build

#: The band's quantiles (%).
BAND = (10.0, 90.0)


def random_cases() -> list[str]:
    """The §4 cases whose trace depends on the seed."""
    from ...sim.scenarios import SCENARIOS
    from .. import paper

    return [c for c in paper.CASES if SCENARIOS[c].noise_std > 0 or SCENARIOS[c].gust_std > 0]


def _altitude(job: tuple[str, str, int]) -> tuple[str, str, int, np.ndarray]:
    """One run of the report's §4 controllers (:data:`admc.apps.paper.CONTROLLERS`)."""
    from ...models.quadrotor import Quadrotor
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate
    from .. import paper

    case, name, seed = job
    tr = simulate(Quadrotor(), paper.CONTROLLERS[name](0.025), SCENARIOS[case], dt=0.025, seed=seed)
    return case, name, seed, np.asarray(tr.altitude)


def run(
    b: Build, seeds: int, workers: int | None
) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Per random case and controller, the altitude's 10 % and 90 % quantiles over the seeds."""
    from concurrent.futures import ProcessPoolExecutor

    from .. import paper
    from ..interrupt import ignore_sigint

    jobs = [(c, n, s) for c in random_cases() for n in paper.CASES[c] for s in range(seeds)]
    runs: dict[tuple[str, str], list[np.ndarray]] = {}
    n = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=n, initializer=ignore_sigint) as pool:
        for i, (case, name, _, h) in enumerate(pool.map(_altitude, jobs, chunksize=4), start=1):
            runs.setdefault((case, name), []).append(h)
            b.tick("seed bands", i, len(jobs))
    out: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for (case, name), hs in runs.items():
        lo, hi = np.percentile(np.vstack(hs), BAND, axis=0)
        out.setdefault(case, {})[name] = (lo, hi)
    b.metrics["seed_bands"] = {
        case: {name: {"seeds": seeds, "quantiles": list(BAND)} for name in d}
        for case, d in out.items()
    }
    return out


def write(root: Any, bands: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]) -> list[str]:
    """Each band as traces/band_<case>_<controller>.csv (columns p10, p90 per sample)."""
    import pandas as pd

    files = []
    for case, d in bands.items():
        for name, (lo, hi) in d.items():
            fname = f"traces/band_{case}_{name}.csv"
            pd.DataFrame({"p10": lo, "p90": hi}).to_csv(
                root / fname, index=False, float_format="%.9g"
            )
            files.append(fname)
    return files
