"""The report's Figs 4-5 section: the RLS estimates against batch least squares for
P(0) = ρI, ρ = 1e6 and 1e4 (:func:`admc.apps.paper.rls_history`, ``rls_convergence``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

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


def judge(rls: list[dict[str, float]]) -> dict[str, str]:
    """Figs 4-5's claim beside this run's convergence times."""
    r6, r4 = rls
    faster = r6["first_b1_s"] < r4["first_b1_s"]
    return verdict(
        "Figs 4-5",
        "RLS converges to the model's parameters; P(0) = 1e4·I converges more slowly than 1e6·I.",
        f"b1 first within {RLS_BAND:.0%} of batch LS after {r6['first_b1_s']:.2f} s (ρ = 1e6) "
        f"and {r4['first_b1_s']:.2f} s (ρ = 1e4); final max rel. error "
        f"{r6['final_rel_error']:.0%} / {r4['final_rel_error']:.0%}.",
        "holds (ρ = 1e4 is slower)" if faster else "does not hold",
        "With λ = 0.97 (a memory of ~0.8 s) b1 wanders ±30 % around the batch value: the "
        "estimate follows local fits of a 4th-order loop by a 2nd-order model.",
    )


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
    parts.append(
        table(
            rls_rows,
            [
                "rho",
                "first_a1_s",
                "settle_a1_s",
                "first_a2_s",
                "settle_a2_s",
                "first_b1_s",
                "settle_b1_s",
                "final_rel_error",
            ],
            [
                "ρ",
                "a1 first (s)",
                "a1 stays (s)",
                "a2 first",
                "a2 stays",
                "b1 first",
                "b1 stays",
                "final max rel. error",
            ],
        )
    )
    for j, rho in enumerate(RLS_RHOS):
        parts.append(
            f"<h3>Fig. {4 + j}: ρ = {rho:.0e}</h3>" + figure(figs[f"rls{rho:g}"], f"RLS {rho:g}")
        )
    return parts
