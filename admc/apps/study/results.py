"""A study's results: a DataFrame, per-point summaries over replicates, figures, a report.

Compute, return data, then plot (python-control's pattern): :func:`summary` returns the
medians and 10-90 % ranges per grid point and scenario; :func:`heatmap` and :func:`pareto`
return matplotlib figures (Agg, never shown); :func:`write_report` writes them with a markdown
summary.
"""

from __future__ import annotations

import io
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...exceptions import ProblemError
from .schema import IDENTITY, METRICS, OUTCOME
from .store import read


def load(path: str | Path, keys: Collection[str] | None = None) -> Any:
    """The rows of a result file as a :class:`pandas.DataFrame`.

    ``path`` is a result CSV, or a study TOML file (then its default result file,
    ``results/<name>.csv``, restricted to the study's current runs). A partial last line (a
    run in progress, or interrupted) is left out; a corrupt line raises
    :class:`~admc.ProblemError` with its line number. The last row of a key wins.
    """
    import pandas as pd

    path = Path(path)
    if path.suffix == ".toml":
        from .spec import load_study

        study = load_study(path)
        keys = {r.key for r in study.runs()} if keys is None else keys
        path = Path("results") / f"{study.name}.csv"
    if not path.exists():
        raise ProblemError(f"results: {path} does not exist (run the study first)")
    found = read(path)
    if not found.header:
        raise ProblemError(f"results: {path} is empty")
    text = path.read_bytes()[: found.good_bytes].decode("utf-8")
    frame = pd.read_csv(io.StringIO(text), keep_default_na=True)
    frame = frame.drop_duplicates("key", keep="last")
    if "error" in frame:
        frame["error"] = frame["error"].astype(object).fillna("").astype(str)  # "" not NaN
    if keys is not None:
        frame = frame[frame["key"].isin(set(keys))]
    return frame.reset_index(drop=True)


def setting_columns(frame: Any) -> list[str]:
    """The settings' columns of a result frame (between the identity and the outcome)."""
    cols = list(frame.columns)
    start = len(IDENTITY)
    end = cols.index(OUTCOME[0]) if OUTCOME[0] in cols else len(cols)
    return cols[start:end]


def swept(frame: Any) -> list[str]:
    """The settings that take more than one value in ``frame`` (plus dt when it varies)."""
    cols = setting_columns(frame)
    if "dt" in frame and frame["dt"].nunique() > 1:
        cols = ["dt", *cols]
    return [c for c in cols if frame[c].nunique(dropna=False) > 1]


def summary(frame: Any, metrics: Sequence[str] = ("iae", "thrust_tv", "compute_median_us")) -> Any:
    """Per grid point and scenario: runs, ok runs, and median, p10, p90 of each metric over
    the replicates (ok rows only)."""
    import pandas as pd

    by = ["scenario", *swept(frame)]
    rows = []
    for values, part in frame.groupby(by, dropna=False, sort=True):
        values = values if isinstance(values, tuple) else (values,)
        ok = part[part["status"] == "ok"]
        row: dict[str, Any] = dict(zip(by, values, strict=True))
        row["runs"] = len(part)
        row["ok"] = len(ok)
        for m in metrics:
            x = ok[m].to_numpy(dtype=float)
            x = x[np.isfinite(x)]
            q = np.percentile(x, [50, 10, 90]) if x.size else [np.nan] * 3
            row[f"{m}_median"], row[f"{m}_p10"], row[f"{m}_p90"] = (float(v) for v in q)
        rows.append(row)
    return pd.DataFrame(rows)


def best(frame: Any, metric: str = "iae") -> Any:
    """The setting with the lowest median ``metric`` per scenario (one row each)."""
    table = summary(frame, (metric,))
    table = table[np.isfinite(table[f"{metric}_median"])]
    idx = table.groupby("scenario")[f"{metric}_median"].idxmin()
    return table.loc[idx].reset_index(drop=True)


def pareto_front(x: Any, y: Any) -> np.ndarray:
    """Indices of the points not dominated (no other point is ≤ in both and < in one),
    sorted by ``x``; both minimised."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    idx = np.flatnonzero(keep)
    front = [
        i
        for i in idx
        if not np.any((x[idx] <= x[i]) & (y[idx] <= y[i]) & ((x[idx] < x[i]) | (y[idx] < y[i])))
    ]
    return np.asarray(sorted(front, key=lambda i: (x[i], y[i])), dtype=int)


def _check_metric(frame: Any, metric: str) -> None:
    if metric not in frame.columns:
        numeric = [c for c in METRICS if c in frame.columns]
        raise ProblemError(f"metric: {metric!r} is not a column (metrics: {numeric})")


def heatmap(frame: Any, x: str | None = None, y: str | None = None, metric: str = "iae") -> Any:
    """A heatmap of the median ``metric`` over two settings, one panel per scenario.

    The median is over the replicates and over any other swept setting. Returns the figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _check_metric(frame, metric)
    axes_names = swept(frame)
    x = x or (axes_names[0] if axes_names else None)
    y = y or (axes_names[1] if len(axes_names) > 1 else None)
    for name, what in ((x, "x"), (y, "y")):
        if name is not None and name not in frame.columns:
            raise ProblemError(f"{what}: {name!r} is not a setting column ({axes_names})")
    ok = frame[frame["status"] == "ok"]
    scenarios = sorted(frame["scenario"].unique())
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.2 * len(scenarios), 3.6), squeeze=False)
    for ax, scen in zip(axes[0], scenarios, strict=True):
        part = ok[ok["scenario"] == scen]
        xs = sorted(frame[x].dropna().unique()) if x else [""]
        ys = sorted(frame[y].dropna().unique()) if y else [""]
        grid = np.full((len(ys), len(xs)), np.nan)
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                sel = part
                if x:
                    sel = sel[sel[x] == xv]
                if y:
                    sel = sel[sel[y] == yv]
                if len(sel):
                    grid[i, j] = float(np.median(sel[metric].to_numpy(dtype=float)))
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys])
        mid = np.nanmean([np.nanmin(grid), np.nanmax(grid)]) if np.isfinite(grid).any() else 0
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(grid[i, j]):
                    color = "w" if grid[i, j] < mid else "k"  # readable on viridis
                    ax.text(
                        j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=7, color=color
                    )
        ax.set_xlabel(x or "")
        ax.set_ylabel(y or "")
        ax.set_title(f"{scen}: median {metric}")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    return fig


def pareto(frame: Any, x: str = "iae", y: str = "thrust_tv") -> Any:
    """Per-point medians of ``y`` against ``x`` (both minimised), the Pareto front drawn,
    one panel per scenario. Returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _check_metric(frame, x)
    _check_metric(frame, y)
    table = summary(frame, (x, y))
    scenarios = sorted(table["scenario"].unique())
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.2 * len(scenarios), 3.6), squeeze=False)
    for ax, scen in zip(axes[0], scenarios, strict=True):
        part = table[table["scenario"] == scen].reset_index(drop=True)
        xm, ym = part[f"{x}_median"].to_numpy(), part[f"{y}_median"].to_numpy()
        ax.scatter(xm, ym, s=14, color="0.5", label="grid points")
        front = pareto_front(xm, ym)
        if front.size:
            ax.plot(xm[front], ym[front], "o-", color="C3", label="Pareto front")
        ax.set_xlabel(f"median {x}")
        ax.set_ylabel(f"median {y}")
        ax.set_title(scen)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def markdown(frame: Any, metric: str = "iae") -> str:
    """The summary as markdown: status counts, the best setting per scenario, and median and
    10-90 % range per point."""
    table = summary(frame)
    counts = frame["status"].value_counts().to_dict()
    lines = [
        f"# Study {frame['study'].iloc[0] if len(frame) else ''}",
        "",
        f"{len(frame)} runs: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())),
        "",
        f"## Best setting per scenario (lowest median {metric})",
        "",
        _md_table(best(frame, metric)),
        "",
        "## Per point: median [10 %, 90 %] over replicates (ok runs)",
        "",
    ]
    keys = [c for c in table.columns if not c.endswith(("_median", "_p10", "_p90"))]
    shown = table[keys].copy()
    for m in ("iae", "thrust_tv", "compute_median_us"):
        if f"{m}_median" in table:
            shown[m] = [
                f"{a:.4g} [{b:.4g}, {c:.4g}]"
                for a, b, c in zip(
                    table[f"{m}_median"], table[f"{m}_p10"], table[f"{m}_p90"], strict=True
                )
            ]
    lines.append(_md_table(shown))
    return "\n".join(lines) + "\n"


def _md_table(frame: Any) -> str:
    if not len(frame):
        return "(none)"
    cols = list(frame.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in frame.itertuples(index=False):
        out.append(
            "| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |"
        )
    return "\n".join(out)


def write_report(
    frame: Any,
    out: str | Path,
    metric: str = "iae",
    x: str | None = None,
    y: str | None = None,
    summary_md: bool = True,
) -> dict[str, Path]:
    """Write ``heatmap.png``, ``pareto_effort.png`` (``metric`` vs thrust TV),
    ``pareto_compute.png`` (vs median compute time) and, with ``summary_md``, ``summary.md``
    into the folder ``out``. Returns the paths."""
    import matplotlib.pyplot as plt

    if not len(frame):
        raise ProblemError("results: no rows to plot")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    for name, fig in (
        ("heatmap", heatmap(frame, x, y, metric)),
        ("pareto_effort", pareto(frame, metric, "thrust_tv")),
        ("pareto_compute", pareto(frame, metric, "compute_median_us")),
    ):
        paths[name] = out / f"{name}.png"
        fig.savefig(paths[name], dpi=110)
        plt.close(fig)
    if summary_md:
        paths["summary"] = out / "summary.md"
        paths["summary"].write_text(markdown(frame, metric))
    return paths
