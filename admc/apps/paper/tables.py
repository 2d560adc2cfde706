"""Tables beside §4: the controllers' margins, small set-point steps, the PID's filter N."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ...models.pid import altitude_pid
from ...models.quadrotor import Quadrotor
from ...sim.loops import admc_loop, dmc_loop, pid_loop
from ...sim.scenarios import SCENARIOS
from ...sim.simulate import simulate


def margins_table(dt: float = 0.025, n_freq: int = 400) -> Any:
    """Gain and phase margins (python-control) of each default controller on the linear loop."""
    import pandas as pd

    from ...models.linear import cascade_margins
    from ...models.pid import altitude_loop_margins

    rows = []
    params = Quadrotor().params
    pid = altitude_pid(params, dt)
    pm = altitude_loop_margins(pid.gains, params)
    rows.append(
        {
            "controller": "PID (loop at the plant input)",
            "outer_gm_db": math.nan,
            "outer_pm_deg": math.nan,
            "sensor_gm_db": pm.gain_margin_db,
            "sensor_lower_gm_db": pm.lower_gain_margin_db,
            "sensor_pm_deg": pm.phase_margin,
            "spectral_radius": math.nan,
        }
    )
    cases = {
        "DMC": (dmc_loop(dt=dt), None),
        "ADMC, nominal mode": (admc_loop(dt=dt), False),
        "ADMC, disturbance mode": (admc_loop(dt=dt), True),
        "DMC-paper (eqs 6-7, p = c = 5)": (dmc_loop("paper", dt=dt, p=5, c=5, alpha=0.0), None),
        "DMC on eqs 6-7, our tuning": (dmc_loop("paper", dt=dt), None),
    }
    for name, (ctl, ff) in cases.items():
        m = cascade_margins(ctl, params, feed_forward=ff, n_freq=n_freq)
        rows.append(
            {
                "controller": name,
                "outer_gm_db": m.outer.gain_margin_db,
                "outer_pm_deg": m.outer.phase_margin,
                "sensor_gm_db": m.sensor.gain_margin_db,
                "sensor_lower_gm_db": m.sensor.lower_gain_margin_db,
                "sensor_pm_deg": m.sensor.phase_margin,
                "spectral_radius": m.spectral_radius,
            }
        )
    return pd.DataFrame(rows)


def small_steps(
    amplitudes: tuple[float, ...] = (0.01, 0.02, 0.1, 0.3, 1.0, 2.0), dt: float = 0.025
) -> Any:
    """Set-point steps of each size for DMC and ADMC, with the default and a wide move box:
    overshoot (%) and the altitude's peak-to-peak over the last 3 s relative to the step."""
    import pandas as pd

    from ...dmc.problem import Constraints

    wide = Constraints(u_min=0.0, u_max=20.0, du_min=-1.0, du_max=1.0)
    rows = []
    makers = {
        "DMC": lambda c: dmc_loop(dt=dt, solver="daqp", constraints=c),
        "ADMC": lambda c: admc_loop(dt=dt, solver="daqp", constraints=c),
        "DMC-paper": lambda c: dmc_loop("paper", dt=dt, solver="daqp", alpha=0.0, constraints=c),
    }
    for name, make in makers.items():
        for box, cons in (("default", None), ("wide |du| <= 1 m", wide)):
            for amp in amplitudes:
                sc = SCENARIOS["step"].with_(amplitude=amp, t_end=15.0)
                tr = simulate(Quadrotor(), make(cons), sc, dt=dt)
                tail = tr.t >= tr.t[-1] - 3.0
                dev = tr.altitude - sc.h0
                rows.append(
                    {
                        "controller": name,
                        "move_box": box,
                        "step_m": amp,
                        "overshoot_pct": float(max(0.0, (dev.max() - amp) / amp * 100)),
                        "tail_ptp_rel": float(np.ptp(tr.altitude[tail]) / amp),
                    }
                )
    return pd.DataFrame(rows)


def pid_filter_table(
    filters: tuple[float, ...] = (20.0, 10.0), seeds: int = 8, dt: float = 0.025
) -> Any:
    """The PID's derivative filter N against noise: for each N, the PID's own margins, and the
    30 s 2 cm-noise hover (altitude std, thrust total variation; medians over ``seeds``) and
    the noise-free disturbance IAE for PID, DMC and ADMC built on that PID."""
    import pandas as pd

    from ...models.linear import cascade_margins
    from ...models.pid import altitude_loop_margins, tune_altitude_pid

    params = Quadrotor().params
    rows = []
    for nf in filters:
        tuning = {"n_filter": nf}
        pm = altitude_loop_margins(tune_altitude_pid(params, dt, n_filter=nf), params)
        makers: dict[str, Callable[[], Any]] = {
            "PID": lambda: pid_loop(dt, n_filter=nf),  # noqa: B023 - used inside the loop
            "DMC": lambda: dmc_loop(dt=dt, solver="daqp", pid_tuning=tuning),  # noqa: B023
            "ADMC": lambda: admc_loop(dt=dt, solver="daqp", pid_tuning=tuning),  # noqa: B023
        }
        dmc_m = cascade_margins(dmc_loop(dt=dt, pid_tuning=tuning), params, n_freq=300)
        for name, make in makers.items():
            std, tv = [], []
            for seed in range(seeds):
                tr = simulate(Quadrotor(), make(), SCENARIOS["hover"], dt=dt, seed=seed)
                std.append(float(np.std(tr.altitude - tr.setpoint)))
                tv.append(tr.metrics()["thrust_tv"])
            dist = simulate(Quadrotor(), make(), SCENARIOS["disturbance"], dt=dt)
            rows.append(
                {
                    "n_filter": nf,
                    "controller": name,
                    "pid_pm_deg": pm.phase_margin,
                    "pid_gm_db": pm.gain_margin_db,
                    "hover_std_median": float(np.median(std)),
                    "hover_thrust_tv_median": float(np.median(tv)),
                    "disturbance_iae": dist.metrics()["iae"],
                    "dmc_sensor_pm_deg": dmc_m.sensor.phase_margin,
                }
            )
    return pd.DataFrame(rows)
