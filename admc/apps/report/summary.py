"""The report's summary, first on the page: the verdict table (the paper's claims apart from
the targets beyond it, the paper's words beside this run's numbers), the three findings a
reader must not miss, links to the sections, and how loaded the machine was."""

from __future__ import annotations

import csv
import html
import math
from pathlib import Path
from typing import Any

from .html import level_tag

#: The committed adaptive benchmark (``admc bench cases``, docs/adaptive_benchmark.md).
BENCHMARK = Path("studies") / "results" / "adaptive_benchmark.csv"
#: Each verdict's section on the page.
ANCHOR = {
    "rls": "rls",
    "ramp": "case-ramp",
    "sinusoid": "case-sinusoid",
    "disturbance": "case-disturbance",
    "noise": "case-noise",
    "payload": "case-payload",
    "payload50": "case-payload50",
    "thrust_loss": "case-thrust_loss",
    "gust": "case-gust",
    "sampling": "sampling",
    "solvers": "solvers",
    "statistics": "stats",
    "margins": "margins",
    "paper_config": "margins",
    "benchmark": "adaptive-benchmark",
}


def benchmark_path() -> Path | None:
    """The committed benchmark CSV: beside the admc package (a checkout), else under the current
    folder (CI runs from the checkout); ``None`` if neither has it."""
    from ... import __file__ as admc_init

    for base in (Path(admc_init).resolve().parents[1], Path.cwd()):
        if (base / BENCHMARK).is_file():
            return base / BENCHMARK
    return None


def benchmark_headline(path: Path | None) -> dict[str, Any] | None:
    """The ADMC on the benchmark's plant changes: per noise level, the median over the cases of
    each case's median IAE ratio to DMC₀ and to DMC + filter, with the range over the cases
    (:func:`admc.apps.bench.cases.summary`); ``None`` without the file."""
    if path is None:
        return None
    from ..bench import cases as bench

    with open(path, newline="", encoding="utf-8") as f:
        return headline(bench.summary(csv.DictReader(f)))


def headline(table: Any) -> dict[str, Any]:
    """:func:`benchmark_headline` from the benchmark's summary ``table``
    (:func:`admc.apps.bench.cases.summary`, as :func:`.benchmark.read` holds it)."""
    part = table[(table.group == "plant change") & (table.controller == "ADMC")]
    out: dict[str, Any] = {
        "cases": sorted(set(part.case)),
        "runs": int(part.runs.sum()),
        "seeds": int(part.runs.max()) if len(part) else 0,
    }
    for key in ("vs_dmc0", "vs_filtered"):
        g = part.groupby("noise")[key]
        out[key] = {
            f"{noise:g}": {
                "median": float(v.median()),
                "min": float(v.min()),
                "max": float(v.max()),
            }
            for noise, v in g
        }
    return out


def findings(metrics: dict[str, Any], benchmark: dict[str, Any] | None) -> list[str]:
    """The three findings, as HTML paragraphs, from the numbers of metrics.json."""
    out = []
    paper = next(
        (r for r in metrics.get("margins", []) if r["controller"].startswith("DMC-paper")), None
    )
    stats = {(r["case"], r["controller"], r["noise"]): r for r in metrics.get("statistics", [])}
    if paper is None:
        out.append(
            "<b>The paper's own configuration</b>: its margins were not computed in this build "
            "(<code>margins=False</code>); see the margins section of a full report."
        )
    else:
        extra = ""
        dp = stats.get(("disturbance", "DMC-paper", 0.0))
        if dp is not None:
            extra = (
                f" In the disturbance case its IAE is {dp['ratio_to_dmc_median']:.1f}× our "
                "DMC's (seed statistics)."
            )
        rho = paper["spectral_radius"]
        unstable = not (isinstance(rho, float | int) and rho < 1)  # "inf" or null: unstable
        rho_text = f"{rho:.3f}" if isinstance(rho, float | int) else str(rho)
        out.append(
            (
                "<b>The paper's own configuration is unstable on this loop.</b> "
                if unstable
                else "<b>The paper's own configuration is stable on this loop.</b> "
            )
            + "DMC on the paper's ARX model (eqs 6-7) with p = c = 5: spectral radius "
            f"{rho_text} ({'≥' if unstable else '<'} 1: the linear closed loop "
            f"{'diverges' if unstable else 'converges'}), phase margin "
            f"{paper['outer_pm_deg']:.1f}° at the command."
            + extra
            + " Every DMC and ADMC result below uses the loop's own step response instead "
            "(<a href='#margins'>margins</a>)."
        )
    out.append(_equal_finding(metrics))
    if benchmark is None:
        out.append(
            "<b>The adaptive benchmark</b>: studies/results/adaptive_benchmark.csv was not found "
            "beside this admc (an installed copy without the checkout)."
        )
    else:

        def rng(key: str, noise: str) -> str:
            v = benchmark[key][noise]
            return f"{v['median']:.2f} ({v['min']:.2f}-{v['max']:.2f})"

        levels = [n for n in ("0", "0.01", "0.02") if n in benchmark["vs_dmc0"]]
        cm = {"0": "0 cm", "0.01": "1 cm", "0.02": "2 cm"}
        out.append(
            "<b>The adaptive benchmark</b> (the committed studies/results/adaptive_benchmark.csv, "
            f"{benchmark['runs']} ADMC runs on {len(benchmark['cases'])} plant changes, "
            f"{benchmark.get('seeds', '?')} seeds; median over the cases of each case's median, "
            "range over the cases): the ADMC's IAE is "
            + ", ".join(f"{rng('vs_dmc0', n)} of DMC₀'s at {cm[n]}" for n in levels)
            + "; against DMC with the same filter it is "
            + ", ".join(f"{rng('vs_filtered', n)} at {cm[n]}" for n in levels)
            + ". With sensor noise most of the gain over DMC₀ is the filter's: above 5 mm "
            "of declared noise the ADMC flies as the filtered DMC until a large mass change "
            "(docs/adaptive.md, 'The noise schedule'; docs/adaptive_benchmark.md; every case "
            "and controller: <a href='#adaptive-benchmark'>the benchmark section</a>)."
        )
    return [f"<li>{p}</li>" for p in out]


def _equal_finding(metrics: dict[str, Any]) -> str:
    """Where the ADMC flies as DMC does in this run (altitude within :data:`.cases.SAME_M`
    at every sample), with its supervisor's switches, and where it does not."""
    from .common import SAME_M

    gaps = dict(metrics.get("admc_minus_dmc", {}))
    gaps |= {
        k.replace("step dt=", "step at dt = ") + " s": v
        for k, v in metrics.get("admc_minus_dmc_sampling", {}).items()
    }
    same = sorted(k for k, v in gaps.items() if v <= SAME_M)
    differ = sorted((k for k in gaps if k not in same), key=lambda k: gaps[k])
    text = "<b>Where the ADMC equals DMC</b> (altitude within 5 mm at every sample): "
    if same:
        text += ", ".join(f"{html.escape(k)} (max |Δh| {gaps[k] * 1000:.1f} mm)" for k in same)
        text += (
            ". There the ADMC's adaptation does not change the outcome: with no disturbance "
            "its supervisor stays nominal and both cascades predict with the same step "
            "response, so a failure of that model (at 1e-4 s, 3,000 samples cover 0.3 s of a "
            "1 s response) is shared; the figures draw DMC dashed over the ADMC there."
        )
    else:
        text += "nowhere in this run."
    if differ:
        lo, hi = gaps[differ[0]], gaps[differ[-1]]
        text += (
            f" Elsewhere they differ by {lo * 100:.1f}-{hi * 100:.1f} cm even where the "
            "supervisor never switches (ramp, sinusoid): the default ADMC is DMC with the "
            "altitude filter (σ_y = 2 cm) and α = 0.7, against DMC's α = 0.9 without it "
            "(<code>admc_loop</code>, docs/adaptive.md)."
        )
    return text


def section(
    verdicts: dict[str, dict[str, str]],
    metrics: dict[str, Any],
    benchmark: dict[str, Any] | None,
    machine: str,
    load: tuple[tuple[float, float, float], tuple[float, float, float]],
) -> list[str]:
    """The summary's HTML."""
    parts = ["<section id='summary'><h2>Summary</h2>"]
    parts.append("<p><b>Three findings not to miss</b></p><ol>")
    parts += findings(metrics, benchmark)
    parts.append("</ol>")
    for kind, title in (
        ("paper", "The paper's claims, against this run"),
        ("target", "Targets and questions beyond the paper"),
    ):
        rows = [(k, v) for k, v in verdicts.items() if v["kind"] == kind]
        if not rows:
            continue
        head = "the paper says" if kind == "paper" else "target"
        parts.append(
            f"<h3>{title}</h3><table class='summary'><thead><tr><th>figure</th><th>{head}</th>"
            "<th>this run</th><th>verdict</th></tr></thead><tbody>"
        )
        for key, v in rows:
            anchor = ANCHOR.get(key, "")
            fig = html.escape(v["figure"])
            name = html.escape(key.replace("_", " "))
            parts.append(
                f"<tr><td><a href='#{anchor}'>{name}</a><br><small>{fig}</small></td>"
                f"<td>{html.escape(v['claim'])}</td><td>{html.escape(v['measured'])}</td>"
                f"<td>{level_tag(v['level'])}"
                + (
                    f"<br><small>{html.escape(v['verdict'])}</small>"
                    if v["verdict"] != v["level"]
                    else ""
                )
                + "</td></tr>"
            )
        parts.append("</tbody></table>")
    parts.append(
        "<p><small>Levels: <b>holds</b> (green), <b>partly</b> (amber), <b>does not hold</b> "
        "(red), each computed from the numbers its section's table shows by a rule written in "
        "docs/report.md (“Verdict rules”; code: admc/apps/report/rules.py).</small></p>"
    )
    (s1, s5, s15), (e1, e5, e15) = load
    parts.append(
        "<p class='timing'>Timings (compute times, backend benchmarks) come from the machine "
        f"named in the header, <i>{html.escape(machine)}</i>, and depend on how loaded it was: "
        f"load average (1, 5, 15 min) {s1:.2f}, {s5:.2f}, {s15:.2f} at the start of this build "
        f"and {e1:.2f}, {e5:.2f}, {e15:.2f} at its end. No verdict uses a timing.</p>"
    )
    parts.append("</section>")
    return parts


def load_average() -> tuple[float, float, float]:
    """``os.getloadavg()``, or NaNs where the OS has none."""
    import os

    try:
        return os.getloadavg()
    except OSError:
        return (math.nan, math.nan, math.nan)
