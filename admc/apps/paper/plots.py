"""The §4 figures: one PNG per case overlaying the controllers (the paper's Figs 7-10)."""

from __future__ import annotations

from typing import Any

#: The paper's figure for each case.
FIGURE_OF = {
    "ramp": "Fig. 7",
    "sinusoid": "Fig. 8",
    "disturbance": "Fig. 9",
    "noise": "Fig. 10",
    "payload": "not in the paper",
    "payload50": "not in the paper",
    "thrust_loss": "not in the paper",
    "gust": "not in the paper",
}


def write_figures(traces: dict[tuple[str, str], Any], folder: str) -> list[str]:
    """One PNG per case: every controller's altitude over the set-point, and its thrust."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for case in dict.fromkeys(c for c, _ in traces):
        handle = None
        for (c, name), tr in traces.items():
            if c == case:
                handle = tr.plot(axes=None if handle is None else handle["axes"], label=name)
        assert handle is not None
        handle["axes"][0].set_title(f"{case} ({FIGURE_OF.get(case, '')}): PID vs DMC vs ADMC")
        path = out / f"section4_{case}.png"
        handle["fig"].tight_layout()
        handle["fig"].savefig(path, dpi=110)
        plt.close(handle["fig"])
        paths.append(str(path))
    return paths
