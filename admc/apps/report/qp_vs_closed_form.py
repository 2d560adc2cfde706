"""The report's "QP vs closed form" section, not tested in the paper: DMC in closed loop under
active limits with eq. (20)'s closed form, the closed form clipped into the move box, and a QP
(DAQP)."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import rules
from .common import TIMING_KEYS, Build, verdict
from .figures import solver_figure
from .html import figure, table, verdict_box

#: How close (N) the applied thrust must be to 0 or T_max to count as saturated.
SATURATION_TOL = 1e-6
#: Closed loop under active limits: the eq. (20) closed form, its clipped variant and a QP.
SOLVER_COMPARISON = ("closed-form", "closed-form-clipped", "daqp")


def run(b: Build) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """A 2 m step with a wide move box per solver of ``SOLVER_COMPARISON``: rows and traces."""
    from ...dmc.problem import Constraints
    from ...models.quadrotor import Quadrotor, QuadrotorParams
    from ...sim.loops import dmc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    params = QuadrotorParams()
    wide = Constraints(u_min=0.0, u_max=20.0, du_min=-1.0, du_max=1.0)
    sc_cf = SCENARIOS["step"].with_(name="step 2 m, wide move box", amplitude=2.0)
    cf_traces, cf_rows = {}, []
    for i, solver in enumerate(SOLVER_COMPARISON, start=1):
        tr = simulate(Quadrotor(), dmc_loop(solver=solver, constraints=wide), sc_cf, dt=0.025)
        cf_traces[solver] = tr
        m = tr.metrics()
        du = np.diff(tr.command)
        cf_rows.append(
            {
                "solver": solver,
                "iae": m["iae"],
                "overshoot": m["overshoot"],
                "settling_time": m["settling_time"],
                "max_altitude": float(tr.altitude.max()),
                "max_abs_du": float(np.abs(du).max()),
                # the applied thrust on a motor limit (the PID's command is already clamped,
                # so a command beyond the limits never occurs and would count nothing)
                "thrust_saturated_share": float(
                    np.mean(
                        (tr.thrust >= params.max_thrust - SATURATION_TOL)
                        | (tr.thrust <= SATURATION_TOL)
                    )
                ),
                "qp_steps": int(sum(s not in ("fast_path",) for s in tr.status)),
                "thrust_tv": m["thrust_tv"],
            }
        )
        b.timings.append({"what": f"closed loop {solver}"} | {k: m[k] for k in TIMING_KEYS})
        b.tick("closed form vs QP", i, len(SOLVER_COMPARISON))
    b.metrics["solver_comparison"] = cf_rows
    return cf_rows, cf_traces


def judge(cf_rows: list[dict[str, Any]]) -> dict[str, str]:
    """Eq. (20)'s closed form against the QP on the table's IAE and overshoot: the claim that
    the closed form suffices holds per metric if it is within 10 % (IAE) or 1 point (overshoot)
    of the QP's (:func:`.rules.all_of`)."""
    qp = next(r for r in cf_rows if r["solver"] == "daqp")
    cf = next(r for r in cf_rows if r["solver"] == "closed-form")
    clip = next(r for r in cf_rows if r["solver"] == "closed-form-clipped")
    iae_ok = cf["iae"] <= (1 + rules.MARGIN) * qp["iae"]
    os_ok = cf["overshoot"] <= qp["overshoot"] + 1.0
    return verdict(
        "eq. (20), not tested in the paper",
        "The move is eq. (20)'s closed form, H = (GᵀG + rI)⁻¹Gᵀ; the paper adds no constraint "
        "handling, i.e. the closed form suffices.",
        f"2 m step, |Δu| ≤ 1 m: overshoot closed form {cf['overshoot']:.3g} %, clipped "
        f"{clip['overshoot']:.3g} %, QP {qp['overshoot']:.3g} %; IAE "
        f"{cf['iae']:.3g} / {clip['iae']:.3g} / {qp['iae']:.3g} m·s.",
        rules.all_of([iae_ok, os_ok]),
        "under active limits the QP is needed" if not (iae_ok or os_ok) else "",
        "The closed form ignores the thrust rows; clipping the first move afterwards does not "
        "make it the constrained optimum.",
    )


def draw(b: Build, cf_traces: dict[str, Any]) -> None:
    """Altitude, thrust, command and moves of each solver into fig/solvers.png."""
    from ...models.quadrotor import QuadrotorParams

    solver_figure(
        cf_traces,
        QuadrotorParams().max_thrust,
        1.0,
        "2 m step, |Δu| ≤ 1 m: eq. (20) closed form vs clipped vs QP (DAQP)",
        b.root / "fig" / "solvers.png",
    )
    b.figs["solvers"] = "fig/solvers.png"


def section(cf_rows: list[dict[str, Any]], v: dict[str, str], figs: dict[str, str]) -> list[str]:
    """The section's HTML: the verdict, the table of the three runs, the figure."""
    parts = ["<h2 id='solvers'>The QP against the closed form (eq. 20) in closed loop</h2>"]
    parts.append(
        "<p>A 2 m set-point step with a wide move box (|Δu| ≤ 1 m a sample) so that the thrust "
        "and thrust-rate rows of the QP are active: DMC with the closed form (bounds ignored), "
        "the closed form with its moves clipped into the box, and the QP (DAQP).</p>"
    )
    parts.append(verdict_box(v))
    parts.append(
        table(
            cf_rows,
            [
                "solver",
                "iae",
                "overshoot",
                "settling_time",
                "max_altitude",
                "max_abs_du",
                "thrust_saturated_share",
                "qp_steps",
                "thrust_tv",
            ],
            [
                "solver",
                "IAE",
                "overshoot %",
                "settling (s)",
                "max h (m)",
                "max |Δu|",
                "thrust saturated (share)",
                "QP steps",
                "thrust TV",
            ],
        )
    )
    parts.append(figure(figs["solvers"], "QP vs closed form"))
    return parts
