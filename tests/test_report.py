"""``admc.apps.report.write_report``: files, determinism, bad output paths, and the page in a real
browser (headless Debian chromium: every image loads, no relative link is broken)."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from admc import ProblemError
from admc.apps.report import write_report

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
#: Reduced settings: every section is built, each on a few runs.
SMALL: dict[str, Any] = {
    "seeds": 2,
    "stat_cases": ("step", "disturbance"),
    "t_end_fine": 0.2,
    "bench_steps": 150,
    "bench_horizons": ((5, 5),),
    "heatmap_p": (5, 20),
    "heatmap_r": (0.01, 1.0),
    "margins": False,
    "workers": 2,
}


@pytest.fixture(scope="module")
def builds(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, list[tuple]]:
    """Two reports with the same seeds, and the progress calls of the first."""
    calls: list[tuple] = []
    a = write_report(
        tmp_path_factory.mktemp("a") / "report", progress=lambda *x: calls.append(x), **SMALL
    )
    b = write_report(tmp_path_factory.mktemp("b") / "report", **SMALL)
    return a, b, calls


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.ids: set[str] = set()
        self.imgs: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        d = dict(attrs)
        if d.get("id"):
            self.ids.add(str(d["id"]))
        for key in ("href", "src"):
            if d.get(key):
                self.refs.append(str(d[key]))
        if tag == "img":
            self.imgs.append(str(d.get("src")))


def _parse(index: Path) -> _Refs:
    p = _Refs()
    p.feed(index.read_text(encoding="utf-8"))
    return p


def test_files_and_links(builds: tuple[Path, Path, list[tuple]]) -> None:
    index = builds[0]
    root = index.parent
    assert index.name == "index.html"
    refs = _parse(index)
    assert len(refs.imgs) >= 14  # Figs 4-5, 8 cases, sampling, solvers, heatmap, statistics
    for ref in refs.refs:
        assert not ref.startswith(("http:", "https:", "//", "/")), f"not self-contained: {ref}"
        if ref.startswith("#"):
            assert ref[1:] in refs.ids, f"broken anchor {ref}"
        else:
            assert (root / ref).is_file(), f"missing file {ref}"
    metrics = json.loads((root / "metrics.json").read_text())
    for path in metrics["figures"].values():
        assert (root / path).is_file()
    assert {"numpy", "scipy", "casadi", "osqp", "daqp", "qpsolvers", "control"} <= set(
        metrics["versions"]
    )
    assert metrics["seeds"]["statistics"] == [0, 1]
    assert "rls" in metrics["verdicts"] and "solvers" in metrics["verdicts"]
    text = (root / "metrics.json").read_text()
    assert "compute_" not in text and "deadline" not in text  # timings: HTML and CSV only


def test_the_benchmark_section_is_the_committed_csv(builds: tuple[Path, Path, list[tuple]]) -> None:
    # read from the checkout's file whatever the build's settings (2 seeds here), not rerun
    index = builds[0]
    metrics = json.loads((index.parent / "metrics.json").read_text())
    csv_path = ROOT / "studies" / "results" / "adaptive_benchmark.csv"
    with open(csv_path, newline="") as f:
        n_runs = sum(1 for _ in f) - 1  # the header
    assert metrics["benchmark"]["source"] == "studies/results/adaptive_benchmark.csv"
    assert metrics["benchmark"]["runs"] == n_runs
    section = index.read_text(encoding="utf-8").split("id='adaptive-benchmark'")[1]
    section = section.split("<h2")[0]
    assert section.count("<table class='bench'>") == 2 and "Not recomputed" in section


def test_same_seeds_same_bytes(builds: tuple[Path, Path, list[tuple]]) -> None:
    a, b = builds[0].parent, builds[1].parent
    assert (a / "metrics.json").read_bytes() == (b / "metrics.json").read_bytes()
    figs = sorted(p.name for p in (a / "fig").iterdir())
    assert figs == sorted(p.name for p in (b / "fig").iterdir())
    for name in figs:
        assert (a / "fig" / name).read_bytes() == (b / "fig" / name).read_bytes(), name


def test_progress_reports_every_stage(builds: tuple[Path, Path, list[tuple]]) -> None:
    calls = builds[2]
    stages = list(dict.fromkeys(c[0] for c in calls))
    for stage in ("bench", "sampling times", "section 4", "rls", "seed statistics", "figures"):
        assert stage in stages
        last = [c for c in calls if c[0] == stage][-1]
        assert last[1] == last[2]  # each stage ends done == total


def test_bad_out_path(tmp_path: Path) -> None:
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ProblemError, match="existing file"):
        write_report(f, seeds=1)
    with pytest.raises(ValueError):  # ProblemError is a ValueError
        write_report(f / "sub", seeds=1)
    with pytest.raises(ProblemError, match="seeds"):
        write_report(tmp_path / "r", seeds=0)


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_unwritable_out_path() -> None:
    # /proc refuses new folders even to root (CI runs as root, so chmod would not do)
    with pytest.raises(ProblemError, match="cannot write"):
        write_report("/proc/admc-report-test", seeds=1)


_CHECK = """<script>
window.addEventListener('load', function () {
  var imgs = Array.from(document.images).map(function (i) {
    return {src: i.getAttribute('src'), w: i.naturalWidth, ok: i.complete};
  });
  // text that overflows its box: an element that does not scroll (overflow visible) whose
  // content is wider than it, or anything reaching beyond the page's width
  var over = [];
  document.querySelectorAll('body *').forEach(function (e) {
    var cs = getComputedStyle(e);
    if (cs.display === 'inline' || e.clientWidth === 0) return;
    var r = e.getBoundingClientRect();
    if ((cs.overflowX === 'visible' && e.scrollWidth > e.clientWidth + 1)
        || r.right > document.documentElement.clientWidth + 1) {
      over.push(e.tagName + ': ' + (e.textContent || '').slice(0, 80));
    }
  });
  var pre = document.createElement('pre');
  pre.id = 'admc-img-check';
  pre.textContent = JSON.stringify({imgs: imgs, over: over,
    page: [document.documentElement.scrollWidth, document.documentElement.clientWidth]});
  document.body.appendChild(pre);
});
</script></body>"""


def _chromium(profile: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--virtual-time-budget=10000",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.skipif(
    not CHROMIUM.exists(), reason="/usr/bin/chromium is absent (apt-get install chromium)"
)
def test_report_in_a_browser(builds: tuple[Path, Path, list[tuple]], tmp_path: Path) -> None:
    index = builds[0]
    check = index.with_name("check.html")
    check.write_text(index.read_text(encoding="utf-8").replace("</body>", _CHECK), encoding="utf-8")
    res = _chromium(tmp_path / "profile", "--window-size=1200,2400", "--dump-dom", check.as_uri())
    assert res.returncode == 0, res.stderr[-2000:]
    start = res.stdout.find('id="admc-img-check">')
    assert start >= 0, "the check script did not run"
    body = res.stdout[start + len('id="admc-img-check">') :]
    import html

    found = json.loads(html.unescape(body[: body.index("</pre>")]))
    imgs = found["imgs"]
    assert len(imgs) == len(_parse(index).imgs) >= 14
    for img in imgs:
        assert img["ok"] and img["w"] > 0, f"image did not load: {img['src']}"
        assert img["w"] > 400, f"image narrower than 400 px: {img['src']} ({img['w']} px)"
    assert found["over"] == [], found["over"][:5]  # no text outside its box or the page
    scroll, client = found["page"]
    assert scroll <= client, f"the page scrolls sideways: {scroll} > {client} px"
    artefacts = ROOT / "test-artifacts"
    artefacts.mkdir(exist_ok=True)
    shot = artefacts / "report.png"
    shot.unlink(missing_ok=True)
    res = _chromium(
        tmp_path / "profile2", f"--screenshot={shot}", "--window-size=1200,2400", index.as_uri()
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert shot.stat().st_size > 10_000
    shutil.copy(index.parent / "metrics.json", artefacts / "report-metrics.json")


def test_margins_in_a_child_process() -> None:
    # the real command's path (the small reports above skip the margins): same table as here
    from admc.apps import paper
    from admc.apps.report.stability_margins import SideMargins as _SideMargins

    side = _SideMargins(n_freq=30).result()
    assert list(side["controller"]) == list(paper.margins_table(n_freq=30)["controller"])
    assert side["outer_pm_deg"].iloc[1] > 45  # DMC at the command (docs/adaptive.md: 79.6°)


def test_a_tuning_study_feeds_the_report(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A study's result file given to the report (``admc report --study CSV``) gets a section:
    its best setting per scenario — the row with the lowest median IAE over replicates, checked
    here against pandas on the raw rows — and its figures, every link resolving. This build
    is also an installed copy's, without studies/results/adaptive_benchmark.csv: the report
    still builds and its benchmark section and finding say the file was not found."""
    import pandas as pd

    from admc.apps.report import summary
    from admc.apps.study import load_study, run_study

    monkeypatch.setattr(summary, "benchmark_path", lambda: None)

    toml = tmp_path / "tiny.toml"
    toml.write_text(
        'name = "tiny"\ncontroller = "dmc"\nscenarios = ["step"]\nt_end = 3.0\n'
        'replicates = 2\n[fixed]\nsolver = "daqp"\n[grid]\nr = [0.01, 1.0]\np = [10, 20]\n'
    )
    csv = tmp_path / "tiny.csv"
    run_study(load_study(toml), csv, workers=1)
    index = write_report(tmp_path / "report", studies=[csv], **SMALL)
    refs = _parse(index)
    assert "studies" in refs.ids
    for ref in refs.refs:
        if not ref.startswith("#"):
            assert (index.parent / ref).is_file(), f"missing file {ref}"
    assert sum(src.startswith("studies/tiny/") for src in refs.imgs) == 3
    page = index.read_text(encoding="utf-8")
    section = page.split("id='adaptive-benchmark'")[1].split("<h2")[0]
    assert "was not found" in section and "<table" not in section
    assert "adaptive_benchmark.csv was not found" in page.split("id='summary'")[1]
    metrics = json.loads((index.parent / "metrics.json").read_text())
    assert metrics["benchmark"] is None and metrics["benchmark_headline"] is None
    best = metrics["studies"][0]["best"]
    raw = pd.read_csv(csv)
    medians = raw.groupby(["r", "p"])["iae"].median()
    r_best, p_best = medians.idxmin()
    assert (best[0]["r"], best[0]["p"]) == (r_best, p_best)
    assert best[0]["iae_median"] == pytest.approx(medians.min(), rel=1e-5)  # json: 6 digits


def test_the_saturation_share_is_the_applied_thrust_on_its_limits(tmp_path: Path) -> None:
    """The "thrust saturated (share)" of the QP-vs-closed-form table, recomputed from the traces
    by hand: the share of samples whose applied thrust is on 0 or T_max (it used to count
    commands beyond the limits after the PID had clamped them: always 0)."""
    from admc.apps.report.common import Build
    from admc.apps.report.qp_vs_closed_form import run
    from admc.models.quadrotor import QuadrotorParams

    rows, traces = run(Build(tmp_path, None, {}))
    t_max = QuadrotorParams().max_thrust
    for row in rows:
        thrust = traces[row["solver"]].thrust
        on_limit = sum(1 for f in thrust if f >= t_max - 1e-6 or f <= 1e-6)
        assert row["thrust_saturated_share"] == pytest.approx(on_limit / len(thrust), abs=1e-12)
    assert max(r["thrust_saturated_share"] for r in rows) > 0.01  # the figure's saturation


# -- every metric of a table, recomputed from the CSV traces the report ships -----------------

#: When each case's event acts (s), by hand from the scenarios' definitions (docs/plant.md):
#: the 1 N force 2-10 s, the gust 2-12 s, payloads and the thrust loss from 2 s to the end.
EVENT = {
    "disturbance": (2.0, 10.0),
    "gust": (2.0, 12.0),
    "payload": (2.0, math.inf),
    "payload50": (2.0, math.inf),
    "thrust_loss": (2.0, math.inf),
}
STEP_CASES = ("noise",)  # the §4 cases whose reference is a step


def _csv(root: Path, name: str) -> Any:
    import pandas as pd

    return pd.read_csv(root / "traces" / name)


def _back_and_sag(t: Any, h: Any, sp: Any, window: tuple[float, float]) -> tuple[float, float]:
    """Time back within ±2 cm for good, from the onset, and the peak sag, while the event acts:
    a plain loop over the samples (the report's code is vectorised)."""
    last_out, sag = None, 0.0
    pts = [
        (ti, hi - si) for ti, hi, si in zip(t, h, sp, strict=True) if window[0] <= ti < window[1]
    ]
    for k, (_, dev) in enumerate(pts):
        sag = max(sag, -dev)
        if abs(dev) > 0.02:
            last_out = k
    if last_out is None:
        return 0.0, sag
    if last_out == len(pts) - 1:
        return math.inf, sag
    (t0, d0), (t1, d1) = pts[last_out], pts[last_out + 1]
    edge = 0.02 if d0 > 0 else -0.02
    return t0 + (d0 - edge) / (d0 - d1) * (t1 - t0) - window[0], sag


def _near(got: Any, want: float, rel: float = 1e-5, abs_: float = 1e-9) -> bool:
    if got is None or got == "inf":
        return (got is None and math.isnan(want)) or (got == "inf" and want == math.inf)
    return got == pytest.approx(want, rel=rel, abs=abs_)


def test_every_case_metric_from_the_traces(builds: tuple[Path, Path, list[tuple]]) -> None:
    """The §4 table (IAE, overshoot on steps only, back within ±2 cm while the event acts, peak
    sag, altitude std over the last 5 s, thrust TV, Δu on its box, switches) from the CSVs."""
    import numpy as np

    root = builds[0].parent
    rows = json.loads((root / "metrics.json").read_text())["section4"]
    assert len(rows) == 24
    for row in rows:
        df = _csv(root, f"{row['case']}_{row['controller']}.csv")
        t, h, sp = df.t.to_numpy(), df.altitude.to_numpy(), df.setpoint.to_numpy()
        e = np.abs(sp - h)
        assert _near(row["iae"], float(np.sum((e[1:] + e[:-1]) / 2 * np.diff(t))), rel=1e-5)
        if row["case"] in STEP_CASES:
            step = sp[-1] - h[0]
            want = 100 * max(0.0, (h.max() - h[0]) / step - 1)
            assert _near(row["overshoot"], want, rel=1e-5, abs_=1e-6)
        else:  # overshoot means nothing on a ramp, a sinusoid or a hold
            assert row["overshoot"] is None and row["settling_time"] is None
        if row["case"] in EVENT:
            back, sag = _back_and_sag(t, h, sp, EVENT[row["case"]])
            assert _near(row["back_in_band_s"], back, rel=1e-5, abs_=1e-6), row
            assert _near(row["peak_sag"], sag, rel=1e-5, abs_=1e-8), row
        else:
            assert row["back_in_band_s"] is None
        # the last 5 s: the CSV's 9-digit times cannot tell whether the sample at exactly
        # t_end - 5 was in; either choice is the definition
        stds = [float(np.std(h[k] - sp[k])) for k in (t >= t[-1] - 5 - 1e-6, t > t[-1] - 5 + 1e-6)]
        assert any(_near(row["altitude_std_tail"], s, rel=1e-4) for s in stds), (row, stds)
        assert _near(row["thrust_tv"], float(np.abs(np.diff(df.thrust)).sum()), rel=1e-5)
        if row["controller"] == "PID":
            assert row["du_on_limit_share"] is None  # the PID has no command moves
        else:
            du = np.abs(np.diff(df.command))
            assert _near(row["du_on_limit_share"], float(np.mean(du >= 0.05 - 1e-7)), abs_=1e-6)
        if "mode" in df:
            changes = int((df["mode"] != df["mode"].shift()).iloc[1:].sum())
            assert row["switches"] == changes, row
        else:
            assert row["switches"] == 0


def test_solver_table_from_the_traces(builds: tuple[Path, Path, list[tuple]]) -> None:
    import numpy as np

    root = builds[0].parent
    t_max = 2 * 0.55 * 9.81  # QuadrotorParams: T_max = 2 m g (docs/plant.md)
    for row in json.loads((root / "metrics.json").read_text())["solver_comparison"]:
        df = _csv(root, f"solver_{row['solver']}_DMC.csv")
        h, sp, t = df.altitude.to_numpy(), df.setpoint.to_numpy(), df.t.to_numpy()
        e = np.abs(sp - h)
        assert _near(row["iae"], float(np.sum((e[1:] + e[:-1]) / 2 * np.diff(t))), rel=1e-5)
        assert _near(row["overshoot"], 100 * max(0.0, (h.max() - 1.0) / 2.0 - 1), rel=1e-5)
        assert _near(row["max_altitude"], float(h.max()))
        assert _near(row["max_abs_du"], float(np.abs(np.diff(df.command)).max()), rel=1e-5)
        on = (df.thrust >= t_max - 1e-6) | (df.thrust <= 1e-6)
        assert _near(row["thrust_saturated_share"], float(on.mean()), abs_=1e-6)
        assert row["qp_steps"] == int((df.status != "fast_path").sum())
        assert _near(row["thrust_tv"], float(np.abs(np.diff(df.thrust)).sum()), rel=1e-5)


def test_sampling_table_from_the_traces(builds: tuple[Path, Path, list[tuple]]) -> None:
    import numpy as np

    root = builds[0].parent
    for row in json.loads((root / "metrics.json").read_text())["sampling_times"]:
        df = _csv(root, f"step_dt{row['dt']:g}_{row['controller']}.csv")
        h, sp, t = df.altitude.to_numpy(), df.setpoint.to_numpy(), df.t.to_numpy()
        if row["dt"] < 1e-3:
            # the CSV keeps every 25th sample of the 1e-4 s runs: its peak can only be lower
            assert row["max_altitude"] >= h.max() - 1e-9
            continue
        e = np.abs(sp - h)
        assert _near(row["iae"], float(np.sum((e[1:] + e[:-1]) / 2 * np.diff(t))), rel=1e-5)
        assert _near(row["max_altitude"], float(h.max()))
        swings = [
            float(np.abs(h[k] - sp[k]).max()) for k in (t >= t[-1] - 2 - 1e-6, t > t[-1] - 2 + 1e-6)
        ]
        assert any(_near(row["late_swing"], s, abs_=1e-8) for s in swings), (row, swings)


def test_rls_table_from_the_traces(builds: tuple[Path, Path, list[tuple]]) -> None:
    import numpy as np

    root = builds[0].parent
    for row in json.loads((root / "metrics.json").read_text())["rls_convergence"]:
        df = _csv(root, f"rls_rho{row['rho']:g}.csv")
        for n in ("a1", "a2", "b1"):
            rel = np.abs(df[n].to_numpy() - row[f"{n}_ref"]) / abs(row[f"{n}_ref"])
            out = np.flatnonzero(rel > 0.05)
            if out.size and out[-1] == rel.size - 1:
                assert row[f"settle_{n}_s"] == "inf"
            else:  # 6-digit reference in metrics.json: allow one sample either way
                want = (out[-1] + 1) * 0.025 if out.size else 0.0
                assert abs(row[f"settle_{n}_s"] - want) <= 0.025 + 1e-9
            assert _near(row[n], float(df[n].iloc[-1]))


def test_seed_summary_from_the_runs(builds: tuple[Path, Path, list[tuple]]) -> None:
    import numpy as np
    import pandas as pd

    root = builds[0].parent
    runs = pd.read_csv(root / "seed_runs.csv")
    summary = json.loads((root / "metrics.json").read_text())["statistics"]
    assert summary
    for row in summary:
        g = runs[
            (runs.noise == row["noise"])
            & (runs.case == row["case"])
            & (runs.controller == row["controller"])
        ]
        iae = np.sort(g.iae.to_numpy())
        assert row["runs"] == len(iae)
        assert _near(row["iae_median"], float(np.percentile(iae, 50)))
        assert _near(row["iae_p10"], float(np.percentile(iae, 10)))
        assert _near(row["iae_p90"], float(np.percentile(iae, 90)))
        base = runs[
            (runs.noise == row["noise"]) & (runs.case == row["case"]) & (runs.controller == "DMC")
        ].set_index("seed")["iae"]
        ratios = [r.iae / (base[r.seed] if len(base) > 1 else base.iloc[0]) for r in g.itertuples()]
        assert _near(row["ratio_to_dmc_median"], float(np.median(ratios)))
        assert _near(row["ratio_to_dmc_worst"], float(np.max(ratios)))
        assert row["switches_max"] == int(g.switches.max())
        assert row["false_switches_total"] == int(g.false_switches.sum())
        delay = g.detection_delay.max()
        assert _near(row["detection_delay_max"], float(delay) if delay == delay else math.nan)
