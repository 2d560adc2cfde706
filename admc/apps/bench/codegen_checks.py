"""``admc bench codegen``'s checks of the C step: the QP engine chosen by measurement and the
C step against the Python step in lockstep over long closed-loop runs (docs/codegen.md).

- :func:`qp_engines`: the QPs the default cascade meets (:func:`recorded_qps`), solved by the
  vendored DAQP, OSQP at its default tolerance and OSQP polished, each on its own clock;
- :func:`lockstep`: ``dmc_loop()`` and ``dmc_loop(sigma_y=0.02)``, the Python and the C DMC fed
  the same inputs (and the cascade's conditioning and re-reference) every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class EngineRow:
    """One QP engine on the QPs the default cascade meets (times measured inside the C
    library by the solver itself; ``error``: largest distance from DAQP's answer)."""

    engine: str
    qps: int
    median_us: float
    p99_us: float
    max_error: float


def recorded_qps(steps: int = 2000, scenario: str = "noise") -> tuple[Any, list[tuple[Any, ...]]]:
    """The QPs ``dmc_loop()``'s DMC solves on ``scenario``: ``(P, A)`` and ``(q, l, u)`` each."""
    from ...models.quadrotor import Quadrotor
    from ...sim.loops import dmc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    casc = dmc_loop()
    dmc = casc.outer
    backend = dmc._backend
    qps: list[tuple[Any, ...]] = []
    solve = backend.solve_trusted

    def record(q: Any, lo: Any, up: Any) -> Any:
        qps.append((q.copy(), lo.copy(), up.copy()))
        return solve(q, lo, up)

    backend.solve_trusted = record
    simulate(Quadrotor(), casc, SCENARIOS[scenario].with_(t_end=steps * 0.025), seed=1)
    return (backend._P.copy(), dmc._A.copy()), qps


def qp_engines(steps: int = 2000) -> list[EngineRow]:
    """DAQP (the engine of the C step) against OSQP 1.x (whose embedded code generation runs
    the same C kernels as its Python module), warm-started, on the recorded QPs."""
    import daqp
    import osqp
    import scipy.sparse as sp

    (P, A), qps = recorded_qps(steps)
    rows = []
    from solvers.daqp_ import DAQPSettings

    model = daqp.Model()
    model.settings = DAQPSettings().native()  # admc's DAQP settings, as the C step's
    z = np.zeros(P.shape[0])
    q0, l0, u0 = qps[0]
    model.setup(P, q0, A, u0, l0, np.zeros(u0.size, dtype=np.intc))
    ref, t_daqp = [], []
    for q, lo, up in qps:
        model.update(f=q, bupper=up, blower=lo)
        x, _f, _flag, info = model.solve()
        ref.append(x)
        t_daqp.append(info["solve_time"] * 1e6)
    rows.append(EngineRow("DAQP 0.11 (C, vendored)", len(qps), *_stats(t_daqp), 0.0))
    for eps, polish in ((1e-3, False), (1e-6, True)):
        solver = osqp.OSQP()
        solver.setup(
            sp.csc_matrix(np.triu(P)),
            z,
            sp.csc_matrix(A),
            l0,
            u0,
            eps_abs=eps,
            eps_rel=eps,
            polishing=polish,
            verbose=False,
        )
        times, err = [], 0.0
        for (q, lo, up), x_ref in zip(qps, ref, strict=True):
            solver.update(q=q, l=lo, u=up)
            res = solver.solve(raise_error=False)
            times.append(res.info.solve_time * 1e6)
            err = max(err, float(np.max(np.abs(res.x - x_ref))))
        name = f"OSQP 1.1 eps {eps:g}" + (" + polishing" if polish else "")
        rows.append(EngineRow(name, len(qps), *_stats(times), err))
    return rows


def _stats(times_us: list[float]) -> tuple[float, float]:
    a = np.asarray(times_us)
    return float(np.median(a)), float(np.percentile(a, 99))


ENGINE_HEAD = (
    "| engine | QPs | median µs | p99 µs | max distance from DAQP |\n|---|---|---|---|---|"
)


def engine_row(r: EngineRow) -> str:
    """One Markdown row of :data:`ENGINE_HEAD`."""
    return f"| {r.engine} | {r.qps} | {r.median_us:.2f} | {r.p99_us:.2f} | {r.max_error:.1e} |"


@dataclass(frozen=True)
class LockstepRow:
    """The C step against the Python step over one long closed-loop run (lockstep)."""

    loop: str
    scenario: str
    steps: int
    worst: float
    status_mismatches: int
    solves: int
    fallbacks: int
    invalid: int


class TwinInputs:
    """What a cascade tells its outer controller besides ``step``, passed to both of a pair
    ``py`` and ``c`` (the thrust rows' output, the conditioning's applied command, the
    re-reference on a resync): the lockstep wrappers' common part."""

    py: Any
    c: Any

    def record_output(self, z: float) -> None:
        self.py.record_output(z)
        self.c.record_output(z)

    def record_applied(self, u: float) -> None:
        self.py.record_applied(u)
        self.c.record_applied(u)

    def shift_origin(self, delta: float) -> None:
        self.py.shift_origin(delta)
        self.c.shift_origin(delta)


class _Lockstep(TwinInputs):
    """The Python DMC flies; the C DMC gets the same inputs; the largest difference is kept."""

    def __init__(self, py: Any, c: Any) -> None:
        self.py, self.c, self.p = py, c, py.p
        self.worst, self.mismatches = 0.0, 0

    def step(self, y: float, setpoint: Any) -> float:
        a, b = self.py.step(y, setpoint), self.c.step(y, setpoint)
        self.worst = max(self.worst, abs(a - b))
        if (str(self.py.last_status), self.py.last_fallback) != (
            str(self.c.last_status),
            self.c.last_fallback,
        ):
            self.mismatches += 1
        return float(a)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.py, name)


def lockstep(
    steps: int = 100_000, scenarios: tuple[str, ...] = ("noise", "payload80")
) -> list[LockstepRow]:
    """``dmc_loop()`` and ``dmc_loop(sigma_y=0.02)``, Python and C in lockstep over ``steps``
    samples of each scenario (stretched): the largest difference of the applied input."""
    from ...models.quadrotor import Quadrotor
    from ...sim.loops import dmc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    rows = []
    for which, sigma in (("DMC", None), ("DMC+filter", 0.02)):
        for case in scenarios:
            casc = dmc_loop(sigma_y=sigma)
            lock = _Lockstep(casc.outer, dmc_loop(sigma_y=sigma, engine="c").outer)
            casc.outer = lock
            sc = SCENARIOS[case].with_(t_end=steps * 0.025)
            simulate(Quadrotor(), casc, sc, seed=1)
            c = lock.c
            rows.append(
                LockstepRow(
                    which,
                    case,
                    c.n_steps,
                    lock.worst,
                    lock.mismatches,
                    c.n_solves,
                    c.n_fallbacks,
                    c.n_invalid,
                )
            )
    return rows


LOCKSTEP_HEAD = (
    "| loop | scenario | steps | max abs Δu | status mismatches | QP solves | fallbacks | "
    "invalid |\n|---|---|---|---|---|---|---|---|"
)


def lockstep_row(r: LockstepRow) -> str:
    """One Markdown row of :data:`LOCKSTEP_HEAD`."""
    return (
        f"| {r.loop} | {r.scenario} | {r.steps:,} | {r.worst:.1e} | {r.status_mismatches} | "
        f"{r.solves:,} | {r.fallbacks:,} | {r.invalid:,} |"
    )
