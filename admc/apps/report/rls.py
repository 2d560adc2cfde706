"""The report's Figs 4-5 section: the RLS estimates against batch least squares for
P(0) = ρI, ρ = 1e6 and 1e4 (:func:`admc.apps.paper.rls_history`, ``rls_convergence``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from . import rules
from .common import Build, verdict
from .figures import rls_figure
from .html import figure, table, verdict_box

#: Figs 4-5: P(0) = ρI.
RLS_RHOS = (1e6, 1e4)
RLS_BAND = 0.05


def run(b: Build) -> tuple[dict[float, dict[str, Any]], list[dict[str, float]]]:
    """The RLS history and its convergence times for each ρ of ``RLS_RHOS``."""
    from .. import paper

    rls_hist, rls_rows = {}, []
    for i, rho in enumerate(RLS_RHOS, start=1):
        h = paper.rls_history(rho)
        rls_hist[rho] = h
        rls_rows.append(paper.rls_convergence(rho, band=RLS_BAND, history=h))
        b.tick("rls", i, len(RLS_RHOS))
    b.metrics["rls_convergence"] = rls_rows
    return rls_hist, rls_rows


PARAMS = ("a1", "a2", "b1")


def final_errors(row: dict[str, float]) -> dict[str, float]:
    """Each parameter's relative distance from batch least squares at the end of the run."""
    return {n: abs(row[n] - row[f"{n}_ref"]) / abs(row[f"{n}_ref"]) for n in PARAMS}


def judge(rls: list[dict[str, float]]) -> dict[str, str]:
    """Figs 4-5's claim beside the times from which each estimate *stays* within the band
    (:func:`.rules.converges_slower`; a first crossing in the transient is no convergence)."""
    r6, r4 = rls
    stay6 = {n: r6[f"settle_{n}_s"] for n in PARAMS}
    stay4 = {n: r4[f"settle_{n}_s"] for n in PARAMS}
    level = rules.converges_slower(stay6, stay4)
    e6, e4 = final_errors(r6), final_errors(r4)

    def times(stay: dict[str, float]) -> str:
        return ", ".join(f"{n} {fmt_s(stay[n])}" for n in PARAMS)

    never = [
        f"{n} (ρ = {rho})"
        for rho, st in (("1e6", stay6), ("1e4", stay4))
        for n in PARAMS
        if not math.isfinite(st[n])
    ]
    return verdict(
        "Figs 4-5",
        "“This setting [λ = 0.97, ρ = 1e6] brings about satisfactory convergence” (Fig. 4); "
        "ρ = 1e4 “is expected to give slower convergence, as is the case shown in Fig. 5”.",
        f"stays within {RLS_BAND:.0%} of batch least squares from: ρ = 1e6 {times(stay6)}; "
        f"ρ = 1e4 {times(stay4)}. Final error b1 {e6['b1']:.0%} (ρ = 1e6) and "
        f"{e4['b1']:.0%} (ρ = 1e4).",
        level,
        f"never within the band to the end: {', '.join(never)}" if never else "",
        "With λ = 0.97 (a memory of ~0.8 s) b1 wanders ±30 % around the batch value: the "
        "estimate follows local fits of a 4th-order loop by a 2nd-order model.",
    )


def fmt_s(t: float) -> str:
    """A time in s, or "never"."""
    return f"{t:.2f} s" if math.isfinite(t) else "never"


def draw(b: Build, rls_hist: dict[float, dict[str, Any]], drawn: Callable[[], None]) -> None:
    """Figs 4 and 5 into fig/; ``drawn()`` after each."""
    for j, rho in enumerate(RLS_RHOS):
        rls_figure(rls_hist[rho], RLS_BAND, b.root / "fig" / f"fig{4 + j}_rls.png")
        b.figs[f"rls{rho:g}"] = f"fig/fig{4 + j}_rls.png"
        drawn()


def section(rls_rows: list[dict[str, float]], v: dict[str, str], figs: dict[str, str]) -> list[str]:
    """The section's HTML: the verdict, the convergence table, Figs 4 and 5."""
    parts = ["<h2 id='rls'>Figs 4-5: RLS estimates against batch least squares</h2>"]
    parts.append(
        "<p>PID-stabilised quadrotor, 1 m altitude-command step at 1 s plus a ±0.1 m PRBS; RLS "
        "from θ(0) = [1, 1, 0], λ = 0.97; grey: the batch estimate ±5 %.</p>"
    )
    parts.append(verdict_box(v))
    rows = [
        {"rho": r["rho"]}
        | {f"settle_{n}_s": r[f"settle_{n}_s"] for n in PARAMS}
        | {f"err_{n}": e for n, e in final_errors(r).items()}
        for r in rls_rows
    ]
    parts.append(
        table(
            rows,
            ["rho", *(f"settle_{n}_s" for n in PARAMS), *(f"err_{n}" for n in PARAMS)],
            ["ρ", *(f"{n} stays within 5 % from (s)" for n in PARAMS)]
            + [f"final error {n}" for n in PARAMS],
        )
    )
    parts.append(
        "<p><small>“never”: outside the band at the end of the run. The first time each "
        "estimate crosses into the band is in metrics.json (<code>first_*_s</code>); it is a "
        "crossing in the transient, not a convergence, and no verdict uses it.</small></p>"
    )
    for j, rho in enumerate(RLS_RHOS):
        parts.append(
            f"<h3>Fig. {4 + j}: ρ = {rho:.0e}</h3>" + figure(figs[f"rls{rho:g}"], f"RLS {rho:g}")
        )
    return parts
