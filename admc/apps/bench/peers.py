"""``admc bench peers``: admc's DMC step against other ways of solving the same DMC QP.

One closed loop (the replay of ``admc bench solve``: the paper's ARX plant with a gain and pole
mismatch, a square-wave set-point, thrust and slew limits active on most steps) is driven by
admc's :class:`~admc.DMC` on DAQP. At every step, *interleaved in the same process*, each
contender is given the same data — the measured output, the free response
:math:`\\mathbf f`, eq. (19), the set-point and :math:`u(k-1)` — and solves

.. math:: \\min_{\\Delta\\mathbf u} \\|G\\Delta\\mathbf u - (\\mathbf y^{ref} - \\mathbf f)\\|^2
    + r\\|\\Delta\\mathbf u\\|^2 \\ \\text{s.t.}\\ u_{min} \\le u(k-1) + L\\Delta\\mathbf u \\le
    u_{max},\\ \\Delta u_{min} \\le \\Delta\\mathbf u \\le \\Delta u_{max}

(eqs 15, 18-20). Its first move is checked against an exact reference (DAQP, a dual active-set
method exact to rounding) within the contender's own tolerance.

Contenders
----------
- ``admc:<backend>``: :meth:`admc.DMC.step` (the closed loop's own controllers, fed the same
  measurements; they keep their own free response, which equals the driver's while their moves
  agree).
- ``hand:daqp`` / ``hand:osqp``: a minimal hand-written DMC controller (its own free response,
  eq. 20's moves, a feasibility test) on the raw ``daqp.Model`` / ``osqp.OSQP`` (set up once,
  updated in place): the floor a wrapper can approach. Like ``admc:*`` it is given the
  measurement and the set-point; the other contenders are given the QP's data only.
- ``cvxpy:osqp``: a parametrised cvxpy problem (``Parameter`` for the target and
  :math:`u(k-1)`), warm-started OSQP.
- ``qpsolvers:osqp`` / ``qpsolvers:daqp``: ``qpsolvers.solve_qp`` on the condensed QP.
- ``do-mpc:ipopt``: do-mpc's MPC (IPOPT) on a state-space form of the same prediction
  (``p = c`` only: do-mpc has no separate control horizon).
- ``control:slsqp``: python-control's ``OptimalControlProblem`` (scipy SLSQP) on the same
  state-space form (``p = c`` only).

Slow contenders run on every ``stride``-th step only (the count is in the table). Contenders
whose package is missing are listed as such (``pip install "admc[bench]"``).
"""

from __future__ import annotations

import gc
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from solvers.native import NULL_WRITER, quiet

from ...dmc.controller import DMC
from ...dmc.problem import dynamic_matrix
from ...models.arx import ARXModel
from .solve import CONSTRAINTS, PLANT_A, PLANT_B, _setpoint

#: (contender, tolerance on the first move, stride) — the tolerance is what the method's own
#: stopping rule allows on this problem (OSQP at eps 1e-6 with polishing, IPOPT at tol 1e-9,
#: SLSQP at ftol 1e-12 with numerical gradients).
CONTENDERS: dict[str, tuple[float, int]] = {
    "admc:daqp": (1e-9, 1),
    "admc:osqp": (1e-4, 1),
    "hand:daqp": (1e-9, 1),
    "hand:osqp": (1e-4, 1),
    "cvxpy:osqp": (1e-4, 4),
    "qpsolvers:daqp": (1e-9, 2),
    "qpsolvers:osqp": (1e-3, 4),
    "do-mpc:ipopt": (1e-5, 20),
    "control:slsqp": (1e-3, 100),
}
OSQP_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "polishing": True,
    "verbose": False,
}


@dataclass(frozen=True)
class PeerRow:
    """One contender's result (times in µs)."""

    contender: str
    p: int
    c: int
    calls: int
    median_us: float
    p99_us: float
    max_first_move_error: float
    tolerance: float
    note: str = ""
    qp_median_us: float = float("nan")
    qp_p99_us: float = float("nan")

    @property
    def agrees(self) -> bool:
        """Whether every first move was within the contender's tolerance."""
        return bool(self.max_first_move_error <= self.tolerance)


@dataclass
class _Instant:
    """One step's data, as every contender receives it."""

    y: float
    f: np.ndarray  # free response f(k+1..k+p), eq. (19)
    sp: float
    u_prev: float


class _Condensed:
    """The condensed QP's constant parts (G, P, the cumulative-sum rows)."""

    def __init__(self, s: np.ndarray, p: int, c: int, r: float) -> None:
        self.p, self.c, self.r = p, c, r
        self.G = dynamic_matrix(s, p, c)
        self.Gt = np.ascontiguousarray(self.G.T)
        self.P = self.Gt @ self.G + r * np.eye(c)
        self.L = np.tril(np.ones((c, c)))
        self.H = np.linalg.solve(self.P, self.Gt)


class _HandDMC:
    """A minimal hand-written DMC controller: its own free response (eq. 19), the unconstrained
    moves of eq. (20), a feasibility test, and the raw solver for the constrained steps — the
    floor a wrapper can approach (no validation, no statuses, no fallbacks)."""

    def __init__(self, cq: _Condensed, s: np.ndarray, solver: str) -> None:
        self.cq, self.solver = cq, solver
        m = max(s.size, cq.p + 1)
        self.s_ext = np.r_[s, np.full(m - s.size, s[-1])]
        self.y0 = np.zeros(m)
        self.started = False
        self.u_prev = 0.0
        c = cq.c
        cons = CONSTRAINTS
        self.du_lo, self.du_hi = cons.du_min, cons.du_max
        self.u_lo, self.u_hi = cons.u_min, cons.u_max
        if solver == "daqp":
            import daqp

            self.bu = np.r_[np.full(c, cons.du_max), np.full(c, cons.u_max)]
            self.bl = np.r_[np.full(c, cons.du_min), np.full(c, cons.u_min)]
            self.model = daqp.Model()
            self.model.setup(
                cq.P.copy(),
                np.zeros(c),
                cq.L.copy(),
                self.bu.copy(),
                self.bl.copy(),
                np.zeros(2 * c, dtype=np.intc),
            )
        else:
            import osqp
            import scipy.sparse as sp

            A = sp.csc_matrix(np.vstack([np.eye(c), cq.L]))
            self.bl = np.r_[np.full(c, cons.du_min), np.full(c, cons.u_min)]
            self.bu = np.r_[np.full(c, cons.du_max), np.full(c, cons.u_max)]
            self.osqp = osqp.OSQP()
            self.osqp.setup(
                sp.triu(sp.csc_matrix(cq.P), format="csc"),
                np.zeros(c),
                A,
                self.bl,
                self.bu,
                **OSQP_SETTINGS,
            )

    def step(self, y: float, sp: float) -> float:
        cq, c, y0 = self.cq, self.cq.c, self.y0
        if not self.started:
            y0[:] = y
            self.started = True
        e = (sp - (y - y0[0])) - y0[1 : cq.p + 1]
        du = cq.H @ e
        u = self.u_prev + np.cumsum(du)
        if not (
            du.min() >= self.du_lo
            and du.max() <= self.du_hi
            and u.min() >= self.u_lo
            and u.max() <= self.u_hi
        ):
            self.bu[c:] = self.u_hi - self.u_prev
            self.bl[c:] = self.u_lo - self.u_prev
            if self.solver == "daqp":
                self.model.update(f=-(cq.Gt @ e), bupper=self.bu, blower=self.bl)
                du = self.model.solve()[0]
            else:
                self.osqp.update(q=-(cq.Gt @ e), l=self.bl, u=self.bu)
                out, sys.stdout = sys.stdout, NULL_WRITER  # "Polishing not needed" (osqp#785)
                try:
                    du = self.osqp.solve(raise_error=False).x
                finally:
                    sys.stdout = out
        move = min(
            max(float(du[0]), self.du_lo, self.u_lo - self.u_prev),
            self.du_hi,
            self.u_hi - self.u_prev,
        )
        y0[:-1] = y0[1:]
        y0 += self.s_ext * move
        self.u_prev += move
        return self.u_prev


class _Cvxpy:
    def __init__(self, cq: _Condensed) -> None:
        import cvxpy as cp

        c = cq.c
        cons = CONSTRAINTS
        self.du = cp.Variable(c)
        self.e = cp.Parameter(cq.p)
        self.u_prev = cp.Parameter()
        u = self.u_prev + cq.L @ self.du
        objective = cp.sum_squares(cq.G @ self.du - self.e) + cq.r * cp.sum_squares(self.du)
        constraints = [
            self.du >= cons.du_min,
            self.du <= cons.du_max,
            u >= cons.u_min,
            u <= cons.u_max,
        ]
        self.prob = cp.Problem(cp.Minimize(objective), constraints)
        self.cp = cp

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        self.e.value = e
        self.u_prev.value = u_prev
        with quiet():
            self.prob.solve(
                solver=self.cp.OSQP, warm_start=True, eps_abs=1e-6, eps_rel=1e-6, polishing=True
            )
        value = self.du.value
        return float(value[0]) if value is not None else float("nan")


class _Qpsolvers:
    def __init__(self, cq: _Condensed, solver: str) -> None:
        import qpsolvers

        self.solve_qp = qpsolvers.solve_qp
        self.cq, self.solver = cq, solver
        self.G_in = np.vstack([cq.L, -cq.L])
        self.kwargs: dict[str, Any] = dict(OSQP_SETTINGS) if solver == "osqp" else {}

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        cq, cons = self.cq, CONSTRAINTS
        h = np.r_[np.full(cq.c, cons.u_max - u_prev), np.full(cq.c, u_prev - cons.u_min)]
        with quiet():
            x = self.solve_qp(
                cq.P,
                -(cq.Gt @ e),
                self.G_in,
                h,
                lb=np.full(cq.c, cons.du_min),
                ub=np.full(cq.c, cons.du_max),
                solver=self.solver,
                **self.kwargs,
            )
        return float(x[0]) if x is not None else float("nan")


def _shift_register(s: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """State-space form of the step-response prediction for ``p = c``.

    State :math:`x = [\\Delta u(k-1), \\dots, \\Delta u(k-p), u(k-1)]`, input :math:`\\Delta u`;
    the output one step ahead minus the free response is :math:`w^\\top x + s(1)\\Delta u` with
    :math:`w_j = s(j+1)`, so with :math:`x(k) = [0, \\dots, 0, u(k-1)]` (the past is in
    :math:`\\mathbf f`) the stage costs :math:`(w^\\top x_i + s(1)\\Delta u_i - t_{i+1})^2 +
    r\\Delta u_i^2`, :math:`t = \\mathbf y^{ref} - \\mathbf f`, sum to eq. (15).
    """
    n = p + 1
    A = np.zeros((n, n))
    A[1:p, : p - 1] = np.eye(p - 1)
    A[p, p] = 1.0
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    B[p, 0] = 1.0
    w = np.zeros(n)
    w[: p - 1] = s[1:p]
    return A, B, w, float(s[0])


class _DoMPC:
    def __init__(self, cq: _Condensed, s: np.ndarray) -> None:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
        import casadi as ca

        p = cq.p
        A, B, w, s1 = _shift_register(s, p)
        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", shape=(p + 1, 1))
        du = model.set_variable("_u", "du")
        target = model.set_variable("_tvp", "t")  # t(k+i+1) at stage i
        model.set_rhs("x", ca.DM(A) @ x + ca.DM(B) @ du)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = p
        mpc.settings.t_step = 1.0
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-9,
        }
        pred = ca.dot(ca.DM(w), x) + s1 * du
        mpc.set_objective(lterm=(pred - target) ** 2 + cq.r * du**2, mterm=ca.DM(0.0))
        mpc.set_rterm(du=0.0)
        cons = CONSTRAINTS
        mpc.bounds["lower", "_u", "du"] = cons.du_min
        mpc.bounds["upper", "_u", "du"] = cons.du_max
        lower = np.full((p + 1, 1), -np.inf)
        upper = np.full((p + 1, 1), np.inf)
        lower[p], upper[p] = cons.u_min, cons.u_max
        mpc.bounds["lower", "_x", "x"] = lower
        mpc.bounds["upper", "_x", "x"] = upper
        self.targets = np.zeros(p)
        template = mpc.get_tvp_template()

        def tvp_fun(_t: float) -> Any:
            for i in range(p):
                template["_tvp", i, "t"] = self.targets[i]
            template["_tvp", p, "t"] = self.targets[-1]
            return template

        mpc.set_tvp_fun(tvp_fun)
        mpc.setup()
        self.mpc, self.p = mpc, p

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        self.targets[:] = e
        x0 = np.zeros((self.p + 1, 1))
        x0[self.p] = u_prev
        self.mpc.t0 = 0.0
        self.mpc.x0 = x0
        self.mpc.set_initial_guess()
        return float(np.asarray(self.mpc.make_step(x0)).ravel()[0])


class _ControlOCP:
    def __init__(self, cq: _Condensed, s: np.ndarray) -> None:
        import control as ct
        import control.optimal as opt
        from scipy.optimize import LinearConstraint

        p = cq.p
        A, B, w, s1 = _shift_register(s, p)
        n = p + 1
        # augment with the targets, shifted each stage: T+ = [T_2 .. T_p, T_p]
        Aa = np.zeros((n + p, n + p))
        Aa[:n, :n] = A
        Aa[n : n + p - 1, n + 1 : n + p] = np.eye(p - 1)
        Aa[n + p - 1, n + p - 1] = 1.0
        Ba = np.vstack([B, np.zeros((p, 1))])
        sys = ct.ss(Aa, Ba, np.eye(n + p), np.zeros((n + p, 1)), dt=1)
        r = cq.r

        def cost(x: np.ndarray, u: np.ndarray) -> float:
            err = float(w @ x[:n] + s1 * u[0] - x[n])
            return err * err + r * float(u[0]) ** 2

        cons = CONSTRAINTS
        lo = np.full(n + p, -np.inf)
        hi = np.full(n + p, np.inf)
        lo[p], hi[p] = cons.u_min, cons.u_max
        constraints = [
            opt.input_range_constraint(sys, [cons.du_min], [cons.du_max]),
            (LinearConstraint, np.hstack([np.eye(n + p), np.zeros((n + p, 1))]), lo, hi),
        ]
        self.ocp = opt.OptimalControlProblem(
            sys,
            np.arange(p + 1),
            cost,
            trajectory_constraints=constraints,
            minimize_method="SLSQP",
            minimize_options={"ftol": 1e-12, "maxiter": 500},
        )
        self.p, self.n = p, n

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        x0 = np.zeros(self.n + self.p)
        x0[self.p] = u_prev
        x0[self.n :] = e
        res = self.ocp.compute_trajectory(x0, print_summary=False)
        return float(np.asarray(res.inputs).ravel()[0])


@dataclass
class _Timer:
    name: str
    fn: Callable[[np.ndarray, float], float]
    tol: float
    stride: int
    times: list[float] = field(default_factory=list)
    qp_step: list[bool] = field(default_factory=list)
    errors: list[float] = field(default_factory=list)
    note: str = ""


def _make(name: str, cq: _Condensed, s: np.ndarray) -> Callable[[np.ndarray, float], float]:
    if name == "cvxpy:osqp":
        return _Cvxpy(cq).first_move
    if name.startswith("qpsolvers:"):
        return _Qpsolvers(cq, name.split(":")[1]).first_move
    if name == "do-mpc:ipopt":
        return _DoMPC(cq, s).first_move
    if name == "control:slsqp":
        return _ControlOCP(cq, s).first_move
    raise KeyError(name)


def run(
    p: int = 5,
    c: int = 5,
    steps: int = 1000,
    contenders: tuple[str, ...] | None = None,
    r: float = 1e-2,
) -> list[PeerRow]:
    """Run the interleaved replay; one :class:`PeerRow` per contender."""
    names = list(contenders or CONTENDERS)
    s = ARXModel.paper().step_response(max(p + 1, 300))
    cq = _Condensed(s, p, c, r)
    driver = DMC(s, p, c, r, constraints=CONSTRAINTS, solver="daqp")
    timers: list[_Timer] = []
    admc_ctls: dict[str, Any] = {}  # controllers: given (y, sp), keep their own free response
    for name in names:
        tol, stride = CONTENDERS.get(name, (1e-6, 1))
        if name.startswith(("admc:", "hand:")):
            backend = name.split(":", 1)[1]
            if name.startswith("hand:"):
                admc_ctls[name] = _HandDMC(cq, s, backend)
            else:
                settings = (
                    {"eps_abs": 1e-6, "eps_rel": 1e-6, "polishing": True}
                    if backend == "osqp"
                    else {}
                )
                admc_ctls[name] = DMC(
                    s, p, c, r, constraints=CONSTRAINTS, solver=backend, solver_settings=settings
                )
            timers.append(_Timer(name, lambda e, u: 0.0, tol, stride))
            continue
        if p != c and name in ("do-mpc:ipopt", "control:slsqp"):
            timers.append(_Timer(name, lambda e, u: 0.0, tol, stride, note="needs p = c"))
            continue
        try:
            fn = _make(name, cq, s)
        except ImportError as err:
            timers.append(
                _Timer(name, lambda e, u: 0.0, tol, stride, note=f"not installed ({err.name})")
            )
            continue
        timers.append(_Timer(name, fn, tol, stride))

    y_hist = [0.0] * len(PLANT_A)
    u_hist = [0.0] * len(PLANT_B)
    gc.collect()
    gc.disable()
    try:
        for k in range(steps):
            y = y_hist[-1]
            sp = _setpoint(k)
            y0 = driver.free_response
            if k == 0:
                y0[:] = y
            f = y0[1 : p + 1] + (y - y0[0])
            u_prev = driver.u_prev
            u = driver.step(y, sp)
            exact = u - u_prev
            qp = not driver.last_fast_path
            e = sp - f
            for tm in timers:
                if tm.note or k % tm.stride:
                    continue
                ctl = admc_ctls.get(tm.name)
                t0 = time.perf_counter_ns()
                if ctl is not None:
                    u_before = ctl.u_prev
                    t0 = time.perf_counter_ns()
                    u_c = ctl.step(y, sp)
                    dt_ns = time.perf_counter_ns() - t0
                    move = u_c - u_before
                else:
                    move = tm.fn(e, u_prev)
                    dt_ns = time.perf_counter_ns() - t0
                tm.times.append(dt_ns / 1e3)
                tm.qp_step.append(qp)
                tm.errors.append(abs(move - exact) if np.isfinite(move) else float("inf"))
            u_hist.append(u)
            y_next = -sum(PLANT_A[i] * y_hist[-1 - i] for i in range(len(PLANT_A)))
            y_next += sum(PLANT_B[j] * u_hist[-1 - j] for j in range(len(PLANT_B)))
            y_hist.append(y_next)
    finally:
        gc.enable()
    rows = []
    for tm in timers:
        skip = 5 if len(tm.times) > 20 else 0
        t = np.asarray(tm.times[skip:])
        qp_t = t[np.asarray(tm.qp_step[skip:], dtype=bool)] if t.size else t
        if tm.note or not t.size:
            rows.append(PeerRow(tm.name, p, c, 0, np.nan, np.nan, np.nan, tm.tol, tm.note))
            continue
        rows.append(
            PeerRow(
                tm.name,
                p,
                c,
                int(t.size),
                float(np.median(t)),
                float(np.percentile(t, 99)),
                float(np.max(tm.errors)),
                tm.tol,
                qp_median_us=float(np.median(qp_t)) if qp_t.size else np.nan,
                qp_p99_us=float(np.percentile(qp_t, 99)) if qp_t.size else np.nan,
            )
        )
    return rows


#: The Markdown table's header (two lines).
MARKDOWN_HEAD = (
    "| contender | p | c | calls | median µs | p99 µs | QP-step median µs | QP-step p99 µs "
    "| × admc:daqp | max first-move error | tolerance | agrees |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def markdown_row(r: PeerRow, base_us: float = float("nan")) -> str:
    """One row; ``base_us`` is admc:daqp's median at the same (p, c)."""
    if r.note:
        return f"| {r.contender} | {r.p} | {r.c} | – | – | – | – | – | – | – | – | {r.note} |"
    return (
        f"| {r.contender} | {r.p} | {r.c} | {r.calls} | {r.median_us:.1f} | {r.p99_us:.1f} "
        f"| {r.qp_median_us:.1f} | {r.qp_p99_us:.1f} "
        f"| {r.median_us / base_us:.1f} | {r.max_first_move_error:.1e} | {r.tolerance:.0e} "
        f"| {'yes' if r.agrees else 'NO'} |"
    )


def to_markdown(rows: list[PeerRow]) -> str:
    """The table, with each contender's time relative to ``admc:daqp`` at its (p, c)."""
    base = {(r.p, r.c): r.median_us for r in rows if r.contender == "admc:daqp"}
    return "\n".join(
        [MARKDOWN_HEAD, *(markdown_row(r, base.get((r.p, r.c), np.nan)) for r in rows)]
    )


#: Control horizons of the scaling study (p = 4c) and the contenders it compares.
SCALING_C = (1, 2, 5, 10, 20, 50, 100)
SCALING_CONTENDERS = (
    "admc:daqp",
    "admc:osqp",
    "hand:daqp",
    "hand:osqp",
    "qpsolvers:daqp",
    "cvxpy:osqp",
)


def scaling(
    cs: tuple[int, ...] = SCALING_C,
    steps: int = 400,
    contenders: tuple[str, ...] = SCALING_CONTENDERS,
    on_row: Callable[[PeerRow], None] | None = None,
) -> list[PeerRow]:
    """The replay at ``p = 4c`` for each ``c`` (fewer steps above c = 20)."""
    rows: list[PeerRow] = []
    for c in cs:
        n = steps if c <= 20 else max(60, steps // 4)
        for row in run(4 * c, c, n, contenders):
            rows.append(row)
            if on_row is not None:
                on_row(row)
    return rows


def plot_scaling(rows: list[PeerRow], path: str | None = None) -> Any:
    """Log-log plot of median step time against ``c``, one line per contender; returns the
    figure (saved to ``path`` if given)."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in dict.fromkeys(r.contender for r in rows):
        pts = [(r.c, r.median_us) for r in rows if r.contender == name and np.isfinite(r.median_us)]
        if pts:
            cs, ts = zip(*pts, strict=True)
            ax.loglog(cs, ts, marker="o", label=name)
    ax.set_xlabel("control horizon c (p = 4c)")
    ax.set_ylabel("median time per step (µs)")
    ax.set_title("DMC step: admc against the same QP solved other ways")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
