r"""``admc bench cases``: the adaptive benchmark at the paper's noise levels (docs/adaptive.md).

Every controller of :data:`CONTROLLERS` flies every case of :data:`CASES` at 0, 1 and 2 cm of
altimeter noise, over seeds 0 … n−1 (the noise-free runs of deterministic cases once: they do
not depend on the seed). Controllers with a filter declare :math:`\sigma_y` = the case's noise,
floored at :data:`SIGMA_FLOOR` (an altimeter's resolution: σ_y must be > 0). Each run is one row
of a CSV written as it finishes and read back on a rerun (nothing is run twice); the summary
pairs the runs per seed and gives, per case, noise level and controller, the median, the range
and the worst seed of the ratio to DMC₀ and to the filtered DMC, with the per-run metrics of
:func:`run_metrics`.

The oracle is the filtered DMC told the truth: the PID's gains scaled by the true effective
mass and its feed-forward the true force (:class:`OracleAdaptation`): the floor no estimator
can beat.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from ...exceptions import ProblemError

#: The controllers of the benchmark, by name (docs/adaptive.md, "The benchmark").
CONTROLLERS = (
    "PID",
    "PID+filter",
    "DMC0",
    "DMC+filter",
    "ADMC",
    "ADMC-paper",
    "oracle",
    "DMC-robust",
    "ADMC-robust",
)
#: Noise levels (m).
NOISE_LEVELS = (0.0, 0.01, 0.02)
#: The declared noise of a filter is the case's, at least this (m).
SIGMA_FLOOR = 0.005
#: The fields of one row.
FIELDS = (
    "case",
    "group",
    "noise",
    "seed",
    "controller",
    "iae",
    "peak",
    "back_5cm",
    "back_2cm",
    "limit_share",
    "oscillating",
    "switches",
    "faults",
    "status",
)
#: The fields that hold numbers (the CSV reads back as strings).
NUMERIC_FIELDS = tuple(f for f in FIELDS if f not in ("case", "group", "controller", "status"))


def _cases() -> dict[str, str]:
    from ...sim.scenarios import NO_CHANGE_CASES, PLANT_CHANGE_CASES, SENSOR_FAULT_CASES

    out = dict.fromkeys(PLANT_CHANGE_CASES, "plant change")
    out.update(dict.fromkeys(NO_CHANGE_CASES, "no change"))
    out.update(dict.fromkeys(SENSOR_FAULT_CASES, "sensor fault"))
    return out


#: Case name -> group ("plant change", "no change", "sensor fault").
CASES = _cases()


class OracleAdaptation:
    """The truth of a scenario fed to the filtered cascade: the PID's gains for the true
    effective mass :math:`M = m/\\eta`, its feed-forward the true :math:`Mg - F/\\eta`, and the
    filter's model mass :math:`M` (the same interface as
    :class:`admc.adaptive.physical.PhysicalAdaptation`)."""

    def __init__(self, scenario: Any, dt: float, params: Any = None) -> None:
        from ...models.quadrotor import QuadrotorParams

        self.params = params or QuadrotorParams()
        self.scenario, self.dt = scenario, dt
        self.k = 0
        self.mode = "nominal"
        self.model_mass = self.params.mass
        self.switch_times: list[tuple[int, str]] = []
        self._gust = np.zeros(round(scenario.t_end / dt) + 2)

    def set_gust(self, gust: np.ndarray) -> None:
        """The gust force the run will see (the same draw as simulate's)."""
        self._gust = gust

    def swap(self, estimator: Any) -> Any:
        t = self.k * self.dt
        mass = self.scenario.mass(t, self.params.mass) / self.scenario.efficiency(t)
        if abs(mass / self.model_mass - 1.0) > 1e-9:
            estimator = estimator.with_mass(mass)
            self.model_mass = mass
        return estimator

    def update(self, estimator: Any, pid: Any) -> None:
        t = self.k * self.dt
        eta = self.scenario.efficiency(t)
        force = self.scenario.disturbance_force(t) + float(
            self._gust[min(self.k, self._gust.size - 1)]
        )
        pid.set_gain_scale(self.model_mass / self.params.mass)
        pid.set_feed_forward(self.model_mass * self.params.gravity - force / eta)
        self.k += 1


def make_controller(name: str, noise: float, scenario: Any = None, seed: int | None = None) -> Any:
    """One controller of :data:`CONTROLLERS` for a case at noise ``noise`` (m)."""
    from ...sim.loops import admc_loop, dmc_loop, pid_loop
    from ...sim.presets import ROBUST_ADMC, ROBUST_TUNING

    sigma = max(noise, SIGMA_FLOOR)
    if name == "PID":
        return pid_loop()
    if name == "PID+filter":
        return pid_loop(sigma_y=sigma)
    if name == "DMC0":
        return dmc_loop(solver="daqp")
    if name == "DMC+filter":
        return dmc_loop(solver="daqp", sigma_y=sigma, alpha=0.7)
    if name == "ADMC":
        return admc_loop(solver="daqp", variant="physical", sigma_y=sigma)
    if name == "DMC-robust":
        return dmc_loop(solver="daqp", sigma_y=sigma, **ROBUST_TUNING)
    if name == "ADMC-robust":
        return admc_loop(solver="daqp", variant="physical", sigma_y=sigma, **ROBUST_ADMC)
    if name == "ADMC-paper":
        return admc_loop(solver="daqp", variant="paper")
    if name == "oracle":
        ctl = dmc_loop(solver="daqp", sigma_y=sigma, alpha=0.7)
        oracle = OracleAdaptation(scenario, 0.025)
        gust_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        n = round(scenario.t_end / 0.025)
        oracle.set_gust(scenario.gust_force(n, 0.025, gust_rng))
        ctl.adaptation = oracle
        ctl.name = "oracle"
        return ctl
    raise ValueError(f"controller: expected one of {CONTROLLERS}, got {name!r}")


def run_metrics(trace: Any, scenario: Any, sigma: float) -> dict[str, float]:
    r"""The benchmark's metrics of one run.

    ``iae`` (m·s, the whole run); ``peak`` the largest :math:`|h - h^{sp}|` after the onset
    (the scenario's disturbance or fault; the whole run without one); ``back_5cm`` /
    ``back_2cm`` the time from the onset to the last sample outside the band before the event
    ends (0: never left it; the trace's end: never back); ``limit_share`` the share of samples
    with the applied thrust on 0 or :math:`T_{max}` from 2 s after the onset; ``oscillating``
    1 if the tracking error's standard deviation over the last 8 s exceeds
    :math:`3\sigma_y + 1` cm (the altitude's own, for a constant set-point: a moving reference
    is not an oscillation).
    """
    from ...models.quadrotor import QuadrotorParams

    t, h, sp = trace.t, trace.altitude, trace.setpoint
    e = np.abs(h - sp)
    onset = scenario.onset
    end = t[-1]
    if scenario.sensor_fault != "none":
        onset = scenario.t_fault
        end = min(end, scenario.t_fault + max(scenario.fault_duration, 0.0) + 10.0)
    elif scenario.disturbance:
        end = min(end, scenario.t_dist + scenario.dist_duration)
    if onset is None:
        onset = 0.0
    after = t >= onset
    window = after & (t <= end)

    def back(band: float) -> float:
        out = np.flatnonzero(window & (e > band))
        return float(t[out[-1]] + trace.dt - onset) if out.size else 0.0

    from ...sim import metrics

    t_max = QuadrotorParams().max_thrust
    return {
        "iae": float(trace.metrics()["iae"]),
        "peak": float(e[after].max()) if after.any() else 0.0,
        "back_5cm": back(0.05),
        "back_2cm": back(0.02),
        "limit_share": metrics.limit_share(t, trace.thrust, 0.0, t_max, onset + 2.0),
        "oscillating": metrics.oscillating(t, h, sp, sigma),
    }


def run_one(
    case: str, noise: float, seed: int, controller: str, engine: str = "python"
) -> dict[str, Any]:
    """One row (plain data; never raises: a failure is its ``status``). ``engine="c"`` flies
    a controller with a C path in C (:func:`admc.simulate`'s ``engine``: the same trace to
    rounding) and the others (the oracle, the paper's scheme) in Python."""
    from ...codegen.exceptions import ExportError
    from ...models.quadrotor import Quadrotor
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    row: dict[str, Any] = {
        "case": case,
        "group": CASES[case],
        "noise": noise,
        "seed": seed,
        "controller": controller,
        "status": "ok",
    }
    try:
        scenario = SCENARIOS[case].with_(noise_std=noise)
        ctl = make_controller(controller, noise, scenario, seed)
        flown_in_c = engine == "c"
        try:
            trace = simulate(Quadrotor(), ctl, scenario, seed=seed, engine=engine)  # type: ignore[arg-type]
        except ExportError:  # no C path for this controller: the Python engine
            trace = simulate(Quadrotor(), ctl, scenario, seed=seed)
            flown_in_c = False
        row.update(run_metrics(trace, scenario, noise))
        if flown_in_c:  # the object passed was not stepped: the counts are the trace's
            row.update(_trace_counts(trace))
        else:
            row["switches"] = len(getattr(ctl, "switch_times", []))
            row["faults"] = getattr(ctl, "n_faults", 0)
        if not math.isfinite(row["iae"]) or row["peak"] > 1e3:
            row["status"] = "diverged"
    except Exception as err:  # a run's failure is its row
        row["status"] = f"error: {type(err).__name__}: {err}"[:200]
    return row


def _trace_counts(trace: Any) -> dict[str, int]:
    """``switches`` (the ``mode`` column's changes) and ``faults`` (samples whose
    ``sensor_fault`` rejected the reading) of a trace: what ``switch_times`` and ``n_faults``
    count on the controller (tests/test_bench_cases.py checks they agree)."""
    from ...estimation.vertical import ACCEPTED

    out = {"switches": 0, "faults": 0}
    mode = trace.extra.get("mode")
    if mode is not None:
        m = np.asarray(mode).astype(str)
        out["switches"] = int(np.count_nonzero(m[1:] != m[:-1]))
    fault = trace.extra.get("sensor_fault")
    if fault is not None:
        f = np.asarray(fault).astype(str)
        out["faults"] = int(np.count_nonzero(~np.isin(f, list(ACCEPTED))))
    return out


def plan(seeds: int, cases: Iterable[str] | None = None) -> list[tuple[str, float, int, str]]:
    """Every (case, noise, seed, controller) to run; noise-free deterministic cases once."""
    from ..._validate import MAX_SEEDS, size
    from ...sim.scenarios import SCENARIOS

    seeds = size("seeds", seeds, MAX_SEEDS, "the number of seeds")
    out = []
    for case in cases or CASES:
        for noise in NOISE_LEVELS:
            random = noise > 0 or SCENARIOS[case].gust_std > 0
            for seed in range(seeds if random else 1):
                out += [(case, noise, seed, c) for c in CONTROLLERS]
    return out


def _key(case: str, noise: float, seed: int, controller: str) -> str:
    return f"{case}|{noise:g}|{seed}|{controller}"


def run(
    out_csv: str | Path,
    seeds: int = 32,
    workers: int | None = None,
    cases: Iterable[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    engine: str = "python",
) -> list[dict[str, Any]]:
    """Run the benchmark into ``out_csv`` (appended row by row, resumed); returns all rows.
    ``engine``: :func:`run_one`'s (a row does not say which engine flew it: they agree to
    rounding, tests/test_codegen_admc.py).

    Resuming: a last row cut short (the run killed while writing it) is dropped and run again;
    a file whose header is not :data:`FIELDS` is not a result file of this benchmark, and is
    admc's :class:`~admc.exceptions.ProblemError` naming it before any run."""
    path = Path(out_csv)
    done: dict[str, dict[str, Any]] = {}
    if path.exists():
        _drop_partial_row(path)
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is not None and list(reader.fieldnames) != list(FIELDS):
                raise ProblemError(
                    f"csv: {path} is not a result file of admc bench cases (its columns are "
                    f"{','.join(reader.fieldnames)[:80]}...)"
                )
            for r in reader:
                done[_key(r["case"], float(r["noise"]), int(r["seed"]), r["controller"])] = r
    todo = [p for p in plan(seeds, cases) if _key(*p) not in done]
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists() or path.stat().st_size == 0
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS, lineterminator="\n")
        if new:
            writer.writeheader()
        n_workers = workers or max(1, (os.cpu_count() or 1))
        with ProcessPoolExecutor(n_workers) as pool:
            futures = [pool.submit(run_one, *p, engine) for p in todo]
            for i, fut in enumerate(as_completed(futures), 1):
                row = fut.result()
                writer.writerow({k: row.get(k, "") for k in FIELDS})
                f.flush()
                done[_key(row["case"], row["noise"], row["seed"], row["controller"])] = row
                if progress is not None:
                    progress(i, len(todo))
    return list(done.values())


def _drop_partial_row(path: Path) -> None:
    """Cut a file back to its last complete line (a row is written with its newline)."""
    with path.open("rb+") as f:
        data = f.read()
        if data and not data.endswith(b"\n"):
            f.truncate(data.rfind(b"\n") + 1)


def summary(rows: Iterable[dict[str, Any]]) -> Any:
    """Per case, noise and controller: medians and worst seeds, paired ratios (a DataFrame)."""
    import pandas as pd

    df = pd.DataFrame(list(rows))
    for c in NUMERIC_FIELDS:
        df[c] = pd.to_numeric(df[c], errors="coerce")
    df["seed"] = df["seed"].astype(int)
    idx = ["case", "noise", "seed"]
    base = df[df.controller == "DMC0"].set_index(idx)["iae"]
    filt = df[df.controller == "DMC+filter"].set_index(idx)["iae"]
    df = df.set_index(idx)
    df["vs_dmc0"] = df["iae"] / base.reindex(df.index)
    df["vs_filtered"] = df["iae"] / filt.reindex(df.index)
    df = df.reset_index()
    agg = df.groupby(["group", "case", "noise", "controller"]).agg(
        runs=("iae", "size"),
        iae=("iae", "median"),
        vs_dmc0=("vs_dmc0", "median"),
        vs_dmc0_worst=("vs_dmc0", "max"),
        vs_filtered=("vs_filtered", "median"),
        vs_filtered_worst=("vs_filtered", "max"),
        peak=("peak", "median"),
        peak_worst=("peak", "max"),
        back_5cm=("back_5cm", "median"),
        back_5cm_worst=("back_5cm", "max"),
        back_2cm=("back_2cm", "median"),
        back_2cm_worst=("back_2cm", "max"),
        limit_share=("limit_share", "median"),
        oscillating=("oscillating", "sum"),
        switches=("switches", "sum"),
        faults=("faults", "sum"),
    )
    return agg.reset_index()


def to_markdown(table: Any, noise_levels: Iterable[float] = NOISE_LEVELS) -> str:
    """The summary as one markdown table per group: IAE ratio to DMC₀ (median, worst seed) and
    to the filtered DMC, peak, time back within ±5 cm and ±2 cm, the share of samples on a
    thrust limit, oscillating runs, switches and the samples the filter rejected (summed over
    the runs)."""
    lines = []
    for group in ("plant change", "no change", "sensor fault"):
        part = table[table.group == group]
        if part.empty:
            continue
        lines += [
            f"\n### {group}\n",
            "| case | noise (cm) | controller | runs | IAE | /DMC₀ median (worst) "
            "| /DMC+filter median (worst) | peak (worst) m | back ±5 cm s (worst) "
            "| back ±2 cm s (worst) | at a limit | oscillating | switches | rejected samples |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in part.itertuples():
            lines.append(
                f"| {r.case} | {r.noise * 100:g} | {r.controller} | {r.runs} | {r.iae:.3f} "
                f"| {r.vs_dmc0:.2f} ({r.vs_dmc0_worst:.2f}) "
                f"| {r.vs_filtered:.2f} ({r.vs_filtered_worst:.2f}) "
                f"| {r.peak:.3f} ({r.peak_worst:.3f}) | {r.back_5cm:.2f} ({r.back_5cm_worst:.2f}) "
                f"| {r.back_2cm:.2f} ({r.back_2cm_worst:.2f}) "
                f"| {r.limit_share:.3f} | {int(r.oscillating)} | {int(r.switches)} "
                f"| {int(r.faults)} |"
            )
    return "\n".join(lines)
