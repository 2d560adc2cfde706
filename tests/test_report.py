"""``admc.apps.report.write_report``: files, determinism, bad output paths, and the page in a real
browser (headless Debian chromium: every image loads, no relative link is broken)."""

from __future__ import annotations

import json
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
  var out = Array.from(document.images).map(function (i) {
    return {src: i.getAttribute('src'), w: i.naturalWidth, ok: i.complete};
  });
  var pre = document.createElement('pre');
  pre.id = 'admc-img-check';
  pre.textContent = JSON.stringify(out);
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
    res = _chromium(tmp_path / "profile", "--dump-dom", check.as_uri())
    assert res.returncode == 0, res.stderr[-2000:]
    start = res.stdout.find('id="admc-img-check">')
    assert start >= 0, "the check script did not run"
    body = res.stdout[start + len('id="admc-img-check">') :]
    import html

    imgs = json.loads(html.unescape(body[: body.index("</pre>")]))
    assert len(imgs) == len(_parse(index).imgs) >= 14
    for img in imgs:
        assert img["ok"] and img["w"] > 0, f"image did not load: {img['src']}"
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


def test_a_tuning_study_feeds_the_report(tmp_path: Path) -> None:
    """A study's result file given to the report (``admc report --study CSV``) gets a section:
    its best setting per scenario — the row with the lowest median IAE over replicates, checked
    here against pandas on the raw rows — and its figures, every link resolving."""
    import pandas as pd

    from admc.apps.study import load_study, run_study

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
    best = json.loads((index.parent / "metrics.json").read_text())["studies"][0]["best"]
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
