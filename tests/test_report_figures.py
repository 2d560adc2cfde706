"""The report's figures (admc/apps/report/figures.py) on synthetic traces: every label inside
its figure, round-off never drawn as a signal, identical traces both visible, heatmap text
readable on its cell."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from admc.apps.report import figures


def _trace(h: np.ndarray, force_estimate: np.ndarray | None = None, mode: bool = False) -> Any:
    t = np.arange(h.size) * 0.025
    extra: dict[str, np.ndarray] = {}
    if mode:
        extra["mode"] = np.array(["nominal"] * h.size)
        extra["force_estimate"] = force_estimate if force_estimate is not None else np.zeros(h.size)
    return SimpleNamespace(
        t=t,
        altitude=h,
        setpoint=np.ones(h.size),
        thrust=5.3955 + 0.1 * np.sin(t),
        command=h.copy(),
        disturbance=np.zeros(h.size),
        extra=extra,
    )


@pytest.fixture
def captured(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """The figures as drawn, kept open instead of saved."""
    figs: list[Any] = []

    def keep(fig: Any, path: Path, dpi: int = 100) -> Path:
        fig.canvas.draw()
        figs.append(fig)
        return path

    monkeypatch.setattr(figures, "save", keep)
    return figs


def _texts_inside(fig: Any) -> None:
    """Everything drawn (labels, titles, annotations: matplotlib's tight bounding box of the
    visible artists) lies within the figure."""
    renderer = fig.canvas.get_renderer()
    tight = fig.get_tightbbox(renderer)  # inches
    w, h = fig.get_size_inches()
    eps = 0.01
    assert tight.x0 >= -eps and tight.y0 >= -eps, tight
    assert tight.x1 <= w + eps and tight.y1 <= h + eps, (tight, (w, h))


def test_case_figure_labels_inside_and_round_off_flat(captured: list[Any]) -> None:
    n = 400
    h = 1.0 + 0.01 * np.sin(np.arange(n) / 20)
    round_off = 1e-14 * np.sin(np.arange(n))  # the F̂ of a ramp: round-off, not a force
    traces = {
        "PID": _trace(h + 0.02),
        "DMC": _trace(h),
        "ADMC": _trace(h + 1e-4, round_off, mode=True),  # 0.1 mm from DMC: the same to a reader
    }
    figures.case_figure("ramp", "ramp (Fig. 7)", traces, None, 10.791, 0.05, Path("x.png"))
    (fig,) = captured
    _texts_inside(fig)  # the T_max label was cut off at the right edge
    twins = [a for a in fig.axes if a.get_ylabel().startswith("F̂")]
    assert twins and np.ptp(twins[0].get_ylim()) >= 1.0  # ±1e-14 N drawn flat
    alt = fig.axes[0]
    labels = [ln.get_label() for ln in alt.get_lines()]
    assert any(lbl.startswith("ADMC (= DMC here") for lbl in labels)
    dashed = [ln for ln in alt.get_lines() if ln.get_label().startswith("ADMC")]
    assert dashed[0].get_linestyle() != "-"
    thrust_zoom = fig.axes[2]
    lo, hi = thrust_zoom.get_ylim()
    assert lo < 5.3955 < hi and hi - lo < 3.0  # about hover, not 0-11 N


def test_styles_keep_distinct_traces_solid() -> None:
    st = figures.styles({"A": _trace(np.ones(10)), "B": _trace(np.ones(10) + 0.1)})
    assert st["A"]["ls"] == "-" and st["B"]["ls"] == "-" and st["B"]["label"] == "B"


def test_min_span_widens_only_a_narrow_axis() -> None:
    plt = figures.pyplot()
    fig, (a, b) = plt.subplots(2)
    a.plot([0, 1], [0, 1e-14])
    b.plot([0, 1], [0, 5])
    figures.min_span(a, 1.0)
    figures.min_span(b, 1.0)
    assert np.ptp(a.get_ylim()) == pytest.approx(1.0)
    assert b.get_ylim()[1] >= 5
    plt.close(fig)


@pytest.mark.parametrize(
    ("rgb", "colour"),
    [((1.0, 1.0, 0.0), "k"), ((0.993, 0.906, 0.144), "k"), ((0.267, 0.005, 0.329), "w")],
)
def test_heatmap_text_by_luminance(rgb: tuple[float, float, float], colour: str) -> None:
    # viridis' yellow end and purple end (matplotlib's table): black on yellow, white on purple
    assert figures.text_colour(rgb) == colour


def test_heatmap_annotations_readable(captured: list[Any]) -> None:
    v = np.array([[0.1, 0.2], [0.3, 0.9]])
    figures.heatmap_figure((5, 20), (0.01, 1.0), {"a IAE (m·s)": v, "b IAE (m·s)": v}, Path("x"))
    (fig,) = captured
    _texts_inside(fig)
    heatmaps = [a for a in fig.axes if a.get_images()]  # the others are colour bars
    assert len(heatmaps) == 2
    for ax in heatmaps:
        (im,) = ax.get_images()
        assert im.get_cmap().name == figures.HEATMAP_CMAP
        for text in ax.texts:
            cell = im.get_cmap()(im.norm(float(text.get_text())))
            y = figures.luminance(cell)
            # contrast ratio of the text on its cell (WCAG): at least 4.5
            t = 0.0 if text.get_color() == "k" else 1.0
            ratio = (max(y, t) + 0.05) / (min(y, t) + 0.05)
            assert ratio >= 4.5, (text.get_text(), ratio)
