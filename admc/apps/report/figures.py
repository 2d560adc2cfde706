"""The report's figures (:mod:`admc.apps.report`), drawn deterministically.

Every figure is a PNG written by :func:`save` with fixed metadata, so the same data give the
same bytes: matplotlib's Agg renderer is deterministic, and PNG's ``Software`` text is the only
field that would otherwise change between matplotlib versions on one machine.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .common import SAME_M

#: One colour per controller or solver, the same in every figure.
COLORS = {
    "PID": "#1f77b4",
    "DMC": "#ff7f0e",
    "DMC+filter": "#8c564b",
    "ADMC": "#2ca02c",
    "ADMC-force": "#e377c2",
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


def min_span(ax: Any, span: float) -> None:
    """Widen the y axis to at least ``span`` about its centre, so that round-off (a force
    estimate of 1e-14 N, a settled altitude) is drawn flat, never as a signal."""
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - span / 2, mid + span / 2)


def styles(traces: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Line style and legend label per trace: a trace within :data:`.common.SAME_M` of one
    drawn before it is dashed, on top, and its label says so, so that both show."""
    out: dict[str, dict[str, Any]] = {}
    seen: list[tuple[str, Any]] = []
    for name, tr in traces.items():
        style: dict[str, Any] = {"ls": "-", "label": name, "zorder": 2}
        for other, prev in seen:
            if prev.altitude.shape == tr.altitude.shape:
                gap = float(np.max(np.abs(prev.altitude - tr.altitude)))
                if gap <= SAME_M:
                    style = {
                        "ls": (0, (4, 3)),
                        "label": f"{name} (= {other} here: max |Δh| {gap * 1000:.1g} mm)",
                        "zorder": 3,
                    }
                    break
        seen.append((name, tr))
        out[name] = style
    return out


def _limit_label(ax: Any, y: float, text: str, below: bool = False) -> None:
    """A horizontal limit's label inside the frame, at the right, just above (or below) the
    line."""
    ax.annotate(
        text,
        xy=(1.0, y),
        xycoords=("axes fraction", "data"),
        xytext=(-3, -2 if below else 2),
        textcoords="offset points",
        ha="right",
        va="top" if below else "bottom",
        fontsize=7,
        annotation_clip=False,
    )


def case_figure(
    case: str,
    title: str,
    traces: dict[str, Any],
    window: tuple[float, float] | None,
    thrust_max: float,
    du_max: float,
    path: Path,
    bands: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    n_seeds: int = 0,
) -> Path:
    """Altitude (with the 10-90 % band over the seeds where the case is random), thrust with
    its limits, the thrust zoomed about hover, the ADMC supervisor's mode and force estimate,
    and the cascades' command moves Δu; every controller overlaid, the event window shaded."""
    plt = pyplot()
    fig, ax = plt.subplots(
        5,
        1,
        sharex=True,
        figsize=(9, 10),
        gridspec_kw={"height_ratios": [3, 1.4, 1.8, 1.2, 1.6]},
    )
    any_tr = next(iter(traces.values()))
    t_end = float(any_tr.t[-1])
    st = styles(traces)
    for a in ax:
        _shade(a, window, t_end)
    ax[0].plot(any_tr.t, any_tr.setpoint, "k--", lw=1, label="set-point")
    for name, tr in traces.items():
        c = COLORS.get(name)
        if bands and name in bands:
            lo, hi = bands[name]
            ax[0].fill_between(tr.t, lo, hi, color=c, alpha=0.18, lw=0, zorder=1)
        kw = {"color": c, "ls": st[name]["ls"], "zorder": st[name]["zorder"]}
        ax[0].plot(tr.t, tr.altitude, lw=1.2, label=st[name]["label"], **kw)
        ax[1].plot(tr.t, tr.thrust, lw=1, **kw)
        ax[2].plot(tr.t, tr.thrust, lw=1, **kw)
        if name != "PID":  # the PID's manipulated variable is the thrust, not a command
            du = np.diff(tr.command, prepend=tr.command[0])
            ax[4].plot(tr.t, du, lw=1, label=name, **kw)
        if "mode" in tr.extra:
            mode = (np.asarray(tr.extra["mode"]) != "nominal").astype(float)
            ax[3].step(tr.t, mode, where="post", color=c, lw=1.2, label=f"{name} mode")
            if "force_estimate" in tr.extra:
                tw = ax[3].twinx()
                tw.plot(tr.t, tr.extra["force_estimate"], color="0.4", lw=0.8)
                tw.plot(tr.t, tr.disturbance, color="0.4", lw=0.8, ls=":")
                tw.set_ylabel("F̂ (—), F (⋯) (N)", color="0.4")
                tw.grid(False)
                min_span(tw, 1.0)
    if bands:
        ax[0].fill_between(
            [], [], [], color="0.6", alpha=0.3, lw=0, label=f"10-90 % over {n_seeds} seeds"
        )
    for lim, text in ((0.0, "0"), (thrust_max, "T_max")):
        ax[1].axhline(lim, color="k", lw=0.8, ls=":")
        _limit_label(ax[1], lim, text, below=lim > 0)
    ax[1].set_ylim(-0.05 * thrust_max, 1.12 * thrust_max)
    hover = float(np.median(any_tr.thrust[any_tr.t < (window[0] if window else 1.0)]))
    zoom = np.concatenate([tr.thrust for tr in traces.values()])
    lo, hi = np.percentile(zoom, [2, 98])
    half = max(0.5, 1.1 * max(hover - lo, hi - hover))
    ax[2].set_ylim(hover - half, hover + half)
    ax[2].axhline(hover, color="k", lw=0.6, ls="--")
    _limit_label(ax[2], hover, "hover")
    for lim in (-du_max, du_max):
        ax[4].axhline(lim, color="k", lw=0.8, ls=":")
    min_span(ax[4], 2.4 * du_max)
    shares = {
        name: float(np.mean(np.abs(np.diff(tr.command)) >= du_max * (1 - 1e-9)))
        for name, tr in traces.items()
        if name != "PID"
    }
    ax[4].set_title(
        f"Δu on its ±{du_max:.2g} m box: "
        + ", ".join(f"{n} {v:.0%} of the steps" for n, v in shares.items()),
        fontsize=8,
        loc="left",
    )
    min_span(ax[0], 0.05)
    ax[0].set_ylabel("altitude h (m)")
    ax[0].legend(loc="best", fontsize=8)
    ax[0].set_title(title)
    ax[1].set_ylabel("thrust u1 (N)")
    ax[2].set_ylabel("u1 about hover (N)")
    ax[3].set_ylabel("ADMC mode")
    ax[3].set_yticks([0, 1], ["nominal", "disturb."])
    ax[3].set_ylim(-0.2, 1.2)
    ax[4].set_ylabel("Δu command (m/sample)")
    ax[4].set_xlabel("t (s)")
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
        ax[j].set_ylabel(f"{name} (–)")
    ax[0].legend(loc="upper right", fontsize=8)
    rel = np.max(np.abs(th - ref) / np.abs(ref), axis=1)
    ax[3].semilogy(t, rel, lw=1)
    ax[3].axhline(band, color="k", ls=":", lw=1)
    ax[3].set_ylabel("max rel. error (–)")
    ax[3].set_xlabel("t (s)")
    ax[0].set_title(
        f"RLS, ρ = {history['rho']:.0e}, λ = {history['lambda']}: "
        f"estimates (axes clipped at ±60 % of the reference)"
    )
    fig.tight_layout()
    return save(fig, path)


def sampling_figure(traces: dict[tuple[str, str], Any], path: Path) -> Path:
    """The step case at each sampling time: altitude of every controller, one panel per
    sampling time on a common altitude range and time axis (a shorter run says where it
    ends)."""
    plt = pyplot()
    keys = list(dict.fromkeys(k for k, _ in traces))
    fig, ax = plt.subplots(1, len(keys), figsize=(3.4 * len(keys), 3.6), squeeze=False, sharey=True)
    t_max = max(float(tr.t[-1]) for tr in traces.values())
    for a, key in zip(ax[0], keys, strict=True):
        runs = {name: tr for (k, name), tr in traces.items() if k == key}
        st = styles(runs)
        for name, tr in runs.items():
            a.plot(
                tr.t,
                tr.altitude,
                color=COLORS.get(name),
                lw=1.1,
                ls=st[name]["ls"],
                zorder=st[name]["zorder"],
                label=st[name]["label"],
            )
        ref = next(iter(runs.values()))
        a.plot(ref.t, ref.setpoint, "k--", lw=0.8)
        end = float(ref.t[-1])
        dt = key.split("dt=")[-1]
        title = f"dt = {dt} s"
        if end < 0.9 * t_max:
            a.axvline(end, color="0.5", lw=0.8, ls=":")
            title += f" (run ends at {end:.3g} s)"
        a.set_title(title, fontsize=9)
        a.set_xlim(0.0, t_max)
        a.set_xlabel("t (s)")
        a.legend(fontsize=6.5, loc="lower right")
    ax[0][0].set_ylabel("altitude h (m)")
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
    st = styles(traces)
    for name, tr in traces.items():
        kw = {"color": COLORS.get(name), "ls": st[name]["ls"], "zorder": st[name]["zorder"]}
        ax[0].plot(tr.t, tr.altitude, lw=1.2, label=st[name]["label"], **kw)
        ax[1].plot(tr.t, tr.thrust, lw=1, **kw)
        ax[2].plot(tr.t, tr.command, lw=1, **kw)
        ax[3].plot(tr.t, np.diff(tr.command, prepend=tr.command[0]), lw=1, **kw)
    for lim, text in ((0.0, "0"), (thrust_max, "T_max")):
        ax[1].axhline(lim, color="k", lw=0.8, ls=":")
        _limit_label(ax[1], lim, text, below=lim > 0)
    ax[1].set_ylim(-0.05 * thrust_max, 1.12 * thrust_max)
    for lim in (-du_max, du_max):
        ax[3].axhline(lim, color="k", lw=0.8, ls=":")
    ax[0].set_title(title)
    ax[0].set_ylabel("altitude h (m)")
    ax[0].legend(fontsize=8)
    ax[1].set_ylabel("thrust u1 (N)")
    ax[2].set_ylabel("command (m)")
    ax[3].set_ylabel("Δu (m/sample)")
    ax[3].set_xlabel("t (s)")
    fig.tight_layout()
    return save(fig, path)


#: Every heatmap's colours run one way, as the tuning studies' (admc.apps.study.results):
#: low IAE (good) dark purple, high (bad) light yellow.
HEATMAP_CMAP = "viridis"


def luminance(rgb: tuple[float, ...]) -> float:
    """Relative luminance (ITU-R BT.709) of an sRGB colour in [0, 1]."""

    def lin(c: float) -> float:
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4

    r, g, bl = (lin(float(c)) for c in rgb[:3])
    return 0.2126 * r + 0.7152 * g + 0.0722 * bl


def text_colour(rgb: tuple[float, ...]) -> str:
    """Black on a light cell, white on a dark one: the higher WCAG contrast of the two."""
    y = luminance(rgb)
    return "k" if (y + 0.05) / 0.05 >= 1.05 / (y + 0.05) else "w"


def heatmap_figure(
    ps: tuple[int, ...],
    rs: tuple[float, ...],
    values: dict[str, np.ndarray],
    path: Path,
) -> Path:
    """One heatmap per metric over the prediction horizon p (rows) and move weight r (columns)."""
    plt = pyplot()
    fig, ax = plt.subplots(1, len(values), figsize=(4.2 * len(values), 3.4), squeeze=False)
    cmap = plt.get_cmap(HEATMAP_CMAP)
    for a, (label, v) in zip(ax[0], values.items(), strict=True):
        im = a.imshow(v, cmap=cmap, aspect="auto")
        for i in range(len(ps)):
            for j in range(len(rs)):
                rgb = cmap(im.norm(v[i, j]))[:3]
                a.text(
                    j,
                    i,
                    f"{v[i, j]:.3g}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color=text_colour(rgb),
                )
        a.set_xticks(range(len(rs)), [f"{r:g}" for r in rs])
        a.set_yticks(range(len(ps)), [str(p) for p in ps])
        a.set_xlabel("move weight r")
        a.set_ylabel("prediction horizon p")
        a.set_title(label)
        a.grid(False)
        fig.colorbar(im, ax=a).set_label("IAE (m·s); darker is lower (better)")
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
        a.set_xlabel("IAE (m·s), median and 10-90 % over the seeds")
        missing = [c for c in controllers if c not in set(fam["controller"])]
        title = "as defined" if noise == 0 else f"with ≥ {noise * 100:g} cm sensor noise"
        if missing:
            title += f"\n(not run here: {', '.join(missing)})"
        a.set_title(title, fontsize=9)
    handles, labels = ax[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return save(fig, path)
