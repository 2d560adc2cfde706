"""The report's figures (:mod:`admc.apps.report`), drawn deterministically.

Every figure is a PNG written by :func:`save` with fixed metadata, so the same data give the
same bytes: matplotlib's Agg renderer is deterministic, and PNG's ``Software`` text is the only
field that would otherwise change between matplotlib versions on one machine.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: One colour per controller or solver, the same in every figure.
COLORS = {
    "PID": "#1f77b4",
    "DMC": "#ff7f0e",
    "ADMC": "#2ca02c",
    "DMC-paper": "#d62728",
    "ADMC-paper": "#9467bd",
    "closed-form": "#d62728",
    "closed-form-clipped": "#9467bd",
    "daqp": "#2ca02c",
}
#: PNG metadata: nothing that depends on the matplotlib build or the time.
PNG_METADATA = {"Software": None}


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend with a fixed style (imported on demand)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {"svg.hashsalt": "admc", "font.size": 9, "axes.grid": True, "grid.alpha": 0.3}
    )
    return plt


def save(fig: Any, path: Path, dpi: int = 100) -> Path:
    """Write ``fig`` as PNG with fixed metadata and close it."""
    plt = pyplot()
    fig.savefig(path, dpi=dpi, metadata=PNG_METADATA)
    plt.close(fig)
    return path


def _shade(ax: Any, window: tuple[float, float] | None, t_end: float) -> None:
    if window is not None:
        ax.axvspan(window[0], min(window[1], t_end), color="0.85", lw=0, zorder=0)


def case_figure(
    case: str,
    title: str,
    traces: dict[str, Any],
    window: tuple[float, float] | None,
    thrust_max: float,
    du_max: float,
    path: Path,
) -> Path:
    """Altitude, thrust with its limits, the ADMC supervisor's mode and force estimate, and the
    command moves Δu of the cascades, every controller overlaid; the event window shaded."""
    plt = pyplot()
    fig, ax = plt.subplots(
        4, 1, sharex=True, figsize=(9, 8.4), gridspec_kw={"height_ratios": [3, 2, 1.2, 1.6]}
    )
    any_tr = next(iter(traces.values()))
    t_end = float(any_tr.t[-1])
    for a in ax:
        _shade(a, window, t_end)
    ax[0].plot(any_tr.t, any_tr.setpoint, "k--", lw=1, label="set-point")
    for name, tr in traces.items():
        c = COLORS.get(name)
        ax[0].plot(tr.t, tr.altitude, color=c, lw=1.2, label=name)
        ax[1].plot(tr.t, tr.thrust, color=c, lw=1, label=name)
        if name != "PID":  # the PID's manipulated variable is the thrust, not a command
            du = np.diff(tr.command, prepend=tr.command[0])
            ax[3].plot(tr.t, du, color=c, lw=1, label=name)
        if "mode" in tr.extra:
            mode = (np.asarray(tr.extra["mode"]) != "nominal").astype(float)
            ax[2].step(tr.t, mode, where="post", color=c, lw=1.2, label=f"{name} mode")
            if "force_estimate" in tr.extra:
                tw = ax[2].twinx()
                tw.plot(tr.t, tr.extra["force_estimate"], color="0.4", lw=0.8)
                tw.plot(tr.t, tr.disturbance, color="0.4", lw=0.8, ls=":")
                tw.set_ylabel("F̂, F (N)", color="0.4")
                tw.grid(False)
    for lim in (0.0, thrust_max):
        ax[1].axhline(lim, color="k", lw=0.8, ls=":")
    ax[1].text(t_end, thrust_max, " T_max", va="center", fontsize=7)
    for lim in (-du_max, du_max):
        ax[3].axhline(lim, color="k", lw=0.8, ls=":")
    ax[0].set_ylabel("altitude h (m)")
    ax[0].legend(loc="best", fontsize=8)
    ax[0].set_title(title)
    ax[1].set_ylabel("thrust u1 (N)")
    ax[2].set_ylabel("ADMC mode")
    ax[2].set_yticks([0, 1], ["nominal", "disturb."])
    ax[2].set_ylim(-0.2, 1.2)
    ax[3].set_ylabel("Δu command (m)")
    ax[3].set_xlabel("t (s)")
    fig.tight_layout()
    return save(fig, path)


def rls_figure(history: dict[str, Any], band: float, path: Path) -> Path:
    """Figs 4-5: each RLS estimate over time against the batch reference (with the ±band), and
    the largest relative error on a log scale."""
    plt = pyplot()
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(8, 7.5))
    t, th, ref = history["t"], history["theta"], history["reference"]
    for j, name in enumerate(("a1", "a2", "b1")):
        r = ref[j]
        ax[j].axhspan(r - band * abs(r), r + band * abs(r), color="0.85", lw=0)
        ax[j].axhline(r, color="k", ls="--", lw=1, label="batch least squares")
        ax[j].plot(t, th[:, j], lw=1.2, label="RLS")
        ax[j].set_ylim(r - 0.6 * abs(r), r + 0.6 * abs(r))
        ax[j].set_ylabel(f"{name}")
    ax[0].legend(loc="upper right", fontsize=8)
    rel = np.max(np.abs(th - ref) / np.abs(ref), axis=1)
    ax[3].semilogy(t, rel, lw=1)
    ax[3].axhline(band, color="k", ls=":", lw=1)
    ax[3].set_ylabel("max rel. error")
    ax[3].set_xlabel("t (s)")
    ax[0].set_title(
        f"RLS, ρ = {history['rho']:.0e}, λ = {history['lambda']}: "
        f"estimates (axes clipped at ±60 % of the reference)"
    )
    fig.tight_layout()
    return save(fig, path)


def sampling_figure(traces: dict[tuple[str, str], Any], path: Path) -> Path:
    """The step case at each sampling time: altitude of every controller."""
    plt = pyplot()
    keys = list(dict.fromkeys(k for k, _ in traces))
    fig, ax = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.4), squeeze=False)
    for a, key in zip(ax[0], keys, strict=True):
        runs = {name: tr for (k, name), tr in traces.items() if k == key}
        for name, tr in runs.items():
            a.plot(tr.t, tr.altitude, color=COLORS.get(name), lw=1.1, label=name)
        ref = next(iter(runs.values()))
        a.plot(ref.t, ref.setpoint, "k--", lw=0.8)
        a.set_title(key.replace("step ", ""))
        a.set_xlabel("t (s)")
    ax[0][0].set_ylabel("altitude h (m)")
    ax[0][0].legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path)


def solver_figure(
    traces: dict[str, Any], thrust_max: float, du_max: float, title: str, path: Path
) -> Path:
    """The QP against the closed forms in closed loop: altitude, thrust, command and moves."""
    plt = pyplot()
    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(9, 8))
    any_tr = next(iter(traces.values()))
    ax[0].plot(any_tr.t, any_tr.setpoint, "k--", lw=1, label="set-point")
    for name, tr in traces.items():
        c = COLORS.get(name)
        ax[0].plot(tr.t, tr.altitude, color=c, lw=1.2, label=name)
        ax[1].plot(tr.t, tr.thrust, color=c, lw=1)
        ax[2].plot(tr.t, tr.command, color=c, lw=1)
        ax[3].plot(tr.t, np.diff(tr.command, prepend=tr.command[0]), color=c, lw=1)
    for lim in (0.0, thrust_max):
        ax[1].axhline(lim, color="k", lw=0.8, ls=":")
    for lim in (-du_max, du_max):
        ax[3].axhline(lim, color="k", lw=0.8, ls=":")
    ax[0].set_title(title)
    ax[0].set_ylabel("altitude h (m)")
    ax[0].legend(fontsize=8)
    ax[1].set_ylabel("thrust u1 (N)")
    ax[2].set_ylabel("command (m)")
    ax[3].set_ylabel("Δu (m)")
    ax[3].set_xlabel("t (s)")
    fig.tight_layout()
    return save(fig, path)


def heatmap_figure(
    ps: tuple[int, ...],
    rs: tuple[float, ...],
    values: dict[str, np.ndarray],
    path: Path,
) -> Path:
    """One heatmap per metric over the prediction horizon p (rows) and move weight r (columns)."""
    plt = pyplot()
    fig, ax = plt.subplots(1, len(values), figsize=(4.2 * len(values), 3.4), squeeze=False)
    for a, (label, v) in zip(ax[0], values.items(), strict=True):
        im = a.imshow(v, cmap="viridis_r", aspect="auto")
        for i in range(len(ps)):
            for j in range(len(rs)):
                a.text(j, i, f"{v[i, j]:.3g}", ha="center", va="center", fontsize=8, color="w")
        a.set_xticks(range(len(rs)), [f"{r:g}" for r in rs])
        a.set_yticks(range(len(ps)), [str(p) for p in ps])
        a.set_xlabel("move weight r")
        a.set_ylabel("prediction horizon p")
        a.set_title(label)
        a.grid(False)
        fig.colorbar(im, ax=a)
    fig.tight_layout()
    return save(fig, path)


def statistics_figure(summary: Any, path: Path) -> Path:
    """Median IAE with its 10-90 % range over the seeds, per case and controller, one panel per
    sensor-noise family."""
    plt = pyplot()
    families = list(dict.fromkeys(summary["noise"]))
    fig, ax = plt.subplots(
        1, len(families), figsize=(5.2 * len(families), 4.6), squeeze=False, sharex=True
    )
    controllers = list(dict.fromkeys(summary["controller"]))
    for a, noise in zip(ax[0], families, strict=True):
        fam = summary[summary["noise"] == noise]
        cases = list(dict.fromkeys(fam["case"]))
        for i, name in enumerate(controllers):
            g = fam[fam["controller"] == name].set_index("case")
            y = [cases.index(c) + (i - (len(controllers) - 1) / 2) * 0.14 for c in g.index]
            lo = g["iae_median"] - g["iae_p10"]
            hi = g["iae_p90"] - g["iae_median"]
            a.errorbar(
                g["iae_median"],
                y,
                xerr=[lo.to_numpy(), hi.to_numpy()],
                fmt="o",
                ms=3.5,
                lw=1,
                color=COLORS.get(name),
                label=name,
            )
        a.set_yticks(range(len(cases)), cases)
        a.invert_yaxis()
        a.set_xscale("log")
        a.set_xlabel("IAE (m·s), median and 10-90 %")
        a.set_title("as defined" if noise == 0 else f"with ≥ {noise * 100:g} cm sensor noise")
    ax[0][0].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return save(fig, path)
