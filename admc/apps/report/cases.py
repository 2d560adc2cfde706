"""The report's §4 cases section: Figs 7-10 (ramp, sinusoid, disturbance, noise) and the plant
changes the paper leaves out (payload +30/+50 %, thrust loss, gust), PID vs DMC vs ADMC on each
(:func:`admc.apps.paper.section4`): one verdict, one table and one figure per case."""

from __future__ import annotations

import html
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from . import rules
from .common import Build, records, verdict
from .figures import case_figure
from .html import figure, table, verdict_box

#: The recovery band while the event acts (m): back within ±2 cm of the set-point.
BAND_M = 0.02
#: Overshoot and settling mean something for a step reference only.
STEP_REFERENCES = ("step",)
#: The paper's words per figure (Chikasha & Dube 2017, §4).
PAPER_SAYS = {
    "ramp": "“ADMC achieves superior reference tracking, especially even as the reference "
    "trajectory becomes more complex” (Figs 7-8, PID vs ADMC).",
    "disturbance": "“The DMC controller is more rapid in disturbance compensation than PID, "
    "but not as rapid as the ADMC controller” (Fig. 9).",
    "noise": "“The PID response is affected more by noise than ADMC, as shown in Fig. 10 "
    "where vibrations occur with greater amplitude for PID.”",
}


def while_acting(
    t: np.ndarray, h: np.ndarray, h_sp: np.ndarray, window: tuple[float, float], band: float
) -> tuple[float, float]:
    """Rejection measured while the event acts, on the samples ``window[0] ≤ t < window[1]``:
    the time from the onset after which ``|h − h_sp| ≤ band`` holds to the window's end
    (0 if it never leaves, ``inf`` if it is outside at the window's last sample), and the peak
    sag ``max(h_sp − h, 0)`` over the window (m)."""
    inside = (t >= window[0]) & (t < window[1])
    tw, dev = t[inside], h[inside] - h_sp[inside]
    if tw.size < 2:
        return math.nan, math.nan
    out = np.flatnonzero(np.abs(dev) > band)
    if out.size == 0:
        back = 0.0
    elif out[-1] == dev.size - 1:
        back = math.inf
    else:
        j = int(out[-1])
        edge = math.copysign(band, dev[j])
        back = float(tw[j] + (dev[j] - edge) / (dev[j] - dev[j + 1]) * (tw[j + 1] - tw[j]))
        back -= window[0]
    return back, float(max(0.0, np.max(-dev)))


def max_gap(a: Any, b: Any) -> float:
    """The largest altitude difference between two traces of the same run length (m)."""
    return float(np.max(np.abs(a.altitude - b.altitude)))


def run(b: Build, seed: int) -> tuple[Any, dict[tuple[str, str], Any]]:
    """Every case with every controller: the metrics table (with the rejection while the event
    acts, :func:`while_acting`) and the traces by (case, controller)."""
    from ...sim.scenarios import SCENARIOS
    from .. import paper

    s4_traces: dict[tuple[str, str], Any] = {}
    s4 = paper.section4(
        seed=seed, traces=s4_traces, progress=lambda d, t: b.tick("section 4", d, t)
    )
    back, sag, share = [], [], []
    for r in s4.itertuples():
        sc = SCENARIOS[r.case]
        tr = s4_traces[(r.case, r.controller)]
        window = paper._event_window(sc)
        if window is None:
            back.append(math.nan)
            sag.append(math.nan)
        else:
            x = while_acting(tr.t, tr.altitude, tr.setpoint, window, BAND_M)
            back.append(x[0])
            sag.append(x[1])
        share.append(du_limit_share(tr) if r.controller != "PID" else math.nan)
    # the supervisor's switches counted on its mode trace (independent of the controller's
    # own switch_times, which Cascade.switch_times reports)
    s4["switches"] = [mode_changes(s4_traces[(r.case, r.controller)]) for r in s4.itertuples()]
    s4["back_in_band_s"] = back
    s4["peak_sag"] = sag
    s4["du_on_limit_share"] = share
    steps = s4.case.map(lambda c: SCENARIOS[c].reference in STEP_REFERENCES)
    s4.loc[~steps, ["overshoot", "settling_time"]] = math.nan
    b.metrics["section4"] = records(s4)
    b.metrics["admc_minus_dmc"] = {
        case: max_gap(s4_traces[(case, "ADMC")], s4_traces[(case, "DMC")]) for case in paper.CASES
    }
    return s4, s4_traces


def mode_changes(tr: Any) -> int:
    """How often the supervisor's mode changes along the trace (0 without a mode)."""
    if "mode" not in tr.extra:
        return 0
    mode = np.asarray(tr.extra["mode"])
    return int(np.count_nonzero(mode[1:] != mode[:-1]))


def du_limit_share(tr: Any) -> float:
    """The share of steps whose command move Δu sits on the default move box (±0.05 m)."""
    from ...sim.loops import DEFAULT_COMMAND_LIMITS

    du_max = DEFAULT_COMMAND_LIMITS["du_rate"] * float(tr.dt)
    du = np.diff(tr.command)
    return float(np.mean(np.abs(du) >= du_max * (1 - 1e-9)))


def judge(s4_table: Any, dt: float = 0.025) -> dict[str, dict[str, str]]:
    """Each case's claim beside the same numbers as its table (rules: :mod:`.rules`)."""
    s4 = {(r["case"], r["controller"]): r for r in s4_table.to_dict(orient="records")}

    def iae(case: str, name: str) -> float:
        return float(s4[(case, name)]["iae"])

    out: dict[str, dict[str, str]] = {}
    for case, fig in (("ramp", "Fig. 7"), ("sinusoid", "Fig. 8")):
        p, a = iae(case, "PID"), iae(case, "ADMC")
        out[case] = verdict(
            fig,
            PAPER_SAYS["ramp"],
            f"IAE PID {p:.3g}, DMC {iae(case, 'DMC'):.3g}, ADMC {a:.3g} m·s "
            f"(ADMC/PID = {a / p:.2f}).",
            rules.lower(a, p),
            "",
            "DMC and ADMC see the next p set-points (simulate's preview); without disturbance "
            "the ADMC's supervisor stays nominal.",
        )
    back = {n: float(s4[("disturbance", n)]["back_in_band_s"]) for n in ("ADMC", "DMC", "PID")}
    sag = {n: float(s4[("disturbance", n)]["peak_sag"]) for n in ("ADMC", "DMC", "PID")}
    out["disturbance"] = verdict(
        "Fig. 9",
        PAPER_SAYS["disturbance"],
        "while the force acts, back within ±2 cm after: "
        + ", ".join(f"{n} {_secs(back[n])}" for n in ("PID", "DMC", "ADMC"))
        + "; peak sag "
        + ", ".join(f"{n} {sag[n] * 100:.1f} cm" for n in ("PID", "DMC", "ADMC"))
        + " (noise free).",
        rules.faster_chain([back["ADMC"], back["DMC"], back["PID"]], tie=dt),
        _order(back),
        "The ADMC declares σ_y = 2 cm here, so its filter is slower than a noise-free case "
        "needs; the benchmark at matched noise is docs/adaptive_benchmark.md.",
    )
    sp, sa = s4[("noise", "PID")], s4[("noise", "ADMC")]
    alt_ok = sa["altitude_std_tail"] < sp["altitude_std_tail"]
    tv_ok = sa["thrust_tv"] < sp["thrust_tv"]
    out["noise"] = verdict(
        "Fig. 10",
        PAPER_SAYS["noise"],
        f"altitude std over the last 5 s: PID {sp['altitude_std_tail']:.3g} m, ADMC "
        f"{sa['altitude_std_tail']:.3g} m; thrust total variation PID {sp['thrust_tv']:.4g} N, "
        f"ADMC {sa['thrust_tv']:.4g} N.",
        rules.all_of([alt_ok, tv_ok]),
        ""
        if alt_ok == tv_ok
        else ("the altitude, not the thrust" if alt_ok else "the thrust, not the altitude"),
        "The PID differentiates the noise in every cascade. The ADMC's command move sits on "
        f"its ±0.05 m box on {sa['du_on_limit_share']:.0%} of the steps.",
    )
    for case in ("payload", "payload50", "thrust_loss", "gust"):
        d, a = iae(case, "DMC"), iae(case, "ADMC")
        out[case] = verdict(
            "not in the paper",
            "Issue target, noise free (this run's §4 case): ADMC's IAE at most 0.5× DMC's "
            "when the plant changes (with sensor noise: the benchmark row).",
            f"IAE PID {iae(case, 'PID'):.3g}, DMC {d:.3g}, ADMC {a:.3g} m·s "
            f"(ADMC/DMC = {a / d:.2f}).",
            rules.ratio_target(a / d, 0.5),
            "",
            "The force estimate lags the change (the filter is tuned for 2 cm of noise) and "
            "the thrust has a limited reserve; the oracle that knows the truth reaches "
            "0.05-0.45 of DMC (docs/adaptive.md, the benchmark).",
            kind="target",
        )
    return out


def _secs(t: float) -> str:
    return f"{t:.2f} s" if math.isfinite(t) else "not while it acts"


def _order(back: dict[str, float]) -> str:
    """The controllers from the quickest back within the band to the slowest."""
    names = sorted(back, key=lambda n: (rules._value(back[n]), n))
    return "order " + " < ".join(names)


def draw(
    b: Build,
    s4_traces: dict[tuple[str, str], Any],
    seed_bands: dict[str, Any],
    n_seeds: int,
    drawn: Callable[[], None],
) -> None:
    """One figure per case into fig/, the event window shaded, the seed bands (10-90 % over
    ``n_seeds`` seeds, :mod:`.bands`) behind the random cases' traces; ``drawn()`` after
    each."""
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
            seed_bands.get(case),
            n_seeds,
        )
        b.figs[case] = f"fig/case_{case}.png"
        drawn()


def section(s4: Any, verdicts: dict[str, dict[str, str]], figs: dict[str, str]) -> list[str]:
    """The section's HTML: per case its verdict, its metrics table and its figure."""
    from ..paper import CASES, FIGURE_OF

    parts = ["<h2 id='cases'>Figs 7-10 and the plant changes the paper leaves out</h2>"]
    parts.append(
        "<p>Each figure: altitude over the set-point, with the 10-90 % band over the seeds "
        "behind the seed-1 line where the case is random (noise, gust); thrust with its limits "
        "(0 and T<sub>max</sub>, dotted), then zoomed about hover; the ADMC supervisor's mode "
        "with the force estimate F̂ (grey) and the true force (grey dotted), on an axis at "
        "least ±0.5 N wide so that round-off stays flat; the cascades' command moves Δu with "
        "the default ±0.05 m box and the share of steps on it. Grey band: the event window. "
        "A trace within 5 mm of another at every sample is drawn dashed over it, its legend "
        "saying so.</p><p>Table: overshoot and settling for step references only; “back "
        "within ±2 cm while it acts” is the time from the onset after which |h − h<sub>sp"
        "</sub>| ≤ 2 cm holds to the end of the event (“never”: still outside when it ends), "
        "the peak sag the largest h<sub>sp</sub> − h meanwhile; switches: changes of the "
        "ADMC's mode along its trace.</p>"
    )
    cols = ["controller", "iae", "overshoot", "settling_time", "back_in_band_s", "peak_sag"]
    cols += ["altitude_std_tail", "thrust_tv", "du_on_limit_share", "switches"]
    heads = ["controller", "IAE (m·s)", "overshoot (%)", "settling (s)"]
    heads += ["back within ±2 cm while it acts (s)", "peak sag (m)", "alt. std last 5 s (m)"]
    heads += ["thrust TV (N)", "Δu on its box (share)", "switches"]
    for case in CASES:
        parts.append(f"<h3 id='case-{case}'>{html.escape(case)} ({FIGURE_OF[case]})</h3>")
        parts.append(verdict_box(verdicts[case]))
        parts.append(table(s4[s4.case == case].to_dict(orient="records"), cols, heads))
        parts.append(figure(figs[case], f"{case} traces"))
    return parts
