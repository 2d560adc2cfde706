"""A study's results: a DataFrame, per-point summaries over replicates, figures, a report.

Compute, return data, then plot (python-control's pattern): :func:`summary` returns the
medians and 10-90 % ranges per grid point and scenario; :func:`heatmap` and :func:`pareto`
return matplotlib figures (Agg, never shown); :func:`write_report` writes them with a markdown
summary.
"""

from __future__ import annotations

import io
import os
from collections.abc import Callable, Collection, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..._validate import boolean, choice, describe
from ...exceptions import InputTypeError, ProblemError
from .schema import IDENTITY, METRICS, OUTCOME
from .store import StudyFileWarning, check_file_path, read


def load(
    path: str | Path,
    keys: Collection[str] | None = None,
    *,
    study: str | None = None,
    generation: str | None = None,
    all_studies: bool = False,
    all_generations: bool = False,
    bad_lines: str = "error",
    notify: Callable[[str], None] | None = None,
) -> Any:
    """The rows of one study and one generation in a result file, as a
    :class:`pandas.DataFrame` (the last row of a key wins).

    Parameters
    ----------
    path
        A result CSV, or a study TOML file (then its default result file,
        ``results/<name>.csv``, restricted to the study's current runs).
    keys
        Keep only these run keys (a collection of strings); then ``study`` and ``generation``
        are not applied.
    study
        The study (name) to keep; default: the study of the file's last row. A file of several
        studies is never pooled unless ``all_studies``.
    generation
        The definition hash (:attr:`Study.definition`, or a prefix) to keep; default: each
        kept study's latest (that of its last row). Rows of earlier definitions (an edited
        ``t_end``...) are kept only with ``all_generations``.
    all_studies, all_generations
        Pool every study / every generation instead.
    bad_lines
        ``"error"``: a line that is not a row of the writer (a hand-edited key, a note, a
        metric that is not a number) is a :class:`~admc.ProblemError` with its number;
        ``"skip"``: it is set aside and said so.
    notify
        Told, one line each, what was set aside and why (other studies, other generations, bad
        lines, an incomplete last line); default :class:`~admc.apps.study.store.StudyFileWarning`.
        The same lines are in ``frame.attrs["set_aside"]``.
    """
    import pandas as pd

    path = _file_path("path", path)
    if keys is not None:
        keys = _keys(keys)
    all_studies = boolean("all_studies", all_studies)
    all_generations = boolean("all_generations", all_generations)
    bad_lines = choice("bad_lines", bad_lines, ("error", "skip"))
    if study is not None and not isinstance(study, str):
        raise InputTypeError(f"study: expected a study name (str), got {describe(study)}")
    if generation is not None and not isinstance(generation, str):
        raise InputTypeError(
            f"generation: expected a definition hash (str), got {describe(generation)}"
        )
    if path.suffix == ".toml":
        from .spec import load_study

        declared = load_study(path)
        keys = {r.key for r in declared.runs()} if keys is None else keys
        path = Path("results") / f"{declared.name}.csv"
    if path.is_dir():
        raise ProblemError(f"path: {path} is a folder; expected a result CSV or a study TOML")
    check_file_path(path, "path", reading=True)
    if not path.exists():
        raise ProblemError(f"path: {path} does not exist (run the study first)")
    found = read(path, "path")
    if not found.header:
        raise ProblemError(f"path: {path} is empty (no header line)")
    notes: list[str] = []
    if found.bad:
        if bad_lines == "error":
            raise found.corrupt(path, what="path", hint="or load(..., bad_lines='skip')")
        notes += [f"{path} {b}: set aside" for b in found.bad[:20]]
        if len(found.bad) > 20:
            notes.append(f"{path}: {len(found.bad) - 20} more bad lines set aside")
    if found.tail is not None:
        notes.append(
            f"{path} {found.tail}: left out (a row being written, or an interrupted write)"
        )
    text = b"\n".join([found.head, *found.raw, b""]).decode("utf-8")
    text_cols = {c: str for c in ("key", "study", "definition", "error") if c in found.header}
    frame = pd.read_csv(io.StringIO(text), keep_default_na=True, dtype=text_cols)
    frame = frame.drop_duplicates("key", keep="last")
    if "error" in frame:
        frame["error"] = frame["error"].astype(object).fillna("").astype(str)  # "" not NaN
    if keys is not None:
        frame = frame[frame["key"].isin(keys)]
    else:
        frame = _one_study(frame, path, study, generation, all_studies, all_generations, notes)
    frame = frame.reset_index(drop=True)
    frame.attrs["set_aside"] = list(notes)
    tell = notify if notify is not None else _warn
    for note in notes:
        tell(note)
    return frame


def _warn(text: str) -> None:
    import warnings

    warnings.warn(text, StudyFileWarning, stacklevel=3)


def _file_path(name: str, value: Any) -> Path:
    if isinstance(value, bytes) or not isinstance(value, str | os.PathLike):
        raise InputTypeError(
            f"{name}: expected a file path (str or os.PathLike), got {describe(value)}"
        )
    if not str(value):
        raise ProblemError(f"{name}: an empty path")
    if "\x00" in str(value):
        raise ProblemError(f"{name}: a path with a NUL character")
    return Path(value)


def _keys(keys: Any) -> set[str]:
    if isinstance(keys, str | bytes) or not isinstance(keys, Collection):
        raise InputTypeError(
            f"keys: expected a collection of run keys (strings), got {describe(keys)}"
        )
    bad = [k for k in keys if not isinstance(k, str)]
    if bad:
        raise InputTypeError(f"keys: run keys are strings, got {describe(bad[0])}")
    return set(keys)


def _counts(frame: Any, column: str) -> str:
    counts = frame[column].value_counts(sort=False)
    return ", ".join(f"{k} ({v} rows)" for k, v in counts.items())


def _one_study(
    frame: Any,
    path: Path,
    study: str | None,
    generation: str | None,
    all_studies: bool,
    all_generations: bool,
    notes: list[str],
) -> Any:
    """``frame`` cut to one study and one generation (see :func:`load`), ``notes`` told why."""
    if not len(frame):
        return frame
    if study is not None:
        if not (frame["study"] == study).any():
            raise ProblemError(
                f"study: no rows of {study!r} in {path} (it holds {_counts(frame, 'study')})"
            )
        all_studies = False
    elif not all_studies:
        study = str(frame["study"].iloc[-1])
    if not all_studies:
        other = frame[frame["study"] != study]
        if len(other):
            notes.append(
                f"{path}: set aside {len(other)} rows of other studies: {_counts(other, 'study')} "
                f"(kept {study!r}, the last row's; choose with study= / --name, pool with "
                "all_studies=True / --all-studies)"
            )
        frame = frame[frame["study"] == study]
    if "definition" not in frame or all_generations:
        return frame
    if generation is not None:
        chosen = frame["definition"].astype(str).str.startswith(generation)
        if not chosen.any():
            raise ProblemError(
                f"generation: no rows of definition {generation!r} in {path} (it holds "
                f"{_counts(frame, 'definition')})"
            )
    else:
        last = frame.groupby("study", sort=False)["definition"].last()
        chosen = frame["definition"] == frame["study"].map(last)
    other = frame[~chosen]
    if len(other):
        notes.append(
            f"{path}: set aside {len(other)} rows of other generations (an edited definition): "
            f"{_counts(other, 'definition')} (kept the latest; choose with generation= / "
            "--generation, keep all with all_generations=True / --all-generations)"
        )
    return frame[chosen]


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

    _check_frame(frame)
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


def _check_frame(frame: Any) -> None:
    import pandas as pd

    if not isinstance(frame, pd.DataFrame):
        raise InputTypeError(
            f"frame: expected the DataFrame of admc.study.load, got {describe(frame)}"
        )
    missing = [c for c in ("key", "study", "scenario", "status") if c not in frame.columns]
    if missing:
        raise ProblemError(f"frame: not a study's result frame (no {', '.join(missing)} column)")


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

    _check_frame(frame)
    out = _file_path("out", out)
    if out.exists() and not out.is_dir():
        raise ProblemError(f"out: {out} exists and is not a folder")
    for name, value in (("metric", metric), ("x", x), ("y", y)):
        if value is not None and not isinstance(value, str):
            raise InputTypeError(f"{name}: expected a column name (str), got {describe(value)}")
    summary_md = boolean("summary_md", summary_md)
    if not len(frame):
        raise ProblemError("results: no rows to plot")
    _check_metric(frame, metric)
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
