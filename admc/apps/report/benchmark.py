"""The report's adaptive-benchmark section (issue 15, not in the paper): the committed
studies/results/adaptive_benchmark.csv (``admc bench cases``) summarised by
:func:`admc.apps.bench.cases.summary`, one table per group (the plant changes, the sensor
faults) with the noise levels as column groups. The file is read, never rerun: its numbers are
the committed benchmark's, not this build's."""

from __future__ import annotations

import csv
import html
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .common import records

#: The id of the section on the page.
ANCHOR = "adaptive-benchmark"
#: The summary's columns the section shows (and metrics.json keeps).
COLUMNS = (
    "group",
    "case",
    "noise",
    "controller",
    "runs",
    "vs_dmc0",
    "vs_dmc0_worst",
    "peak",
    "peak_worst",
    "back_5cm",
    "back_5cm_worst",
    "limit_share",
    "oscillating",
)
#: The headings of each noise level's column group.
HEADS = ("IAE/DMC₀", "peak cm", "back s", "limit %", "osc.")


def _groups() -> tuple[tuple[str, str, tuple[str, ...]], ...]:
    from ...sim.scenarios import PLANT_CHANGE_CASES, SENSOR_FAULT_CASES

    return (
        ("plant change", "Plant changes", PLANT_CHANGE_CASES),
        ("sensor fault", "Sensor faults", SENSOR_FAULT_CASES),
    )


#: The groups shown: (the CSV's group, the heading, its cases in the page's order).
GROUPS = _groups()


@dataclass(frozen=True)
class Benchmark:
    """The committed benchmark as the report shows it.

    Attributes
    ----------
    source
        The file, as the page names it (``studies/results/...`` for the committed one).
    runs
        Rows of the file (one run each).
    seeds
        The seeds in the file, sorted.
    not_ok
        Rows whose ``status`` is not ``ok`` (a diverged or failed run; the summary keeps them).
    table
        :func:`admc.apps.bench.cases.summary` of the rows (a DataFrame, every group).
    """

    source: str
    runs: int
    seeds: tuple[int, ...]
    not_ok: int
    table: Any


def read(path: Path | None) -> Benchmark | None:
    """The benchmark CSV at ``path`` (:func:`.summary.benchmark_path`) and its summary;
    ``None`` without a file."""
    if path is None:
        return None
    from ..bench import cases as bench
    from .summary import BENCHMARK

    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    committed = path.as_posix().endswith(BENCHMARK.as_posix())
    return Benchmark(
        source=BENCHMARK.as_posix() if committed else path.name,
        runs=len(rows),
        seeds=tuple(sorted({int(r["seed"]) for r in rows})),
        not_ok=sum(r["status"].strip() != "ok" for r in rows),
        table=bench.summary(rows),
    )


def metrics(bench: Benchmark | None) -> dict[str, Any] | None:
    """metrics.json's ``benchmark``: where the numbers come from and the rows the section
    shows; ``None`` without a file."""
    if bench is None:
        return None
    shown = bench.table[bench.table.group.isin([g for g, _, _ in GROUPS])]
    return {
        "source": bench.source,
        "runs": bench.runs,
        "seeds": list(bench.seeds),
        "not_ok": bench.not_ok,
        "rows": records(shown[list(COLUMNS)], drop=()),
    }


def _seeds_text(seeds: tuple[int, ...]) -> str:
    """``0-31`` for a contiguous range, else the list."""
    if seeds and list(seeds) == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(str(s) for s in seeds)


def _num(v: float, spec: str) -> str:
    """A number of the table: NaN "—", ±inf "∞"."""
    if math.isnan(v):
        return "—"
    if math.isinf(v):
        return "∞" if v > 0 else "−∞"
    return format(v, spec)


def _pair(median: float, worst: float, runs: int, spec: str) -> str:
    """``median (worst)``, the worst seed smaller; the median alone for a single run (it has
    no worst seed)."""
    if runs <= 1:
        return _num(median, spec)
    return f"{_num(median, spec)} <small>({_num(worst, spec)})</small>"


def cells(r: Any) -> list[str]:
    """One noise level's cells of a row of the summary: the IAE ratio to DMC₀, median (worst
    seed); the peak in cm, median (worst); the time back within ±5 cm, median (worst); the
    median share of samples on a thrust limit in %; the oscillating runs of the runs."""
    runs = int(r.runs)
    return [
        _pair(r.vs_dmc0, r.vs_dmc0_worst, runs, ".2f"),
        _pair(r.peak * 100, r.peak_worst * 100, runs, ".1f"),
        _pair(r.back_5cm, r.back_5cm_worst, runs, ".1f"),
        _num(r.limit_share * 100, ".1f"),
        f"{int(r.oscillating)}/{runs}",
    ]


def group_table(part: Any, order: tuple[str, ...]) -> str:
    """One group's rows of the summary as a table: per case (in ``order``, a heading row), a
    row per controller (in :data:`admc.apps.bench.cases.CONTROLLERS`' order, the ADMC's
    shaded), the noise levels as column groups; a controller not run at a noise level has
    dashes there."""
    from ..bench.cases import CONTROLLERS

    noises = sorted(set(part.noise))
    by_key = {(r.case, r.noise, r.controller): r for r in part.itertuples()}
    present = set(part.case)
    cases = [c for c in order if c in present] + sorted(present - set(order))
    names = [c for c in CONTROLLERS if c in set(part.controller)]
    names += sorted(set(part.controller) - set(names))
    head = (
        "<tr><th rowspan='2'>controller</th>"
        + "".join(f"<th colspan='{len(HEADS)}'>noise {n * 100:g} cm</th>" for n in noises)
        + "</tr><tr>"
        + "".join(f"<th>{html.escape(h)}</th>" for _ in noises for h in HEADS)
        + "</tr>"
    )
    body = []
    width = 1 + len(HEADS) * len(noises)
    for case in cases:
        body.append(f"<tr class='case'><th colspan='{width}'>{html.escape(case)}</th></tr>")
        for name in names:
            cls = " class='admc'" if name == "ADMC" else ""
            row = [f"<tr{cls}><td>{html.escape(name)}</td>"]
            for n in noises:
                r = by_key.get((case, n, name))
                row += [f"<td>{c}</td>" for c in (cells(r) if r is not None else ["—"] * 5)]
            body.append("".join(row) + "</tr>")
    return f"<table class='bench'><thead>{head}</thead><tbody>{''.join(body)}</tbody></table>"


def section(bench: Benchmark | None) -> list[str]:
    """The section's HTML: where the numbers come from, then a table per group; without the
    file, a paragraph saying so."""
    parts = [f"<h2 id='{ANCHOR}'>The adaptive benchmark (the committed CSV, not this run)</h2>"]
    if bench is None:
        parts.append(
            "<p>studies/results/adaptive_benchmark.csv was not found beside this admc (an "
            "installed copy without the checkout), so this build shows no benchmark table. "
            "<code>admc bench cases --seeds 32 --csv studies/results/adaptive_benchmark.csv"
            "</code> writes it; docs/adaptive_benchmark.md prints the committed one.</p>"
        )
        return parts
    fails = f"{bench.not_ok} of them not <code>ok</code>: diverged or failed, and kept"
    parts.append(
        f"<p><b>Not recomputed by this report.</b> Read from <code>{html.escape(bench.source)}"
        f"</code>: {bench.runs:,} runs of <code>admc bench cases</code> (seeds "
        f"{_seeds_text(bench.seeds)}; a noise-free case with nothing random in it is run once; "
        f"{fails if bench.not_ok else 'every run ok'}), summarised by "
        "<code>admc.apps.bench.cases.summary</code>. These are the committed benchmark's "
        "numbers whatever this build's settings; <code>admc bench cases</code> reruns it.</p>"
    )
    parts.append(
        "<p>Per case, noise level and controller: <b>IAE/DMC₀</b> the IAE over DMC₀'s in the "
        "same seed, median (worst seed); <b>peak</b> the largest |h − h<sub>sp</sub>| after "
        "the onset, median (worst), in cm; <b>back</b> the time from the onset back within "
        "±5 cm for good, median (worst), in s (never back: the window's length, to the event's "
        "end or 10 s after a fault); <b>limit</b> the median share of samples with the thrust "
        "at 0 or T<sub>max</sub> from 2 s after the onset; <b>osc.</b> the runs flagged "
        "oscillating (the tracking error's std over the last 8 s above 3σ<sub>y</sub> + 1 cm) "
        "of the runs. A single run shows its value alone. Filters declare σ<sub>y</sub> = the "
        "noise, at least 5 mm. The ADMC (shaded) is the default, noise-scheduled adaptation; "
        "DMC+filter the same filter without it; the oracle the filtered DMC told the true "
        "effective mass and force, the floor an estimator cannot beat. The controllers, cases "
        "and metrics: docs/adaptive.md (“The benchmark”); the no-change cases and the ratios "
        "to DMC+filter: docs/adaptive_benchmark.md.</p>"
    )
    for group, title, order in GROUPS:
        part = bench.table[bench.table.group == group]
        parts.append(f"<h3>{title}</h3>")
        if part.empty:
            parts.append(f"<p>No {group} rows in {html.escape(bench.source)}.</p>")
            continue
        parts.append(group_table(part, order))
    return parts


#: The issue's target on the plant changes, as a ratio of the ADMC's IAE to DMC₀'s.
TARGET_RATIO = 0.5


def judge(bench: Benchmark | None) -> dict[str, str] | None:
    """The issue-15 target ("plant changes: ADMC ≤ 0.5× DMC₀ at 0, 1 and 2 cm", medians paired
    per seed) judged on the committed benchmark, one check per plant change and noise level: a
    case or level missing from the file is a check failed (and named), not one left out.
    :data:`~.rules.HOLDS` if every check passes, :data:`~.rules.FAILS` if none does, else
    partly; ``None`` without the file."""
    from ...apps.bench.cases import NOISE_LEVELS
    from ...sim.scenarios import PLANT_CHANGE_CASES
    from . import rules
    from .common import verdict

    if bench is None:
        return None
    t = bench.table
    rows = t[(t.group == "plant change") & (t.controller == "ADMC")]
    met, parts, short = [], [], []
    for noise in NOISE_LEVELS:
        at = rows[rows.noise == noise]
        ratio = dict(zip(at.case, at.vs_dmc0, strict=True))
        ok = [bool(ratio.get(case, math.inf) <= TARGET_RATIO) for case in PLANT_CHANGE_CASES]
        missing = [c for c in PLANT_CHANGE_CASES if c not in ratio]
        met += ok
        text = f"{noise * 100:g} cm: {sum(ok)} of {len(ok)} cases"
        if ratio:
            text += f" ({min(ratio.values()):.2f}-{max(ratio.values()):.2f})"
        if missing:
            text += f", not in the file: {', '.join(missing)}"
        parts.append(text)
        if not all(ok):
            short.append(f"{noise * 100:g} cm")
    return verdict(
        f"not in the paper (seeds {_seeds_text(bench.seeds)}, committed CSV)",
        "Issue target: ADMC's IAE at most 0.5× DMC₀'s on every plant change at 0, 1 and 2 cm "
        "of sensor noise (median over seeds, paired per seed).",
        "ADMC/DMC₀, median per case, range over the cases: " + "; ".join(parts) + ".",
        rules.all_of(met),
        f"not at {' and '.join(short)}" if short and any(met) else "",
        "docs/adaptive.md ('Against the issue's targets') gives each miss's reason and what "
        "would reach it, with the oracle's numbers.",
        kind="target",
    )
