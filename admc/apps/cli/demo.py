"""``admc demo``: one DMC instant solved with every backend."""

from __future__ import annotations

import argparse
from typing import Any

from .common import _sub


def _demo(args: argparse.Namespace) -> int:
    import numpy as np

    from ... import ARXModel, Constraints, DMCProblem, available_solvers, solve

    model = ARXModel.paper()
    s = model.step_response(60)
    cons = Constraints(u_min=-1.0, u_max=1.5, du_min=-0.25, du_max=0.25)
    problem = DMCProblem(
        s,
        p=5,
        c=5,
        r=0.01,
        y=0.0,
        free_response=np.zeros(5),
        setpoint=1.0,
        u_prev=0.0,
        constraints=cons,
    )
    print("admc solve-API demo: the paper's ARX (eqs 6-7), p = c = 5, r = 0.01, a 1 m set-point")
    print(f"constraints: u in [{cons.u_min}, {cons.u_max}], du in [{cons.du_min}, {cons.du_max}]\n")
    wanted = [
        "closed-form",
        "closed-form-clipped",
        "osqp",
        "daqp",
        "qpsolvers:osqp",
        "qpsolvers:daqp",
        "qpsolvers:clarabel",
        "casadi:qpoases",
        "casadi:osqp",
    ]
    names = [n for n in wanted if n in available_solvers()]
    print(
        f"{'solver':22s} {'status':22s} {'du(k)':>10s} {'cost':>10s} {'violation':>10s} {'µs':>8s}"
    )
    for name in names:
        sol = solve(problem, solver=name)
        t_us = (sol.build_time + sol.solve_time) * 1e6
        print(
            f"{name:22s} {sol.status.value:22s} {sol.du[0]:10.5f} {sol.cost:10.5f} "
            f"{sol.violation:10.2e} {t_us:8.1f}"
        )
    print(
        "\nThe closed form (eq. 20) ignores the bounds and says so (unconstrained_violates);"
        "\nclipped, it is feasible but costs more than the QP (infeasible_clipped)."
        "\nThe QP backends agree and respect the bounds."
    )
    return 0


def add_parser(sub: Any) -> None:
    """Add the ``demo`` subcommand to the ``admc`` parser."""
    _sub(sub, "demo", "solve one DMC instant with every backend", "admc demo", _demo)
