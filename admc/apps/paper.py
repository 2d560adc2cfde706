"""The paper's §4 comparison and its Figs 4-5 RLS convergence, as data (``admc paper``).

Every run is :func:`admc.simulate` on the nonlinear quadrotor with the controllers of
:mod:`admc.sim.loops`; the numbers land in docs/adaptive.md with the command that produced them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from ..estimation.rls import RLS
from ..models.arx import ARXRegressor
from ..models.identification import excitation, identify_arx
from ..models.pid import altitude_pid
from ..models.quadrotor import Quadrotor
from ..sim.loops import admc_loop, dmc_loop, pid_loop
from ..sim.scenarios import SAMPLING_TIMES, SCENARIOS, Scenario
from ..sim.simulate import simulate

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
    outer = getattr(ctl, "outer", None)
    row["switches"] = len(getattr(outer, "switch_times", []))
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


#: The paper's figure for each case.
FIGURE_OF = {
    "ramp": "Fig. 7",
    "sinusoid": "Fig. 8",
    "disturbance": "Fig. 9",
    "noise": "Fig. 10",
    "payload": "not in the paper",
    "payload50": "not in the paper",
    "thrust_loss": "not in the paper",
    "gust": "not in the paper",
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


def rls_history(
    rho: float,
    lam: float = 0.97,
    dt: float = 0.025,
    t_end: float = 30.0,
    pwm: float = 0.1,
    seed: int = 0,
) -> dict[str, Any]:
    """Figs 4-5 as time series: the RLS estimates θ̂(k) of the run of :func:`rls_convergence`.

    Returns ``t`` (s, shape n), ``theta`` (n × 3, the estimate of [a1, a2, b1] after the update
    at ``t``), ``reference`` (3, batch least squares on the same record,
    :func:`admc.identify_arx`), ``command`` (the altitude-command deviation: step plus PRBS) and
    ``altitude`` (the deviation from hover the RLS sees).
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
    return {
        "t": np.arange(n) * dt,
        "theta": thetas,
        "reference": np.asarray(ref, dtype=float),
        "command": cmd,
        "altitude": ys,
        "rho": rho,
        "lambda": lam,
    }


def rls_convergence(
    rho: float,
    lam: float = 0.97,
    dt: float = 0.025,
    t_end: float = 30.0,
    pwm: float = 0.1,
    seed: int = 0,
    band: float = 0.05,
    history: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Figs 4-5: a 1 m altitude step at hover with PWM excitation; RLS from θ(0) = [1, 1, 0].

    The PID-stabilised quadrotor gets a 1 m step in its altitude command at t = 1 s plus a PRBS
    of amplitude ``pwm``; RLS (λ, P(0) = ρI) estimates θ = [a1, a2, b1] online. The reference
    is batch least squares on the same record (:func:`admc.identify_arx`). Returns, per
    parameter, the time it first comes within ``band`` (relative) of the reference and the time
    after which it stays there (``inf``: never for the rest of the record), and the final error.
    ``history``: the output of :func:`rls_history` for the same settings, if already computed.
    """
    h = history if history is not None else rls_history(rho, lam, dt, t_end, pwm, seed)
    thetas, ref = h["theta"], h["reference"]
    n = thetas.shape[0]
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


# --------------------------------------------------------------------------- seed statistics

#: Every comparison case of :func:`seed_statistics`: §4's and the plant changes it leaves out.
STAT_CASES = (
    "step",
    "ramp",
    "sinusoid",
    "disturbance",
    "noise",
    "payload",
    "payload50",
    "thrust_loss",
    "gust",
    "hover",
)
#: Controllers of the statistics: ours and the paper's exact configuration (p = c = 5, eqs 6-7).
#: Factories of ``(dt, seed)``; the seed draws the paper variant's dither.
STAT_CONTROLLERS: dict[str, Callable[[float, int], Any]] = {
    "PID": lambda dt, seed: pid_loop(dt),
    "DMC": lambda dt, seed: dmc_loop(dt=dt, solver="daqp"),
    "ADMC": lambda dt, seed: admc_loop(dt=dt, solver="daqp"),
    "DMC-paper": lambda dt, seed: dmc_loop("paper", dt=dt, solver="daqp", p=5, c=5, alpha=0.0),
    "ADMC-paper": lambda dt, seed: admc_loop(
        dt=dt, variant="paper", solver="daqp", p=5, c=5, alpha=0.0, dither_seed=seed
    ),
}


def _event_window(sc: Scenario) -> tuple[float, float] | None:
    """When the plant is disturbed: the step force, the payload, the thrust loss or the gust."""
    if sc.disturbance:
        return sc.t_dist, sc.t_dist + sc.dist_duration
    if sc.mass_change is not None:
        return sc.t_mass, math.inf
    if sc.thrust_efficiency is not None:
        return sc.t_thrust, math.inf
    if sc.gust_std:
        return sc.t_gust, sc.t_gust + sc.gust_duration
    return None


def _stat_run(job: tuple[str, str, int, float, float]) -> dict[str, Any]:
    """One (case, controller, seed) run as plain data: metrics and the supervisor's record."""
    case, name, seed, dt, noise = job
    sc = SCENARIOS[case]
    if noise:
        sc = sc.with_(noise_std=max(sc.noise_std, noise))
    ctl = STAT_CONTROLLERS[name](dt, seed)
    tr = simulate(Quadrotor(), ctl, sc, dt=dt, seed=seed)
    window = _event_window(sc)
    m = tr.metrics(t_dist=window[0] if window else None)
    switches = (
        [(k * dt, mode) for k, mode in getattr(ctl.outer, "switch_times", [])]
        if hasattr(ctl, "outer")
        else []
    )
    row: dict[str, Any] = {
        "case": case,
        "noise": noise,
        "controller": name,
        "seed": seed,
        "iae": m["iae"],
        "overshoot": m["overshoot"],
        "peak_deviation": m.get("peak_deviation", math.nan),
        "altitude_std": float(np.std(tr.altitude - tr.setpoint)),
        "thrust_tv": m["thrust_tv"],
        "switches": len(switches),
    }
    # the supervisor against the event: false switches, detection delay, return time
    false, delay, ret = 0, math.nan, math.nan
    for t, mode in switches:
        if window is None or t < window[0]:
            false += 1
        elif mode == "disturbance" and math.isnan(delay):
            delay = t - window[0]
        elif mode == "nominal" and t >= window[1] and math.isnan(ret):
            ret = t - window[1]
        elif mode == "nominal" and t < window[1] and not sc.gust_std:
            false += 1  # left the disturbance mode while a step disturbance lasted
    row.update({"false_switches": false, "detection_delay": delay, "return_time": ret})
    return row


def seed_statistics(
    seeds: int = 16,
    noise_levels: tuple[float, ...] = (0.0, 0.01),
    dt: float = 0.025,
    cases: tuple[str, ...] = STAT_CASES,
    controllers: tuple[str, ...] = tuple(STAT_CONTROLLERS),
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Any:
    """Every controller on every case over ``seeds`` seeds (noise, gust and dither draws).

    ``noise_levels``: the case as defined (0.0) and with at least this sensor noise added
    (m), so that every comparison is a distribution. A run with nothing random in it (a
    noise-free case without gust, a controller without dither) is run once: every seed gives
    the same trace. The paper's configurations (``*-paper``) run on the cases as defined only.
    Returns one row per run (pandas); see :func:`summarize_statistics`. Runs go to a process
    pool of ``workers`` (default: the CPUs).
    """
    import os
    from concurrent.futures import ProcessPoolExecutor

    import pandas as pd

    jobs = []
    for noise in noise_levels:
        for case in cases:
            sc = SCENARIOS[case]
            if noise and sc.noise_std >= noise:
                continue  # already noisy: the clean family has it
            for name in controllers:
                if noise and name.endswith("-paper"):
                    continue  # the paper's configuration: its own clean family only
                random = sc.noise_std > 0 or sc.gust_std > 0 or noise > 0
                if not random and name != "ADMC-paper":
                    jobs.append((case, name, 0, dt, noise))  # deterministic: one run is all
                else:
                    jobs.extend((case, name, seed, dt, noise) for seed in range(seeds))
    rows: list[dict[str, Any]] = []
    from .interrupt import ignore_sigint

    n = workers or os.cpu_count() or 1
    with ProcessPoolExecutor(max_workers=n, initializer=ignore_sigint) as pool:
        for i, row in enumerate(pool.map(_stat_run, jobs, chunksize=4), start=1):
            rows.append(row)
            if progress is not None:
                progress(i, len(jobs))
    return pd.DataFrame(rows)


def summarize_statistics(runs: Any) -> Any:
    """Per (noise, case, controller): median IAE and its 10-90 % range, the paired per-seed
    IAE ratio to DMC (median and worst seed), altitude std, thrust TV, and the supervisor's
    switches, false switches, detection delay and return time (medians; max where a count)."""
    import pandas as pd

    out = []
    for (noise, case, name), g in runs.groupby(["noise", "case", "controller"], sort=False):
        base = runs[(runs.noise == noise) & (runs.case == case) & (runs.controller == "DMC")]
        b = base.set_index("seed")["iae"]
        own = g.set_index("seed")["iae"]
        paired = own / (b.reindex(own.index) if len(b) > 1 else float(b.iloc[0]))
        out.append(
            {
                "noise": noise,
                "case": case,
                "controller": name,
                "iae_median": float(g.iae.median()),
                "iae_p10": float(g.iae.quantile(0.1)),
                "iae_p90": float(g.iae.quantile(0.9)),
                "iae_max_over_min": float(g.iae.max() / g.iae.min())
                if g.iae.min() > 0
                else math.nan,
                "ratio_to_dmc_median": float(paired.median()),
                "ratio_to_dmc_worst": float(paired.max()),
                "worst_vs_dmc_worst": float(g.iae.max() / base.iae.max()),
                "altitude_std_median": float(g.altitude_std.median()),
                "thrust_tv_median": float(g.thrust_tv.median()),
                "switches_max": int(g.switches.max()),
                "false_switches_total": int(g.false_switches.sum()),
                "detection_delay_max": float(g.detection_delay.max()),
                "return_time_max": float(g.return_time.max()),
                "runs": len(g),
            }
        )
    return pd.DataFrame(out)


# --------------------------------------------------------------------------- margins, small steps


def margins_table(dt: float = 0.025, n_freq: int = 400) -> Any:
    """Gain and phase margins (python-control) of each default controller on the linear loop."""
    import pandas as pd

    from ..models.linear import cascade_margins
    from ..models.pid import altitude_loop_margins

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

    from ..dmc.problem import Constraints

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

    from ..models.linear import cascade_margins
    from ..models.pid import altitude_loop_margins, tune_altitude_pid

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
