"""``admc report``: the PID / DMC / ADMC comparison as one self-contained HTML report.

:func:`write_report` runs the paper's cases (:mod:`admc.apps.paper`), what the paper leaves out
(the QP against the closed forms under active limits, each backend's step time, a horizon and
weight sweep, the seed statistics, the margins) and writes into one folder::

    index.html        inline CSS, no network, relative links only
    fig/*.png         the figures (fixed metadata: same data, same bytes)
    metrics.json      every deterministic number, sorted keys, 6 significant digits
    traces/*.csv      the closed-loop traces (Trace.to_pandas; compute_time is wall time)
    timings.csv       the machine-dependent timings (also shown in index.html, labelled)

The same seeds give byte-identical ``metrics.json`` and figures: nothing that depends on the
clock goes into either (compute times and deadline misses are in the HTML and CSV only).
"""

from __future__ import annotations

import html
import json
import math
import os
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import AdmcError, ProblemError

Progress = Callable[[str, int, int], None]

#: Significant digits of every float in metrics.json.
DIGITS = 6
#: Figs 4-5: P(0) = ρI.
RLS_RHOS = (1e6, 1e4)
RLS_BAND = 0.05
#: The horizon / weight sweep (DMC, c = min(5, p)).
HEATMAP_P = (5, 10, 20, 40)
HEATMAP_R = (1e-3, 1e-2, 1e-1, 1.0)
#: Horizon pairs of the backend timing.
BENCH_HORIZONS = ((20, 5), (60, 20))
#: The paper's sampling time: the per-step budget (s).
BUDGET_S = 0.025
#: Closed loop under active limits: the eq. (20) closed form, its clipped variant and a QP.
SOLVER_COMPARISON = ("closed-form", "closed-form-clipped", "daqp")
PACKAGES = (
    "numpy",
    "scipy",
    "casadi",
    "osqp",
    "daqp",
    "qpsolvers",
    "control",
    "matplotlib",
    "pandas",
)
#: Trace columns that are wall-clock timings (machine noise): kept out of metrics.json.
TIMING_KEYS = ("compute_median_us", "compute_p99_us", "compute_max_us", "deadline_misses")


# --------------------------------------------------------------------------- output folder


def _prepare(out: str | Path) -> Path:
    """The output folder, created if needed; :class:`ProblemError` if it cannot be used."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ProblemError(f"out: {str(path)!r} is an existing file, not a folder")
    try:
        for sub in ("", "fig", "traces"):
            (path / sub).mkdir(parents=True, exist_ok=True)
        probe = path / ".admc-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise ProblemError(f"out: cannot write to {str(path)!r} ({err.strerror or err})") from err
    return path


# --------------------------------------------------------------------------- JSON


def _clean(x: Any) -> Any:
    """Plain JSON data: floats to ``DIGITS`` significant digits, NaN to null, ±inf to a string."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_clean(v) for v in x.tolist()]
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return float(f"{v:.{DIGITS}g}")
    return x


def _records(df: Any, drop: Sequence[str] = TIMING_KEYS) -> list[dict[str, Any]]:
    return [{k: v for k, v in row.items() if k not in drop} for row in df.to_dict(orient="records")]


# --------------------------------------------------------------------------- HTML helpers


def _fmt(v: Any, digits: int = 3) -> str:
    if isinstance(v, float | np.floating):
        v = float(v)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "never" if v > 0 else "−∞"
        return f"{v:.{digits}g}"
    return html.escape(str(v))


def _table(
    rows: list[dict[str, Any]], cols: Sequence[str], heads: Sequence[str] | None = None
) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in (heads or cols))
    body = "".join(
        "<tr>" + "".join(f"<td>{_fmt(r.get(c, math.nan))}</td>" for c in cols) + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _bar(seconds: float, budget: float = BUDGET_S) -> str:
    """A log-scale bar from 1 µs to the budget (full width = the budget)."""
    if not (math.isfinite(seconds) and seconds > 0):
        return ""
    frac = math.log10(max(seconds, 1e-6) / 1e-6) / math.log10(budget / 1e-6)
    cls = "bar over" if seconds > budget else "bar"
    return f'<div class="{cls}"><span style="width:{min(frac, 1.0) * 100:.1f}%"></span></div>'


def _verdict(figure: str, claim: str, measured: str, verdict: str, why: str = "") -> dict[str, str]:
    return {"figure": figure, "claim": claim, "measured": measured, "verdict": verdict, "why": why}


def _verdict_html(v: dict[str, str]) -> str:
    ok = v["verdict"].split(" ")[0] in ("holds", "met", "yes")
    cls = "ok" if ok else "no"
    why = f"<br><small>{html.escape(v['why'])}</small>" if v.get("why") else ""
    return (
        '<table class="claim"><tr><th>paper\'s claim</th><th>measured</th><th>verdict</th></tr>'
        f"<tr><td>{html.escape(v['claim'])}</td><td>{html.escape(v['measured'])}</td>"
        f'<td class="{cls}">{html.escape(v["verdict"])}{why}</td></tr></table>'
    )


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:0 auto;
padding:0 1.2em 3em;color:#222;line-height:1.4}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
header dl{display:grid;grid-template-columns:max-content 1fr;gap:.1em 1em;font-size:.9em}
header dt{font-weight:600} header dd{margin:0}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f3f3f3} td:first-child,th:first-child{text-align:left}
table.claim{width:100%} table.claim td,table.claim th{text-align:left;vertical-align:top;width:33%}
td.ok{background:#e6f4e6} td.no{background:#fbeaea}
img{max-width:100%;height:auto;border:1px solid #eee}
.bar{width:220px;height:.8em;background:#eee;display:inline-block}
.bar span{display:block;height:100%;background:#4a8}
.bar.over span{background:#c44}
.timing{background:#fff8e0;padding:.3em .6em;border-left:3px solid #e0b000;font-size:.9em}
nav a{margin-right:.8em} small{color:#555}
"""


# --------------------------------------------------------------------------- the report


def _versions() -> dict[str, str]:
    from .. import __version__

    out = {"admc": __version__}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


class _SideMargins:
    """:func:`admc.apps.paper.margins_table` in a child interpreter whose BLAS runs one thread.

    The margins (large state-space frequency responses) slow down several-fold when a
    multithreaded OpenBLAS shares two busy cores with the statistics' pool, and a thread count
    can only be set before numpy loads: hence a fresh ``python -c`` (not a spawned pool, which
    would re-run an unguarded ``__main__``), started before the statistics and read after.
    """

    def __init__(self, n_freq: int) -> None:
        import subprocess
        import sys

        env = dict(os.environ)
        env.update(
            dict.fromkeys(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), "1")
        )
        code = (
            "import pickle, sys; from admc.apps import paper; "
            f"sys.stdout.buffer.write(pickle.dumps(paper.margins_table(n_freq={int(n_freq)})))"
        )
        self.proc = subprocess.Popen(
            [sys.executable, "-c", code],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
            cwd=str(Path(__file__).resolve().parents[1]),
        )

    def result(self) -> Any:
        import pickle

        out, err = self.proc.communicate()
        if self.proc.returncode != 0:
            tail = err.decode(errors="replace").strip().splitlines()[-1:]
            raise AdmcError(f"margins: the child process failed: {' '.join(tail)}")
        return pickle.loads(out)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def write_report(
    out: str | Path,
    *,
    seeds: int = 16,
    progress: Progress | None = None,
    trace_seed: int = 1,
    stat_cases: Sequence[str] | None = None,
    t_end_fine: float = 6.0,
    bench_steps: int = 1000,
    bench_horizons: Sequence[tuple[int, int]] = BENCH_HORIZONS,
    heatmap_p: Sequence[int] = HEATMAP_P,
    heatmap_r: Sequence[float] = HEATMAP_R,
    margins_n_freq: int = 400,
    margins: bool = True,
    workers: int | None = None,
    studies: Sequence[str | Path] = (),
) -> Path:
    """Build the comparison report in the folder ``out``; returns the path of index.html.

    Parameters
    ----------
    out
        The folder (created if missing; files of an earlier report are overwritten).
    seeds
        Seeds 0 … seeds−1 of the statistics (:func:`admc.apps.paper.seed_statistics`).
    progress
        ``progress(stage, done, total)``, called as each stage advances.
    trace_seed
        The noise seed of the single traces (Figs 7-10, the sampling-time study).
    stat_cases, t_end_fine, bench_steps, bench_horizons, heatmap_p, heatmap_r, margins_n_freq
        Smaller settings for tests; the defaults are the report's. ``t_end_fine``: length (s)
        of the 1e-4 s runs.
    margins
        Compute the margins table (python-control; about 25 s). ``False`` only for tests.
    workers
        Processes of the seed statistics (default: one per CPU).
    studies
        Result files of tuning studies (``admc study run``, docs/studies.md) to include: for
        each, its summary (median and 10-90 % per point over replicates), the best setting per
        scenario, the heatmap and the Pareto fronts (:func:`admc.study.write_report`) under
        ``studies/<file stem>/``, in a section of their own.

    Raises
    ------
    ProblemError
        ``out`` is an existing file or cannot be written, or ``seeds`` < 1.
    """
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ProblemError(f"seeds: must be an integer >= 1, got {seeds!r}")
    from .study import load as load_study_results

    study_frames = []
    for s in studies:  # read errors before any work
        try:
            study_frames.append((Path(s), load_study_results(s)))
        except ProblemError as err:
            raise ProblemError(f"studies: {s}: {err}") from err
    root = _prepare(out)

    def tick(stage: str, done: int, total: int) -> None:
        if progress is not None:
            progress(stage, done, total)

    import pandas as pd

    from ..dmc.problem import Constraints
    from ..dmc.solve import available_solvers
    from ..models.quadrotor import Quadrotor, QuadrotorParams
    from ..sim.loops import DEFAULT_COMMAND_LIMITS, dmc_loop
    from ..sim.scenarios import SCENARIOS
    from ..sim.simulate import simulate
    from . import paper
    from .bench import solve as bench
    from .bench.common import machine
    from .figures import (
        case_figure,
        heatmap_figure,
        rls_figure,
        sampling_figure,
        solver_figure,
        statistics_figure,
    )

    params = QuadrotorParams()
    du_default = DEFAULT_COMMAND_LIMITS["du_rate"] * 0.025
    cases = tuple(stat_cases) if stat_cases is not None else paper.STAT_CASES
    metrics: dict[str, Any] = {
        "versions": _versions(),
        "seeds": {"statistics": list(range(seeds)), "traces": trace_seed},
        "settings": {
            "dt": 0.025,
            "statistics_cases": list(cases),
            "t_end_fine": t_end_fine,
            "heatmap_p": list(heatmap_p),
            "heatmap_r": list(heatmap_r),
            "margins_n_freq": margins_n_freq,
        },
    }
    timings: list[dict[str, Any]] = []
    figs: dict[str, str] = {}
    verdicts: dict[str, dict[str, str]] = {}

    # 1. backend step times first, on a quiet machine (timings: HTML and CSV only)
    names = available_solvers()
    jobs = [(p, c, n) for p, c in bench_horizons for n in names]
    bench_rows = []
    for i, (p, c, name) in enumerate(jobs, start=1):
        bench_rows += bench.run(solvers=[name], horizons=((p, c),), steps=bench_steps, check=False)
        tick("bench", i, len(jobs))

    # 2. the sampling-time study (its compute times are timings too)
    st_traces: dict[tuple[str, str], Any] = {}
    st = paper.sampling_times(
        seed=trace_seed,
        t_end_fine=t_end_fine,
        traces=st_traces,
        progress=lambda d, t: tick("sampling times", d, t),
    )
    st_rows = st.to_dict(orient="records")
    for r in st_rows:
        timings.append(
            {"what": f"sampling dt={r['dt']:g} {r['controller']}"}
            | {k: r.get(k, math.nan) for k in TIMING_KEYS}
        )
    metrics["sampling_times"] = _records(st)

    # 3. §4: Figs 7-10 and the plant changes
    s4_traces: dict[tuple[str, str], Any] = {}
    s4 = paper.section4(
        seed=trace_seed, traces=s4_traces, progress=lambda d, t: tick("section 4", d, t)
    )
    metrics["section4"] = _records(s4)
    s4_rows = {(r["case"], r["controller"]): r for r in s4.to_dict(orient="records")}

    # 4. Figs 4-5: RLS
    rls_hist, rls_rows = {}, []
    for i, rho in enumerate(RLS_RHOS, start=1):
        h = paper.rls_history(rho)
        rls_hist[rho] = h
        rls_rows.append(paper.rls_convergence(rho, band=RLS_BAND, history=h))
        tick("rls", i, len(RLS_RHOS))
    metrics["rls_convergence"] = rls_rows

    # 5. what the paper leaves out: the closed forms against the QP under active limits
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
                "thrust_saturated_share": float(
                    np.mean((tr.thrust_cmd > params.max_thrust + 1e-9) | (tr.thrust_cmd < 0))
                ),
                "qp_steps": int(sum(s not in ("fast_path",) for s in tr.status)),
                "thrust_tv": m["thrust_tv"],
            }
        )
        timings.append({"what": f"closed loop {solver}"} | {k: m[k] for k in TIMING_KEYS})
        tick("closed form vs QP", i, len(SOLVER_COMPARISON))
    metrics["solver_comparison"] = cf_rows

    # 6. horizon / weight sweep
    grid = [(p, r) for p in heatmap_p for r in heatmap_r]
    heat = {
        "disturbance IAE (m·s)": np.empty((len(heatmap_p), len(heatmap_r))),
        "ramp IAE (m·s)": np.empty((len(heatmap_p), len(heatmap_r))),
    }
    for i, (p, r) in enumerate(grid, start=1):
        row, col = divmod(i - 1, len(heatmap_r))
        for label, case in zip(heat, ("disturbance", "ramp"), strict=True):
            ctl = dmc_loop(solver="daqp", p=p, c=min(5, p), r=r)
            heat[label][row, col] = simulate(Quadrotor(), ctl, SCENARIOS[case], dt=0.025).metrics()[
                "iae"
            ]
        tick("horizon/weight sweep", i, len(grid))
    metrics["heatmap"] = {
        "p": list(heatmap_p),
        "r": list(heatmap_r),
        "c": "min(5, p)",
        **{k: v for k, v in heat.items()},
    }

    # 7. margins
    # 7-8. margins in a process of their own beside the seed statistics (a process pool)
    pending = _SideMargins(margins_n_freq) if margins else None
    try:
        runs = paper.seed_statistics(
            seeds=seeds,
            cases=cases,
            workers=workers,
            progress=lambda d, t: tick("seed statistics", d, t),
        )
        mt = None
        if pending is not None:
            tick("margins", 0, 1)
            mt = pending.result()
            metrics["margins"] = _records(mt)
            tick("margins", 1, 1)
    finally:
        if pending is not None:
            pending.kill()
    summary = paper.summarize_statistics(runs)
    metrics["statistics"] = _records(summary)

    # 9. figures
    fig_dir = root / "fig"
    case_list = list(paper.CASES)
    n_figs = len(case_list) + len(RLS_RHOS) + 4
    done = 0
    for case in case_list:
        trs = {name: s4_traces[(case, name)] for name in paper.CASES[case]}
        title = f"{case} ({paper.FIGURE_OF.get(case, '')}): PID vs DMC vs ADMC"
        case_figure(
            case,
            title,
            trs,
            paper._event_window(SCENARIOS[case]),
            params.max_thrust,
            du_default,
            fig_dir / f"case_{case}.png",
        )
        figs[case] = f"fig/case_{case}.png"
        done += 1
        tick("figures", done, n_figs)
    for j, rho in enumerate(RLS_RHOS):
        rls_figure(rls_hist[rho], RLS_BAND, fig_dir / f"fig{4 + j}_rls.png")
        figs[f"rls{rho:g}"] = f"fig/fig{4 + j}_rls.png"
        done += 1
        tick("figures", done, n_figs)
    sampling_figure(st_traces, fig_dir / "sampling_times.png")
    solver_figure(
        cf_traces,
        params.max_thrust,
        1.0,
        "2 m step, |Δu| ≤ 1 m: eq. (20) closed form vs clipped vs QP (DAQP)",
        fig_dir / "solvers.png",
    )
    heatmap_figure(tuple(heatmap_p), tuple(heatmap_r), heat, fig_dir / "heatmap.png")
    statistics_figure(summary, fig_dir / "statistics.png")
    figs |= {
        "sampling": "fig/sampling_times.png",
        "solvers": "fig/solvers.png",
        "heatmap": "fig/heatmap.png",
        "statistics": "fig/statistics.png",
    }
    tick("figures", n_figs, n_figs)

    # 9b. tuning studies given by the caller
    study_parts = []
    for i, (path, frame) in enumerate(study_frames, start=1):
        from .study.results import best as study_best
        from .study.results import write_report as write_study_report

        name = path.stem
        files = write_study_report(frame, root / "studies" / name)
        study_parts.append(
            {
                "name": name,
                "rows": len(frame),
                "best": study_best(frame).to_dict(orient="records"),
                "figures": {
                    k: f"studies/{name}/{v.name}" for k, v in files.items() if k != "summary"
                },
                "summary": f"studies/{name}/summary.md",
            }
        )
        tick("studies", i, len(study_frames))
    metrics["studies"] = [
        {"name": s["name"], "rows": s["rows"], "best": s["best"]} for s in study_parts
    ]

    # 10. verdicts (deterministic numbers only), files
    verdicts = _verdicts(s4_rows, rls_rows, st_rows, cf_rows, mt, summary)
    metrics["verdicts"] = verdicts
    metrics["figures"] = dict(sorted(figs.items()))
    tick("writing", 0, 1)
    csvs = []
    for (case, name), tr in list(s4_traces.items()) + [
        (("solver " + k, "DMC"), v) for k, v in cf_traces.items()
    ]:
        fname = f"traces/{case.replace(' ', '_')}_{name}.csv"
        tr.to_pandas().to_csv(root / fname, float_format="%.9g")
        csvs.append(fname)
    for (key, name), tr in st_traces.items():
        df = tr.to_pandas()
        if len(df) > 5000:  # the 1e-4 s runs: every 25th sample (2.5 ms)
            df = df.iloc[::25]
        fname = f"traces/{key.replace(' ', '_').replace('=', '')}_{name}.csv"
        df.to_csv(root / fname, float_format="%.9g")
        csvs.append(fname)
    for rho, h in rls_hist.items():
        fname = f"traces/rls_rho{rho:g}.csv"
        pd.DataFrame(
            {
                "t": h["t"],
                "command": h["command"],
                "altitude": h["altitude"],
                "a1": h["theta"][:, 0],
                "a2": h["theta"][:, 1],
                "b1": h["theta"][:, 2],
            }
        ).to_csv(root / fname, index=False, float_format="%.9g")
        csvs.append(fname)
    runs.to_csv(root / "seed_runs.csv", index=False)
    summary.to_csv(root / "seed_statistics.csv", index=False)
    for b in bench_rows:
        timings.append(
            {"what": f"bench {b.solver} p={b.p} c={b.c}"}
            | {"compute_median_us": b.median_us, "compute_p99_us": b.p99_us}
            | {"compute_max_us": b.max_us}
        )
    pd.DataFrame(timings).to_csv(root / "timings.csv", index=False)
    text = json.dumps(_clean(metrics), indent=1, sort_keys=True, ensure_ascii=False) + "\n"
    (root / "metrics.json").write_text(text, encoding="utf-8")
    page = _html(
        metrics=metrics,
        figs=figs,
        verdicts=verdicts,
        s4=s4,
        st_rows=st_rows,
        cf_rows=cf_rows,
        bench_rows=bench_rows,
        heat=heat,
        mt=mt,
        summary=summary,
        rls_rows=rls_rows,
        csvs=sorted(csvs),
        machine=machine(),
        bench_steps=bench_steps,
        studies=study_parts,
    )
    index = root / "index.html"
    index.write_text(page, encoding="utf-8")
    tick("writing", 1, 1)
    return index


# --------------------------------------------------------------------------- verdicts


def _verdicts(
    s4: dict[tuple[str, str], dict[str, Any]],
    rls: list[dict[str, float]],
    st_rows: list[dict[str, Any]],
    cf_rows: list[dict[str, Any]],
    mt: Any,
    summary: Any,
) -> dict[str, dict[str, str]]:
    """The paper's claim beside what this run measured, per figure (wording: docs/adaptive.md)."""

    def iae(case: str, name: str) -> float:
        return float(s4[(case, name)]["iae"])

    out: dict[str, dict[str, str]] = {}
    r6, r4 = rls
    faster = r6["first_b1_s"] < r4["first_b1_s"]
    out["rls"] = _verdict(
        "Figs 4-5",
        "RLS converges to the model's parameters; P(0) = 1e4·I converges more slowly than 1e6·I.",
        f"b1 first within {RLS_BAND:.0%} of batch LS after {r6['first_b1_s']:.2f} s (ρ = 1e6) "
        f"and {r4['first_b1_s']:.2f} s (ρ = 1e4); final max rel. error "
        f"{r6['final_rel_error']:.0%} / {r4['final_rel_error']:.0%}.",
        "holds (ρ = 1e4 is slower)" if faster else "does not hold",
        "With λ = 0.97 (a memory of ~0.8 s) b1 wanders ±30 % around the batch value: the "
        "estimate follows local fits of a 4th-order loop by a 2nd-order model.",
    )
    for case, fig in (("ramp", "Fig. 7"), ("sinusoid", "Fig. 8")):
        p, a = iae(case, "PID"), iae(case, "ADMC")
        out[case] = _verdict(
            fig,
            f"ADMC tracks the {case} better than PID.",
            f"IAE PID {p:.3g}, DMC {iae(case, 'DMC'):.3g}, ADMC {a:.3g} m·s.",
            "holds" if a < p else "does not hold",
            ""
            if a < p
            else "The PID's set-point zero tracks a ramp well; the DMC has no set-point preview "
            "and α = 0.9.",
        )
    p, d, a = (iae("disturbance", n) for n in ("PID", "DMC", "ADMC"))
    out["disturbance"] = _verdict(
        "Fig. 9",
        "ADMC rejects a disturbance faster than DMC, DMC faster than PID.",
        f"IAE PID {p:.3g}, DMC {d:.3g}, ADMC {a:.3g} m·s (noise free).",
        "holds" if a < d < p else "does not hold",
        "With 1 cm of sensor noise DMC and ADMC are about equal (seed statistics below).",
    )
    sp, sa = s4[("noise", "PID")], s4[("noise", "ADMC")]
    alt_ok = sa["altitude_std_tail"] < sp["altitude_std_tail"]
    tv_ok = sa["thrust_tv"] <= sp["thrust_tv"]
    out["noise"] = _verdict(
        "Fig. 10",
        "ADMC is less sensitive to measurement noise than PID.",
        f"altitude std over the last 5 s: PID {sp['altitude_std_tail']:.3g} m, ADMC "
        f"{sa['altitude_std_tail']:.3g} m; thrust total variation PID {sp['thrust_tv']:.4g} N, "
        f"ADMC {sa['thrust_tv']:.4g} N.",
        ("holds" if alt_ok and tv_ok else "holds for the altitude, not the thrust")
        if alt_ok
        else "does not hold",
        "The PID differentiates the noise in every cascade.",
    )
    for case in ("payload", "payload50", "thrust_loss", "gust"):
        d, a = iae(case, "DMC"), iae(case, "ADMC")
        out[case] = _verdict(
            "not in the paper",
            "Issue target: ADMC's IAE at most 0.5× DMC's when the plant changes.",
            f"IAE PID {iae(case, 'PID'):.3g}, DMC {d:.3g}, ADMC {a:.3g} m·s "
            f"(ADMC/DMC = {a / d:.2f}).",
            "met" if a <= 0.5 * d else ("better than DMC, target not met" if a < d else "not met"),
            "The supervisor needs ~0.35 s to be sure, and the command acts through the PID "
            "loop's 1 s time constant under its 2 m/s rate limit (docs/adaptive.md).",
        )
    by = {(r["dt"], r["controller"]): r for r in st_rows}
    coarse, fine = by.get((0.1, "DMC"), {}), by.get((1e-4, "DMC"), {})
    out["sampling"] = _verdict(
        "§4, sampling time",
        "Too large a sampling time destabilises the loop; too small leaves no time to compute.",
        f"DMC overshoot {coarse.get('overshoot', math.nan):.3g} % at 0.1 s, "
        f"{fine.get('overshoot', math.nan):.3g} % at 1e-4 s (compute times: table below).",
        "does not hold at 0.1 s; at 1e-4 s the loop degrades"
        if coarse.get("overshoot", math.inf) < 5
        else "holds at 0.1 s",
        "At 0.1 s our DMC uses the loop's model at 0.1 s; at 1e-4 s a 3,000-sample model covers "
        "0.3 s of a 1 s response.",
    )
    qp = next(r for r in cf_rows if r["solver"] == "daqp")
    cf = next(r for r in cf_rows if r["solver"] == "closed-form")
    out["solvers"] = _verdict(
        "eq. (20), not tested in the paper",
        "The paper computes the move in closed form, H = (GᵀG + rI)⁻¹Gᵀ, and gives no "
        "constraint handling.",
        f"2 m step: overshoot closed form {cf['overshoot']:.3g} %, clipped "
        f"{cf_rows[1]['overshoot']:.3g} %, QP {qp['overshoot']:.3g} %; IAE "
        f"{cf['iae']:.3g} / {cf_rows[1]['iae']:.3g} / {qp['iae']:.3g} m·s.",
        "the QP is needed under active limits"
        if qp["overshoot"] < cf["overshoot"]
        else "no difference here",
        "The closed form ignores the thrust rows; clipping the first move afterwards does not "
        "make it the constrained optimum.",
    )
    dist = summary[(summary.case == "disturbance") & (summary.controller == "ADMC")]
    if len(dist):
        ratios = ", ".join(
            f"{r.ratio_to_dmc_median:.2f} (noise {r.noise:g} m)" for r in dist.itertuples()
        )
        out["statistics"] = _verdict(
            "not in the paper (single runs)",
            "The paper shows one run per case.",
            f"disturbance case, ADMC/DMC IAE median over the seeds: {ratios}.",
            "holds without noise, not with noise"
            if dist.ratio_to_dmc_median.iloc[0] < 1
            and (len(dist) < 2 or dist.ratio_to_dmc_median.iloc[-1] > 0.95)
            else "see the table",
        )
    if mt is None:
        return out
    rows = mt.set_index("controller")
    ok = [
        rows.loc[name, "outer_pm_deg"] >= 45 and rows.loc[name, "outer_gm_db"] >= 6
        for name in ("DMC", "ADMC, nominal mode", "ADMC, disturbance mode")
    ]
    out["margins"] = _verdict(
        "not in the paper",
        "Issue target: phase margin ≥ 45° and gain margin ≥ 6 dB for DMC and ADMC.",
        f"at the command: DMC {rows.loc['DMC', 'outer_pm_deg']:.1f}° / "
        f"{rows.loc['DMC', 'outer_gm_db']:.1f} dB; at the sensor: "
        f"{rows.loc['DMC', 'sensor_pm_deg']:.1f}°; the paper's configuration has spectral radius "
        f"{rows.loc['DMC-paper (eqs 6-7, p = c = 5)', 'spectral_radius']:.3f}.",
        "met at the command, not at the sensor" if all(ok) else "not met",
    )
    return out


# --------------------------------------------------------------------------- HTML


def _html(**d: Any) -> str:
    m, figs, v = d["metrics"], d["figs"], d["verdicts"]
    ver = m["versions"]
    s = m["seeds"]
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width,initial-scale=1'>",
        f"<title>admc report {html.escape(ver['admc'])}</title><style>{CSS}</style></head><body>",
        "<header><h1>admc: PID vs DMC vs ADMC on the quadrotor's altitude</h1>",
        "<p>Chikasha &amp; Dube, <i>Adaptive Model Predictive Control of a Quadrotor</i> "
        "(IFAC 2017), reproduced and extended. Every number below is from this run.</p><dl>",
        f"<dt>admc</dt><dd>{html.escape(ver['admc'])}</dd>",
        "<dt>packages</dt><dd>"
        + ", ".join(f"{k} {html.escape(val)}" for k, val in ver.items() if k != "admc")
        + "</dd>",
        f"<dt>machine</dt><dd>{html.escape(d['machine'])}</dd>",
        f"<dt>seeds</dt><dd>statistics: {len(s['statistics'])} seeds (0-"
        f"{len(s['statistics']) - 1}); single traces: seed {s['traces']}</dd>",
        "<dt>files</dt><dd><a href='metrics.json'>metrics.json</a> (deterministic), "
        "<a href='timings.csv'>timings.csv</a> (wall clock), "
        "<a href='seed_statistics.csv'>seed_statistics.csv</a>, "
        "<a href='seed_runs.csv'>seed_runs.csv</a>, traces below</dd></dl>",
        "<nav><a href='#rls'>Figs 4-5</a><a href='#cases'>Figs 7-10 and plant changes</a>"
        "<a href='#sampling'>sampling time</a><a href='#solvers'>QP vs closed form</a>"
        "<a href='#bench'>backends</a><a href='#heatmap'>horizon / weight</a>"
        "<a href='#stats'>seed statistics</a><a href='#margins'>margins</a>"
        "<a href='#traces'>traces</a></nav></header>",
    ]

    def fig(key: str, alt: str) -> str:
        return f"<p><img src='{figs[key]}' alt='{html.escape(alt)}'></p>"

    # Figs 4-5
    parts.append("<h2 id='rls'>Figs 4-5: RLS estimates against batch least squares</h2>")
    parts.append(
        "<p>PID-stabilised quadrotor, 1 m altitude-command step at 1 s plus a ±0.1 m PRBS; RLS "
        "from θ(0) = [1, 1, 0], λ = 0.97; grey: the batch estimate ±5 %.</p>"
    )
    parts.append(_verdict_html(v["rls"]))
    parts.append(
        _table(
            d["rls_rows"],
            [
                "rho",
                "first_a1_s",
                "settle_a1_s",
                "first_a2_s",
                "settle_a2_s",
                "first_b1_s",
                "settle_b1_s",
                "final_rel_error",
            ],
            [
                "ρ",
                "a1 first (s)",
                "a1 stays (s)",
                "a2 first",
                "a2 stays",
                "b1 first",
                "b1 stays",
                "final max rel. error",
            ],
        )
    )
    for j, rho in enumerate(RLS_RHOS):
        parts.append(f"<h3>Fig. {4 + j}: ρ = {rho:.0e}</h3>" + fig(f"rls{rho:g}", f"RLS {rho:g}"))

    # cases
    from .paper import CASES, FIGURE_OF

    parts.append("<h2 id='cases'>Figs 7-10 and the plant changes the paper leaves out</h2>")
    parts.append(
        "<p>Each figure: altitude over the set-point; thrust with its limits (0 and T<sub>max"
        "</sub>, dotted); the ADMC supervisor's mode with the force estimate F̂ (grey) and the "
        "true force (grey dotted); the cascades' command moves Δu with the default ±0.05 m box. "
        "Grey band: the disturbance window.</p>"
    )
    s4 = d["s4"]
    cols = ["controller", "iae", "overshoot", "settling_time", "recovery_time"]
    cols += ["peak_deviation", "altitude_std_tail", "thrust_tv", "switches"]
    heads = ["controller", "IAE (m·s)", "overshoot %", "settling (s)", "recovery (s)"]
    heads += ["peak dev. (m)", "alt. std last 5 s", "thrust TV (N)", "switches"]
    for case in CASES:
        parts.append(f"<h3 id='case-{case}'>{html.escape(case)} ({FIGURE_OF[case]})</h3>")
        parts.append(_verdict_html(v[case]))
        parts.append(_table(s4[s4.case == case].to_dict(orient="records"), cols, heads))
        parts.append(fig(case, f"{case} traces"))

    # sampling
    parts.append("<h2 id='sampling'>Sampling time (§4): 0.1 s, 0.025 s, 1e-4 s</h2>")
    parts.append(_verdict_html(v["sampling"]))
    parts.append(fig("sampling", "sampling times"))
    parts.append(
        "<p class='timing'>Timing, this machine (wall clock of <code>controller.step</code>; "
        "not in metrics.json). Bar: p99 on a log scale from 1 µs to the deadline (red: over it)."
        "</p>"
    )
    rows = []
    for r in d["st_rows"]:
        p99 = r.get("compute_p99_us", math.nan) * 1e-6
        rows.append(
            f"<tr><td>{r['dt']:g}</td><td>{html.escape(r['controller'])}</td>"
            f"<td>{_fmt(r.get('iae', math.nan))}</td><td>{_fmt(r.get('overshoot', math.nan))}</td>"
            f"<td>{_fmt(r.get('compute_median_us', math.nan))}</td><td>{_fmt(p99 * 1e6)}</td>"
            f"<td>{_fmt(r.get('deadline_misses', math.nan))}</td><td>{_bar(p99, r['dt'])}</td></tr>"
        )
    parts.append(
        "<table><thead><tr><th>dt (s)</th><th>controller</th><th>IAE</th><th>overshoot %</th>"
        "<th>compute median µs</th><th>p99 µs</th><th>deadline misses</th><th>p99 vs deadline"
        "</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>"
    )

    # solvers
    parts.append("<h2 id='solvers'>The QP against the closed form (eq. 20) in closed loop</h2>")
    parts.append(
        "<p>A 2 m set-point step with a wide move box (|Δu| ≤ 1 m a sample) so that the thrust "
        "and thrust-rate rows of the QP are active: DMC with the closed form (bounds ignored), "
        "the closed form with its moves clipped into the box, and the QP (DAQP).</p>"
    )
    parts.append(_verdict_html(v["solvers"]))
    parts.append(
        _table(
            d["cf_rows"],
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
    parts.append(fig("solvers", "QP vs closed form"))

    # bench
    parts.append("<h2 id='bench'>Each backend's time per DMC step against the 25 ms budget</h2>")
    parts.append(
        f"<p class='timing'>Timing, this machine: <code>admc bench solve</code>'s replay, "
        f"{d['bench_steps']} steps per row, the paper's ARX with thrust and slew limits active "
        "on about half the steps. Bar: p99 on a log scale from 1 µs to 25 ms.</p>"
    )
    rows = [
        f"<tr><td>{html.escape(b.solver)}</td><td>{b.p}</td><td>{b.c}</td>"
        f"<td>{b.median_us:.1f}</td><td>{b.p99_us:.1f}</td><td>{b.max_us:.0f}</td>"
        f"<td>{b.active_share:.0%}</td><td>{_bar(b.p99_us * 1e-6)}</td></tr>"
        for b in d["bench_rows"]
    ]
    parts.append(
        "<table><thead><tr><th>solver</th><th>p</th><th>c</th><th>median µs</th><th>p99 µs</th>"
        "<th>max µs</th><th>QP share</th><th>p99 vs 25 ms</th></tr></thead><tbody>"
        + "".join(rows)
        + "</tbody></table>"
    )

    # heatmap
    parts.append("<h2 id='heatmap'>Prediction horizon and move weight</h2>")
    parts.append(
        "<p>DMC on the loop's model (c = min(5, p), α = 0.9, DAQP), noise free: the IAE of the "
        "disturbance case (Fig. 9) and of the ramp (Fig. 7) over p and r. The paper uses "
        "p = c = 5 and gives no r.</p>"
    )
    parts.append(fig("heatmap", "horizon/weight heatmap"))

    # statistics
    summary = d["summary"]
    parts.append(f"<h2 id='stats'>Seed statistics ({len(s['statistics'])} seeds)</h2>")
    parts.append(
        "<p>Each case as defined and with at least 1 cm of sensor noise; a run with nothing "
        "random in it is run once (its range is a point). Ratio: IAE over DMC's, paired per "
        "seed.</p>"
    )
    if "statistics" in v:
        parts.append(_verdict_html(v["statistics"]))
    parts.append(fig("statistics", "seed statistics"))
    parts.append(
        _table(
            summary.to_dict(orient="records"),
            [
                "noise",
                "case",
                "controller",
                "iae_median",
                "iae_p10",
                "iae_p90",
                "ratio_to_dmc_median",
                "ratio_to_dmc_worst",
                "switches_max",
                "false_switches_total",
                "detection_delay_max",
                "runs",
            ],
            [
                "noise (m)",
                "case",
                "controller",
                "IAE median",
                "p10",
                "p90",
                "/DMC median",
                "/DMC worst",
                "switches (max)",
                "false switches",
                "detection delay (max)",
                "runs",
            ],
        )
    )

    # margins
    parts.append("<h2 id='margins'>Stability margins on the linear loop (python-control)</h2>")
    if d["mt"] is None:
        parts.append("<p>Not computed in this build (<code>margins=False</code>).</p>")
    else:
        parts.append(_verdict_html(v["margins"]))
        parts.append(
            _table(
                d["mt"].to_dict(orient="records"),
                [
                    "controller",
                    "outer_gm_db",
                    "outer_pm_deg",
                    "sensor_gm_db",
                    "sensor_lower_gm_db",
                    "sensor_pm_deg",
                    "spectral_radius",
                ],
                [
                    "controller",
                    "outer GM (dB)",
                    "outer PM (°)",
                    "sensor GM (dB)",
                    "lower GM (dB)",
                    "sensor PM (°)",
                    "spectral radius",
                ],
            )
        )

    # tuning studies
    if d.get("studies"):
        parts.append("<h2 id='studies'>Tuning studies (admc study, docs/studies.md)</h2>")
        for s in d["studies"]:
            parts.append(
                f"<h3>{html.escape(s['name'])} ({s['rows']} rows)</h3><p>Best setting per "
                f"scenario (median over replicates); the whole summary: "
                f"<a href='{html.escape(s['summary'])}'>{html.escape(s['summary'])}</a>.</p>"
            )
            if s["best"]:
                cols = list(s["best"][0])
                parts.append(_table(s["best"], cols))
            for key, src in s["figures"].items():
                parts.append(f"<p><img src='{html.escape(src)}' alt='{html.escape(key)}'></p>")

    # traces
    parts.append("<h2 id='traces'>Traces (CSV)</h2>")
    parts.append(
        "<p>One row per sample (<code>Trace.to_pandas</code>); the <code>compute_time</code> "
        "column is wall-clock time on this machine. The 1e-4 s runs keep every 25th sample.</p>"
        "<ul>"
    )
    parts += [f"<li><a href='{html.escape(c)}'>{html.escape(c)}</a></li>" for c in d["csvs"]]
    parts.append("</ul></body></html>\n")
    return "\n".join(parts)
