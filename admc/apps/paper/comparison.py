"""The paper's §4 comparison: PID vs DMC vs ADMC on every case, and §4's sampling times.

Every run is :func:`admc.simulate` on the nonlinear quadrotor with the controllers of
:mod:`admc.sim.loops`; the figures (the counterparts of the paper's Figs 7-10) are
:mod:`.plots`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ...models.quadrotor import Quadrotor
from ...sim.loops import admc_loop, dmc_loop, pid_loop
from ...sim.scenarios import SAMPLING_TIMES, SCENARIOS, Scenario
from ...sim.simulate import simulate
from .plots import write_figures

Factory = Callable[[float], Any]

#: The three controllers of §4, as factories of ``dt``.
CONTROLLERS: dict[str, Factory] = {
    "PID": lambda dt: pid_loop(dt),
    "DMC": lambda dt: dmc_loop(dt=dt, solver="daqp"),
    "ADMC": lambda dt: admc_loop(dt=dt, solver="daqp"),
}

#: Which §4 case compares which controllers (the paper's figures).
CASES: dict[str, tuple[str, ...]] = {
    "ramp": ("PID", "DMC", "ADMC"),  # Fig. 7 (paper: PID vs ADMC)
    "sinusoid": ("PID", "DMC", "ADMC"),  # Fig. 8 (paper: PID vs ADMC)
    "disturbance": ("PID", "DMC", "ADMC"),  # Fig. 9
    "noise": ("PID", "DMC", "ADMC"),  # Fig. 10 (paper: PID vs ADMC)
    "payload": ("PID", "DMC", "ADMC"),  # not in the paper
    "payload50": ("PID", "DMC", "ADMC"),  # not in the paper
    "thrust_loss": ("PID", "DMC", "ADMC"),  # not in the paper
    "gust": ("PID", "DMC", "ADMC"),  # not in the paper
}


def _row(
    case: str,
    name: str,
    scenario: Scenario,
    dt: float,
    seed: int,
    t_end: float | None = None,
    traces: dict[tuple[str, str], Any] | None = None,
) -> dict[str, Any]:
    ctl = CONTROLLERS[name](dt)
    tr = simulate(Quadrotor(), ctl, scenario, dt=dt, t_end=t_end, seed=seed)
    if traces is not None:
        traces[(case, name)] = tr
    t_dist = (
        scenario.t_dist
        if scenario.disturbance
        else (scenario.t_mass if scenario.mass_change else None)
    )
    m = tr.metrics(t_dist=t_dist)
    tail = tr.t >= tr.t[-1] - 5.0
    row = {
        "case": case,
        "controller": name,
        "dt": dt,
        **m,
        "altitude_std_tail": float(np.std(tr.altitude[tail] - tr.setpoint[tail])),
        "thrust_std_tail": float(np.std(tr.thrust[tail])),
    }
    row["switches"] = len(getattr(ctl, "switch_times", []))  # Cascade: adaptation's or outer's
    return row


def section4(
    seed: int = 1,
    dt: float = 0.025,
    figures: str | None = None,
    traces: dict[tuple[str, str], Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """PID vs DMC vs ADMC on every §4 case; one row per (case, controller).

    With ``figures`` (a folder), also writes one PNG per case overlaying the controllers'
    altitude and thrust, the counterparts of the paper's Figs 7-10. ``traces``: a dict that
    receives each run's :class:`admc.Trace` under ``(case, controller)``. ``progress(done,
    total)`` is called after each run.
    """
    import pandas as pd

    traces = {} if traces is None else traces
    jobs = [(case, name) for case, names in CASES.items() for name in names]
    rows = []
    for i, (case, name) in enumerate(jobs, start=1):
        rows.append(_row(case, name, SCENARIOS[case], dt, seed, traces=traces))
        if progress is not None:
            progress(i, len(jobs))
    if figures is not None:
        write_figures(traces, figures)
    return pd.DataFrame(rows)


def sampling_times(
    seed: int = 1,
    t_end_fine: float = 6.0,
    traces: dict[tuple[str, str], Any] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """§4's observation: the step case at dt = 0.1, 0.025 and 1e-4 s, every controller.

    At 1e-4 s the run is shortened to ``t_end_fine`` seconds (60,000 samples). ``traces``
    receives each run's :class:`admc.Trace` under ``(f"step dt={dt:g}", controller)``;
    ``progress(done, total)`` is called after each run.
    """
    import pandas as pd

    rows = []
    jobs = [(dt, name) for dt in SAMPLING_TIMES for name in ("PID", "DMC", "ADMC")]
    for i, (dt, name) in enumerate(jobs, start=1):
        t_end = t_end_fine if dt < 1e-3 else None
        one: dict[tuple[str, str], Any] = {}
        try:
            rows.append(_row("step", name, SCENARIOS["step"], dt, seed, t_end=t_end, traces=one))
        except Exception as err:  # a controller that cannot be built at this dt is a result
            rows.append({"case": "step", "controller": name, "dt": dt, "error": str(err)})
        if traces is not None and one:
            traces[(f"step dt={dt:g}", name)] = one[("step", name)]
        if progress is not None:
            progress(i, len(jobs))
    return pd.DataFrame(rows)
