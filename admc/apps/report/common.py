"""What every section of the report shares: the build's state (:class:`Build`), the output
folder, the number format of metrics.json and the fields of a verdict."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ...exceptions import ProblemError

Progress = Callable[[str, int, int], None]

#: Significant digits of every float in metrics.json.
DIGITS = 6
#: The paper's sampling time: the per-step budget (s).
BUDGET_S = 0.025
#: Two altitude traces closer than this at every sample (m) are "the same" to a reader: drawn
#: so that both show, and named in the summary.
SAME_M = 0.005
#: Trace columns that are wall-clock timings (machine noise): kept out of metrics.json.
TIMING_KEYS = ("compute_median_us", "compute_p99_us", "compute_max_us", "deadline_misses")


@dataclass
class Build:
    """One report being built: its folder, the caller's progress callback, and what the sections
    add to metrics.json (``metrics``), timings.csv (``timings``) and the page (``figs``: figure
    key → path relative to the folder)."""

    root: Path
    progress: Progress | None
    metrics: dict[str, Any]
    timings: list[dict[str, Any]] = field(default_factory=list)
    figs: dict[str, str] = field(default_factory=dict)

    def tick(self, stage: str, done: int, total: int) -> None:
        """``progress(stage, done, total)`` if the caller gave one."""
        if self.progress is not None:
            self.progress(stage, done, total)


def prepare(out: str | Path) -> Path:
    """The output folder, created if needed; :class:`ProblemError` if it cannot be used."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ProblemError(f"out: {str(path)!r} is an existing file, not a folder")
    try:
        for sub in ("", "fig", "traces"):
            (path / sub).mkdir(parents=True, exist_ok=True)
        probe = path / ".admc-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ProblemError(f"out: cannot write to {str(path)!r} ({err.strerror or err})") from err
    return path


def clean(x: Any) -> Any:
    """Plain JSON data: floats to ``DIGITS`` significant digits, NaN to null, ±inf to a string."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return [clean(v) for v in x.tolist()]
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return float(f"{v:.{DIGITS}g}")
    return x


def records(df: Any, drop: Sequence[str] = TIMING_KEYS) -> list[dict[str, Any]]:
    """The rows of ``df`` as dicts, without the wall-clock columns ``drop``."""
    return [{k: v for k, v in row.items() if k not in drop} for row in df.to_dict(orient="records")]


def verdict(
    figure: str,
    claim: str,
    measured: str,
    level: str,
    detail: str = "",
    why: str = "",
    kind: str = "paper",
) -> dict[str, str]:
    """One figure's verdict: the claim, what this run measured, the level (one of
    :data:`.rules.LEVELS`, computed by a rule of :mod:`.rules`), a short qualifier, and why.

    ``kind``: ``"paper"`` (the paper's own statement) or ``"target"`` (a target or question
    beyond the paper: the issues' targets, the seed statistics, the margins).
    """
    from .rules import LEVELS

    if level not in LEVELS:
        raise ProblemError(f"level: must be one of {LEVELS}, got {level!r}")
    if kind not in ("paper", "target"):
        raise ProblemError(f"kind: must be 'paper' or 'target', got {kind!r}")
    text = f"{level}: {detail}" if detail else level
    return {
        "figure": figure,
        "claim": claim,
        "measured": measured,
        "level": level,
        "verdict": text,
        "why": why,
        "kind": kind,
    }
