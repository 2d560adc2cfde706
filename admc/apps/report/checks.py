""":func:`admc.apps.report.write_report`'s argument checks, all before any work: a wrong type
is an :class:`~admc.exceptions.InputTypeError`, a value out of range a
:class:`~admc.exceptions.ProblemError`, each naming the argument."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ...exceptions import InputTypeError, ProblemError


def integer(name: str, value: Any, low: int) -> int:
    """An ``int`` (not a bool, not a string) ``≥ low``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputTypeError(f"{name}: expected an integer >= {low}, got {value!r}")
    if value < low:
        raise ProblemError(f"{name}: must be >= {low}, got {value!r}")
    return int(value)


def positive(name: str, value: Any) -> float:
    """A finite real number ``> 0``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputTypeError(f"{name}: expected a real number > 0, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ProblemError(f"{name}: must be finite and > 0, got {value!r}")
    return v


def sequence(name: str, value: Any, what: str) -> list[Any]:
    """A list, tuple or other sequence — not a string or a path, whose characters or parts a
    loop would iterate — with at least one element."""
    if isinstance(value, str | bytes | os.PathLike) or not isinstance(value, Sequence):
        raise InputTypeError(f"{name}: expected a list of {what}, got {value!r}")
    return list(value)


def out_path(value: Any) -> Path:
    """The output folder: a ``str`` or path-like."""
    if not isinstance(value, str | os.PathLike):
        raise InputTypeError(f"out: expected a folder path (str or Path), got {value!r}")
    if str(value) == "":
        raise ProblemError("out: is empty; name a folder")
    return Path(value)


def check(
    out: Any,
    seeds: Any,
    progress: Any,
    trace_seed: Any,
    stat_cases: Any,
    t_end_fine: Any,
    bench_steps: Any,
    bench_horizons: Any,
    heatmap_p: Any,
    heatmap_r: Any,
    margins_n_freq: Any,
    margins: Any,
    workers: Any,
    studies: Any,
) -> tuple[str, ...] | None:
    """Every argument of :func:`write_report` checked; returns ``stat_cases`` as a tuple."""
    from ...sim.scenarios import SCENARIOS

    out_path(out)
    integer("seeds", seeds, 1)
    if progress is not None and not isinstance(progress, Callable):  # type: ignore[arg-type]
        raise InputTypeError(f"progress: expected a callable or None, got {progress!r}")
    integer("trace_seed", trace_seed, 0)
    cases = None
    if stat_cases is not None:
        cases = tuple(sequence("stat_cases", stat_cases, "case names"))
        if not cases:
            raise ProblemError("stat_cases: is empty; give at least one case or None (all)")
        for c in cases:
            if not isinstance(c, str) or c not in SCENARIOS:
                raise ProblemError(
                    f"stat_cases: unknown case {c!r}; known: {', '.join(sorted(SCENARIOS))}"
                )
    positive("t_end_fine", t_end_fine)
    integer("bench_steps", bench_steps, 1)
    pairs = sequence("bench_horizons", bench_horizons, "(p, c) pairs")
    if not pairs:
        raise ProblemError("bench_horizons: is empty; give at least one (p, c) pair")
    for pc in pairs:
        if isinstance(pc, str) or not isinstance(pc, Sequence) or len(pc) != 2:
            raise InputTypeError(f"bench_horizons: expected (p, c) pairs, got {pc!r}")
        p = integer("bench_horizons: p", pc[0], 1)
        c = integer("bench_horizons: c", pc[1], 1)
        if c > p:
            raise ProblemError(f"bench_horizons: c must be <= p, got {pc!r}")
    ps = sequence("heatmap_p", heatmap_p, "horizons")
    rs = sequence("heatmap_r", heatmap_r, "move weights")
    for name, xs in (("heatmap_p", ps), ("heatmap_r", rs)):
        if not xs:
            raise ProblemError(f"{name}: is empty")
    for p in ps:
        integer("heatmap_p", p, 1)
    for r in rs:
        positive("heatmap_r", r)
    integer("margins_n_freq", margins_n_freq, 10)
    if not isinstance(margins, bool):
        raise InputTypeError(f"margins: expected True or False, got {margins!r}")
    if workers is not None:
        integer("workers", workers, 1)
    for s in sequence("studies", studies, "result files"):
        if not isinstance(s, str | os.PathLike):
            raise InputTypeError(f"studies: expected file paths, got {s!r}")
    return cases
