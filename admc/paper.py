"""The paper's §4 comparison and its Figs 4-5 RLS convergence, as data (``admc paper``).

Every run is :func:`admc.simulate` on the nonlinear quadrotor with the controllers of
:mod:`admc.loops`; the numbers land in docs/adaptive.md with the command that produced them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from .adaptive import MEASURED_RULE
from .identification import excitation, identify_arx
from .loops import admc_loop, dmc_loop, pid_loop
from .pid import altitude_pid
from .quadrotor import Quadrotor
from .rls import RLS, ARXRegressor
from .scenarios import SAMPLING_TIMES, SCENARIOS, Scenario
from .simulate import simulate

Factory = Callable[[float], Any]

#: The three controllers of §4, as factories of ``dt``.
CONTROLLERS: dict[str, Factory] = {
    "PID": lambda dt: pid_loop(dt),
    "DMC": lambda dt: dmc_loop(dt=dt, solver="daqp"),
    "ADMC": lambda dt: admc_loop(dt=dt, solver="daqp", supervisor=MEASURED_RULE, dither=0.02),
}

#: Which §4 case compares which controllers (the paper's figures).
CASES: dict[str, tuple[str, ...]] = {
    "ramp": ("PID", "DMC", "ADMC"),  # Fig. 7 (paper: PID vs ADMC)
    "sinusoid": ("PID", "DMC", "ADMC"),  # Fig. 8 (paper: PID vs ADMC)
    "disturbance": ("PID", "DMC", "ADMC"),  # Fig. 9
    "noise": ("PID", "DMC", "ADMC"),  # Fig. 10 (paper: PID vs ADMC)
    "payload": ("PID", "DMC", "ADMC"),  # not in the paper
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
    outer = getattr(ctl, "outer", None)
    row["switches"] = len(getattr(outer, "switch_times", []))
    return row


def section4(seed: int = 1, dt: float = 0.025, figures: str | None = None) -> Any:
    """PID vs DMC vs ADMC on every §4 case; one row per (case, controller).

    With ``figures`` (a folder), also writes one PNG per case overlaying the controllers'
    altitude and thrust, the counterparts of the paper's Figs 7-10.
    """
    import pandas as pd

    traces: dict[tuple[str, str], Any] = {}
    rows = [
        _row(case, name, SCENARIOS[case], dt, seed, traces=traces)
        for case, names in CASES.items()
        for name in names
    ]
    if figures is not None:
        write_figures(traces, figures)
    return pd.DataFrame(rows)


#: The paper's figure for each case.
FIGURE_OF = {
    "ramp": "Fig. 7",
    "sinusoid": "Fig. 8",
    "disturbance": "Fig. 9",
    "noise": "Fig. 10",
    "payload": "not in the paper",
}


def write_figures(traces: dict[tuple[str, str], Any], folder: str) -> list[str]:
    """One PNG per case: every controller's altitude over the set-point, and its thrust."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for case in dict.fromkeys(c for c, _ in traces):
        handle = None
        for (c, name), tr in traces.items():
            if c == case:
                handle = tr.plot(axes=None if handle is None else handle["axes"], label=name)
        assert handle is not None
        handle["axes"][0].set_title(f"{case} ({FIGURE_OF.get(case, '')}): PID vs DMC vs ADMC")
        path = out / f"section4_{case}.png"
        handle["fig"].tight_layout()
        handle["fig"].savefig(path, dpi=110)
        plt.close(handle["fig"])
        paths.append(str(path))
    return paths


def sampling_times(seed: int = 1, t_end_fine: float = 6.0) -> Any:
    """§4's observation: the step case at dt = 0.1, 0.025 and 1e-4 s, every controller.

    At 1e-4 s the run is shortened to ``t_end_fine`` seconds (60,000 samples).
    """
    import pandas as pd

    rows = []
    for dt in SAMPLING_TIMES:
        t_end = t_end_fine if dt < 1e-3 else None
        for name in ("PID", "DMC", "ADMC"):
            try:
                rows.append(_row("step", name, SCENARIOS["step"], dt, seed, t_end=t_end))
            except Exception as err:  # a controller that cannot be built at this dt is a result
                rows.append({"case": "step", "controller": name, "dt": dt, "error": str(err)})
    return pd.DataFrame(rows)


def rls_convergence(
    rho: float,
    lam: float = 0.97,
    dt: float = 0.025,
    t_end: float = 30.0,
    pwm: float = 0.1,
    seed: int = 0,
    band: float = 0.05,
) -> dict[str, float]:
    """Figs 4-5: a 1 m altitude step at hover with PWM excitation; RLS from θ(0) = [1, 1, 0].

    The PID-stabilised quadrotor gets a 1 m step in its altitude command at t = 1 s plus a PRBS
    of amplitude ``pwm``; RLS (λ, P(0) = ρI) estimates θ = [a1, a2, b1] online. The reference
    is batch least squares on the same record (:func:`admc.identify_arx`). Returns, per
    parameter, the time it first comes within ``band`` (relative) of the reference and the time
    after which it stays there (``inf``: never for the rest of the record), and the final error.
    """
    plant = Quadrotor()
    pid = altitude_pid(plant.params, dt)
    n = round(t_end / dt)
    cmd = np.where(np.arange(n) * dt >= 1.0, 1.0, 0.0) + excitation("prbs", n, pwm, 8, seed)
    h0 = 1.0
    plant.reset(h0)
    est = RLS(3, lam=lam, rho=rho, theta0=[1.0, 1.0, 0.0])
    reg = ARXRegressor(2, 1)
    thetas = np.empty((n, 3))
    ys = np.empty(n)
    for k in range(n):
        y = plant.altitude() - h0
        ys[k] = y
        thetas[k] = est.update(reg.phi(), y)
        reg.push(y, cmd[k])
        plant.step(pid.step(y + h0, h0 + cmd[k]), dt)
        pid.record_applied(float(plant.last_applied[0]))
    ref = identify_arx(cmd, ys, 2, 1, dt).theta
    rel_all = np.abs(thetas - ref) / np.abs(ref)
    out: dict[str, float] = {"rho": rho, "lambda": lam}
    for j, name in enumerate(("a1", "a2", "b1")):
        outside = np.flatnonzero(rel_all[:, j] > band)
        settle = (outside[-1] + 1) * dt if outside.size else 0.0
        out[f"settle_{name}_s"] = math.inf if outside.size and outside[-1] == n - 1 else settle
        first = np.flatnonzero(rel_all[:, j] <= band)
        out[f"first_{name}_s"] = float(first[0] * dt) if first.size else math.inf
    rel = np.max(rel_all, axis=1)
    return {
        **out,
        "final_rel_error": float(rel[-1]),
        "a1": float(thetas[-1, 0]),
        "a2": float(thetas[-1, 1]),
        "b1": float(thetas[-1, 2]),
        "a1_ref": float(ref[0]),
        "a2_ref": float(ref[1]),
        "b1_ref": float(ref[2]),
    }


def dither_spread(
    cases: tuple[str, ...] = ("disturbance", "payload", "noise"),
    seeds: int = 8,
    dt: float = 0.025,
    seed: int = 1,
) -> Any:
    """ADMC's sensitivity to its PRBS dither: the same case with ``seeds`` dither seeds.

    One row per case: median, min and max IAE and peak deviation, and the switch counts. The
    single-seed §4 rows are one draw from this spread.
    """
    import pandas as pd

    rows = []
    for case in cases:
        runs = []
        for ds in range(seeds):
            ctl = admc_loop(
                dt=dt, solver="daqp", supervisor=MEASURED_RULE, dither=0.02, dither_seed=ds
            )
            sc = SCENARIOS[case]
            tr = simulate(Quadrotor(), ctl, sc, dt=dt, seed=seed)
            t_dist = sc.t_dist if sc.disturbance else (sc.t_mass if sc.mass_change else None)
            m = tr.metrics(t_dist=t_dist)
            runs.append((m["iae"], m.get("peak_deviation", math.nan), len(ctl.outer.switch_times)))
        arr = np.array(runs)
        rows.append(
            {
                "case": case,
                "seeds": seeds,
                "iae_median": float(np.median(arr[:, 0])),
                "iae_min": float(arr[:, 0].min()),
                "iae_max": float(arr[:, 0].max()),
                "peak_median": float(np.median(arr[:, 1])),  # nan where no disturbance
                "switches": ",".join(str(int(v)) for v in arr[:, 2]),
            }
        )
    return pd.DataFrame(rows)
