"""The report's horizon / weight section: DMC's noise-free IAE in the disturbance case (Fig. 9)
and on the ramp (Fig. 7) over the prediction horizon p and the move weight r (c = min(5, p))."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .common import Build
from .figures import heatmap_figure
from .html import figure

#: The horizon / weight sweep (DMC, c = min(5, p)).
HEATMAP_P = (5, 10, 20, 40)
HEATMAP_R = (1e-3, 1e-2, 1e-1, 1.0)


def run(b: Build, heatmap_p: Sequence[int], heatmap_r: Sequence[float]) -> dict[str, np.ndarray]:
    """The IAE of both cases at each (p, r): one p × r array per case."""
    from ...models.quadrotor import Quadrotor
    from ...sim.loops import dmc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    grid = [(p, r) for p in heatmap_p for r in heatmap_r]
    heat = {
        "disturbance IAE (m·s)": np.empty((len(heatmap_p), len(heatmap_r))),
        "ramp IAE (m·s)": np.empty((len(heatmap_p), len(heatmap_r))),
    }
    for i, (p, r) in enumerate(grid, start=1):
        row, col = divmod(i - 1, len(heatmap_r))
        for label, case in zip(heat, ("disturbance", "ramp"), strict=True):
            ctl = dmc_loop(solver="daqp", p=p, c=min(5, p), r=r)
            heat[label][row, col] = simulate(Quadrotor(), ctl, SCENARIOS[case], dt=0.025).metrics()[
                "iae"
            ]
        b.tick("horizon/weight sweep", i, len(grid))
    b.metrics["heatmap"] = {
        "p": list(heatmap_p),
        "r": list(heatmap_r),
        "c": "min(5, p)",
        **{k: v for k, v in heat.items()},
    }
    return heat


def draw(
    b: Build, heatmap_p: Sequence[int], heatmap_r: Sequence[float], heat: dict[str, np.ndarray]
) -> None:
    """Both heatmaps into fig/heatmap.png."""
    heatmap_figure(tuple(heatmap_p), tuple(heatmap_r), heat, b.root / "fig" / "heatmap.png")
    b.figs["heatmap"] = "fig/heatmap.png"


def section(figs: dict[str, str]) -> list[str]:
    """The section's HTML: what was swept, the heatmaps."""
    return [
        "<h2 id='heatmap'>Prediction horizon and move weight</h2>",
        "<p>DMC on the loop's model (c = min(5, p), α = 0.9, DAQP), noise free: the IAE of the "
        "disturbance case (Fig. 9) and of the ramp (Fig. 7) over p and r. The paper uses "
        "p = c = 5 and gives no r.</p>",
        figure(figs["heatmap"], "horizon/weight heatmap"),
    ]
