"""The report's §4 cases section: Figs 7-10 (ramp, sinusoid, disturbance, noise) and the plant
changes the paper leaves out (payload +30/+50 %, thrust loss, gust), PID vs DMC vs ADMC on each
(:func:`admc.apps.paper.section4`): one verdict, one table and one figure per case."""

from __future__ import annotations

import html
from collections.abc import Callable
from typing import Any

from .common import Build, records, verdict
from .figures import case_figure
from .html import figure, table, verdict_box


def run(b: Build, seed: int) -> tuple[Any, dict[tuple[str, str], Any]]:
    """Every case with every controller: the metrics table and the traces by (case, controller)."""
    from .. import paper

    s4_traces: dict[tuple[str, str], Any] = {}
    s4 = paper.section4(
        seed=seed, traces=s4_traces, progress=lambda d, t: b.tick("section 4", d, t)
    )
    b.metrics["section4"] = records(s4)
    return s4, s4_traces


def judge(s4_table: Any) -> dict[str, dict[str, str]]:
    """Each case's claim beside this run's IAE (wording: docs/adaptive.md), keyed by case."""
    s4 = {(r["case"], r["controller"]): r for r in s4_table.to_dict(orient="records")}

    def iae(case: str, name: str) -> float:
        return float(s4[(case, name)]["iae"])

    out: dict[str, dict[str, str]] = {}
    for case, fig in (("ramp", "Fig. 7"), ("sinusoid", "Fig. 8")):
        p, a = iae(case, "PID"), iae(case, "ADMC")
        out[case] = verdict(
            fig,
            f"ADMC tracks the {case} better than PID.",
            f"IAE PID {p:.3g}, DMC {iae(case, 'DMC'):.3g}, ADMC {a:.3g} m·s.",
            "holds" if a < p else "does not hold",
            ""
            if a < p
            else "The PID's set-point zero tracks a ramp well; DMC and ADMC see the ramp's next "
            "p set-points (simulate's preview).",
        )
    p, d, a = (iae("disturbance", n) for n in ("PID", "DMC", "ADMC"))
    out["disturbance"] = verdict(
        "Fig. 9",
        "ADMC rejects a disturbance faster than DMC, DMC faster than PID.",
        f"IAE PID {p:.3g}, DMC {d:.3g}, ADMC {a:.3g} m·s (noise free).",
        "holds" if a < d < p else "does not hold",
        "The ADMC declares σ_y = 2 cm here, so its filter is slower than a noise-free case "
        "needs; the benchmark at matched noise is docs/adaptive_benchmark.md.",
    )
    sp, sa = s4[("noise", "PID")], s4[("noise", "ADMC")]
    alt_ok = sa["altitude_std_tail"] < sp["altitude_std_tail"]
    tv_ok = sa["thrust_tv"] <= sp["thrust_tv"]
    out["noise"] = verdict(
        "Fig. 10",
        "ADMC is less sensitive to measurement noise than PID.",
        f"altitude std over the last 5 s: PID {sp['altitude_std_tail']:.3g} m, ADMC "
        f"{sa['altitude_std_tail']:.3g} m; thrust total variation PID {sp['thrust_tv']:.4g} N, "
        f"ADMC {sa['thrust_tv']:.4g} N.",
        ("holds" if alt_ok and tv_ok else "holds for the altitude, not the thrust")
        if alt_ok
        else "does not hold",
        "The PID differentiates the noise in every cascade.",
    )
    for case in ("payload", "payload50", "thrust_loss", "gust"):
        d, a = iae(case, "DMC"), iae(case, "ADMC")
        out[case] = verdict(
            "not in the paper",
            "Issue target: ADMC's IAE at most 0.5× DMC's when the plant changes.",
            f"IAE PID {iae(case, 'PID'):.3g}, DMC {d:.3g}, ADMC {a:.3g} m·s "
            f"(ADMC/DMC = {a / d:.2f}).",
            "met" if a <= 0.5 * d else ("better than DMC, target not met" if a < d else "not met"),
            "The force estimate lags the change (the filter is tuned for 2 cm of noise) and "
            "the thrust has a limited reserve; the oracle that knows the truth reaches "
            "0.05-0.45 of DMC (docs/adaptive.md, the benchmark).",
        )
    return out


def draw(b: Build, s4_traces: dict[tuple[str, str], Any], drawn: Callable[[], None]) -> None:
    """One figure per case into fig/, the event window shaded; ``drawn()`` after each."""
    from ...models.quadrotor import QuadrotorParams
    from ...sim.loops import DEFAULT_COMMAND_LIMITS
    from ...sim.scenarios import SCENARIOS
    from .. import paper

    params = QuadrotorParams()
    du_default = DEFAULT_COMMAND_LIMITS["du_rate"] * 0.025
    for case in list(paper.CASES):
        trs = {name: s4_traces[(case, name)] for name in paper.CASES[case]}
        title = f"{case} ({paper.FIGURE_OF.get(case, '')}): PID vs DMC vs ADMC"
        case_figure(
            case,
            title,
            trs,
            paper._event_window(SCENARIOS[case]),
            params.max_thrust,
            du_default,
            b.root / "fig" / f"case_{case}.png",
        )
        b.figs[case] = f"fig/case_{case}.png"
        drawn()


def section(s4: Any, verdicts: dict[str, dict[str, str]], figs: dict[str, str]) -> list[str]:
    """The section's HTML: per case its verdict, its metrics table and its figure."""
    from ..paper import CASES, FIGURE_OF

    parts = ["<h2 id='cases'>Figs 7-10 and the plant changes the paper leaves out</h2>"]
    parts.append(
        "<p>Each figure: altitude over the set-point; thrust with its limits (0 and T<sub>max"
        "</sub>, dotted); the ADMC supervisor's mode with the force estimate F̂ (grey) and the "
        "true force (grey dotted); the cascades' command moves Δu with the default ±0.05 m box. "
        "Grey band: the disturbance window.</p>"
    )
    cols = ["controller", "iae", "overshoot", "settling_time", "recovery_time"]
    cols += ["peak_deviation", "altitude_std_tail", "thrust_tv", "switches"]
    heads = ["controller", "IAE (m·s)", "overshoot %", "settling (s)", "recovery (s)"]
    heads += ["peak dev. (m)", "alt. std last 5 s", "thrust TV (N)", "switches"]
    for case in CASES:
        parts.append(f"<h3 id='case-{case}'>{html.escape(case)} ({FIGURE_OF[case]})</h3>")
        parts.append(verdict_box(verdicts[case]))
        parts.append(table(s4[s4.case == case].to_dict(orient="records"), cols, heads))
        parts.append(figure(figs[case], f"{case} traces"))
    return parts
