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
- ``admc-c:daqp``: the same controller with ``engine="c"``, its step generated C through the
  binding (docs/codegen.md); without a C compiler it is listed as such.
- ``hand:daqp`` / ``hand:osqp``: a minimal hand-written DMC controller (its own free response,
  eq. 20's moves, a feasibility test) on the raw ``daqp.Model`` / ``osqp.OSQP`` (set up once,
  updated in place): the floor a wrapper can approach. Like ``admc:*`` it is given the
  measurement and the set-point; the other contenders are given the QP's data only.
- ``cvxpy:osqp``: a parametrised cvxpy problem (``Parameter`` for the target and
  :math:`u(k-1)`), warm-started OSQP.
- ``cvxpygen:osqp`` / ``cvxpygen:qocogen``: CVXPYgen's generated C for that same problem
  (generated and compiled once into the admc cache folder,
  :func:`.contenders.cvxpygen_module`), called through its pybind11 module; the row's
  ``own_*`` figures are CVXPYgen's own solve time (``cpg_info.time``, timed in C++).
- ``qpsolvers:osqp`` / ``qpsolvers:daqp``: ``qpsolvers.solve_qp`` on the condensed QP.
- ``do-mpc:ipopt``: do-mpc's MPC (IPOPT) on a state-space form of the same prediction
  (``p = c`` only: do-mpc has no separate control horizon).
- ``control:slsqp``: python-control's ``OptimalControlProblem`` (scipy SLSQP) on the same
  state-space form (``p = c`` only).

Slow contenders run on every ``stride``-th step only (the count is in the table). Contenders
whose package is missing are listed as such (``pip install "admc[bench]"``). The contenders'
code (other than admc's :class:`~admc.DMC`) is :mod:`.contenders`.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...dmc.controller import DMC
from ...models.arx import ARXModel
from .common import CONSTRAINTS, PLANT_A, PLANT_B, setpoint
from .contenders import CvxpygenBuildError, _Condensed, _HandDMC, _make

#: (contender, tolerance on the first move, stride) — the tolerance is what the method's own
#: stopping rule allows on this problem (OSQP at eps 1e-6 with polishing, IPOPT at tol 1e-9,
#: SLSQP at ftol 1e-12 with numerical gradients; CVXPYgen's embedded OSQP at eps 1e-6 without
#: polishing, its QOCO at 1e-8: median error 3e-9 but 2.6e-4 on one step in 2,000).
CONTENDERS: dict[str, tuple[float, int]] = {
    "admc:daqp": (1e-9, 1),
    "admc:osqp": (1e-4, 1),
    "admc-c:daqp": (1e-9, 1),
    "hand:daqp": (1e-9, 1),
    "hand:osqp": (1e-4, 1),
    "cvxpy:osqp": (1e-4, 4),
    "cvxpygen:osqp": (1e-4, 1),
    "cvxpygen:qocogen": (1e-3, 1),
    "qpsolvers:daqp": (1e-9, 2),
    "qpsolvers:osqp": (1e-3, 4),
    "do-mpc:ipopt": (1e-5, 20),
    "control:slsqp": (1e-3, 100),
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
    own_median_us: float = float("nan")
    own_p99_us: float = float("nan")

    @property
    def agrees(self) -> bool:
        """Whether every first move was within the contender's tolerance."""
        return bool(self.max_first_move_error <= self.tolerance)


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
    own: list[float] | None = None  # the contender's own solve times (µs), if it gives them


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
    timers, admc_ctls = _timers(names, cq, s, p, c, r)
    gc.collect()
    gc.disable()
    try:
        _replay(driver, timers, admc_ctls, p, steps)
    finally:
        gc.enable()
    return [_peer_row(tm, p, c) for tm in timers]


def _timers(
    names: list[str], cq: _Condensed, s: np.ndarray, p: int, c: int, r: float
) -> tuple[list[_Timer], dict[str, Any]]:
    """A timer per contender (a note instead where it cannot run) and the controllers among
    them (``admc:*``, ``hand:*``: given (y, sp), they keep their own free response)."""
    timers: list[_Timer] = []
    admc_ctls: dict[str, Any] = {}  # controllers: given (y, sp), keep their own free response
    for name in names:
        tol, stride = CONTENDERS.get(name, (1e-6, 1))
        if name.startswith(("admc:", "hand:", "admc-c:")):
            backend = name.split(":", 1)[1]
            if name.startswith("hand:"):
                admc_ctls[name] = _HandDMC(cq, s, backend)
            elif name.startswith("admc-c:"):
                ctl = _c_dmc(s, p, c, r)
                if ctl is None:
                    timers.append(_Timer(name, lambda e, u: 0.0, tol, stride, note="no C compiler"))
                    continue
                admc_ctls[name] = ctl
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
        except CvxpygenBuildError as err:
            timers.append(_Timer(name, lambda e, u: 0.0, tol, stride, note=f"not built: {err}"))
            continue
        own = getattr(getattr(fn, "__self__", None), "own_us", None)
        timers.append(_Timer(name, fn, tol, stride, own=own))
    return timers, admc_ctls


def _c_dmc(s: np.ndarray, p: int, c: int, r: float) -> DMC | None:
    """admc's DMC on DAQP with ``engine="c"``, or ``None`` without a C compiler (the engine
    then warns and stays Python: not what the row is for)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctl = DMC(s, p, c, r, constraints=CONSTRAINTS, solver="daqp", engine="c")
    return ctl if ctl.engine == "c" else None


def _replay(
    driver: DMC, timers: list[_Timer], admc_ctls: dict[str, Any], p: int, steps: int
) -> None:
    """The closed loop driven by ``driver``; at each step every due contender is timed on the
    same data and its first move compared with the driver's."""
    y_hist = [0.0] * len(PLANT_A)
    u_hist = [0.0] * len(PLANT_B)
    for k in range(steps):
        y = y_hist[-1]
        sp = setpoint(k)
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


def _peer_row(tm: _Timer, p: int, c: int) -> PeerRow:
    """A contender's row: its times after 5 warm-up calls (when it made more than 20)."""
    skip = 5 if len(tm.times) > 20 else 0
    t = np.asarray(tm.times[skip:])
    qp_t = t[np.asarray(tm.qp_step[skip:], dtype=bool)] if t.size else t
    if tm.note or not t.size:
        return PeerRow(tm.name, p, c, 0, np.nan, np.nan, np.nan, tm.tol, tm.note)
    own = np.asarray(tm.own[skip:] if tm.own else [])
    return PeerRow(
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
        own_median_us=float(np.median(own)) if own.size else np.nan,
        own_p99_us=float(np.percentile(own, 99)) if own.size else np.nan,
    )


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
    ratio = r.median_us / base_us
    times = f"{ratio:.2f}" if ratio < 1 else f"{ratio:.1f}"  # two digits for a faster one
    return (
        f"| {r.contender} | {r.p} | {r.c} | {r.calls} | {r.median_us:.1f} | {r.p99_us:.1f} "
        f"| {r.qp_median_us:.1f} | {r.qp_p99_us:.1f} "
        f"| {times} | {r.max_first_move_error:.1e} | {r.tolerance:.0e} "
        f"| {'yes' if r.agrees else 'NO'} |"
    )


def own_time_line(r: PeerRow) -> str:
    """A line on a contender's own solve time (empty if it gives none)."""
    if not np.isfinite(r.own_median_us):
        return ""
    return (
        f"{r.contender} at p = {r.p}, c = {r.c}: its own solve time (cpg_info.time, C++'s clock "
        f"around cpg_solve) median {r.own_median_us:.1f} µs, p99 {r.own_p99_us:.1f} µs"
    )


def to_markdown(rows: list[PeerRow]) -> str:
    """The table, with each contender's time relative to ``admc:daqp`` at its (p, c), and a
    line per contender that reports its own solve time."""
    base = {(r.p, r.c): r.median_us for r in rows if r.contender == "admc:daqp"}
    own = [line for line in map(own_time_line, rows) if line]
    return "\n".join(
        [MARKDOWN_HEAD, *(markdown_row(r, base.get((r.p, r.c), np.nan)) for r in rows)]
        + (["", *own] if own else [])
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
