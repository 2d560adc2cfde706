"""The fast margins (admc.models.frequency) against the reference path and against analysis.

References, each independent of the fast path's algebra:

- python-control: the DMC's state space (``dmc_state_space``) and the cascade joined by
  ``control.interconnect`` (``_open_loop``), evaluated by ``control.frequency_response``;
- ``cascade_margins(method="interconnect")``, today's function, margins by
  ``control.stability_margins`` on a spline through its grid;
- a discrete integrator with delay, :math:`L = k\\Delta t\\,z^{-d}/(z - 1)`, whose crossings
  and margins are known in closed form.

The full comparisons with the reference path take 1-8 s of CPU a cascade: the default cascade
runs always, the others with ``ADMC_SLOW_MARGINS=1`` (docs/performance.md, "Margins: how fast,
how exact"). No timing is asserted here; the speed is measured by ``admc.apps.bench.margins``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from typing import Any

import control
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import admc
from admc.exceptions import ProblemError
from admc.models import frequency
from admc.models import linear as lin
from admc.models.quadrotor import QuadrotorParams

SLOW = os.environ.get("ADMC_SLOW_MARGINS", "") == "1"
slow = pytest.mark.skipif(
    not SLOW,
    reason="the reference path takes 1-8 s of CPU a cascade: set ADMC_SLOW_MARGINS=1",
)
DT = 0.025
#: margins of the two paths agree to these (the brief of issue 19: 0.01 dB, 0.05 degrees)
DB, DEG, REL_W = 0.01, 0.05, 1e-4

CASES: dict[str, tuple[Callable[[], Any], bool | None]] = {
    "default": (lambda: admc.dmc_loop(), None),
    "filtered": (lambda: admc.dmc_loop(sigma_y=0.02, alpha=0.7), None),
    "physical-nominal": (lambda: admc.admc_loop(variant="physical", sigma_y=0.005), False),
    "physical-disturbance": (lambda: admc.admc_loop(variant="physical", sigma_y=0.005), True),
    "force-nominal": (lambda: admc.admc_loop(variant="force"), False),
    "force-disturbance": (lambda: admc.admc_loop(variant="force"), True),
    "paper-model": (lambda: admc.dmc_loop("paper", p=5, c=5), None),
    "paper-unstable": (lambda: admc.dmc_loop("paper", p=5, c=5, alpha=0.0), None),
}


def blocks(cascade: Any, feed_forward: bool | None) -> tuple[list[Any], list[list[str]], Any, Any]:
    """The blocks and connections cascade_margins builds (its own first lines)."""
    outer = cascade.outer
    dmc = getattr(outer, "dmc", outer)
    observer = getattr(outer, "observer", None)
    ff, mode_alpha = lin._analysed_mode(outer, observer, feed_forward)
    dmc_ss = lin.dmc_state_space(dmc, DT, alpha=mode_alpha)
    gains = cascade.inner.gains
    syss, conns = lin._cascade_blocks(
        dmc_ss, gains, QuadrotorParams(), observer if ff else None, DT
    )
    if getattr(cascade, "estimator", None) is not None:
        lin._insert_filter(syss, conns, cascade, cascade.estimator, ff)
    return syss, conns, dmc, mode_alpha


def assert_margins_equal(fast: lin.CascadeMargins, ref: lin.CascadeMargins, db: float = DB) -> None:
    for brk in ("outer", "sensor"):
        a, b = getattr(fast, brk), getattr(ref, brk)
        for name in ("gain_margin_db", "lower_gain_margin_db"):
            x, y = getattr(a, name), getattr(b, name)
            if math.isinf(y):
                assert x == y, (brk, name)
            else:
                assert x == pytest.approx(y, abs=db), (brk, name)
        if math.isinf(b.phase_margin):
            assert a.phase_margin == b.phase_margin and math.isnan(a.crossover_frequency)
        else:
            assert a.phase_margin == pytest.approx(b.phase_margin, abs=DEG), brk
            assert a.crossover_frequency == pytest.approx(b.crossover_frequency, rel=REL_W), brk
    assert fast.spectral_radius == pytest.approx(ref.spectral_radius, abs=1e-9)


# --------------------------------------------------------------------------- 1. the DMC block


@pytest.mark.parametrize("case", ["default", "force-disturbance", "paper-model"])
@pytest.mark.parametrize("n_w", [7, 60])  # both ways of summing the FIR
def test_dmc_response_equals_its_state_space(case: str, n_w: int) -> None:
    cascade = CASES[case][0]()
    dmc = getattr(cascade.outer, "dmc", cascade.outer)
    assert case != "force-disturbance" or dmc._sd is not None  # the d input is exercised
    w = np.logspace(-3, math.log10(math.pi / DT * 0.99), n_w)
    for alpha in (None, 0.3):
        got = frequency.dmc_frequency_response(dmc, DT, alpha=alpha)(w)
        ref = control.frequency_response(lin.dmc_state_space(dmc, DT, alpha=alpha), w)
        want = np.moveaxis(np.asarray(ref.complex).reshape(1, 2, n_w), -1, 0)
        scale = np.abs(want).max(axis=0)
        scale[scale == 0] = 1.0  # no disturbance response: both columns are exactly 0
        np.testing.assert_allclose(got / scale, want / scale, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- 2. the network


@pytest.mark.parametrize("case", list(CASES))
def test_loops_and_closed_loop_equal_the_interconnect(case: str) -> None:
    """Both loop breaks on 25 frequencies against python-control's interconnect, and the
    spectral radius from the blocks' closed loop against the interconnect's.

    Below ~0.05 rad/s the loops grow as 1/w^4 (the plant's double integrator, the PID's and the
    DMC's integral actions: poles at z = 1) and the interconnect's 300-state solve loses its
    digits first (at 1e-3 rad/s, |L| ~ 1e13, it is flat where the loop grows 7-fold a grid
    step): compared from 0.05 rad/s up, far below any crossing, to a relative 1e-9 near
    |L| = 1 growing as |L| (the reference's rounding, ~1e-6 at |L| ~ 4e6)."""
    make, ff = CASES[case]
    syss, conns, dmc, mode_alpha = blocks(make(), ff)
    dmc_response = frequency.dmc_frequency_response(dmc, DT, alpha=mode_alpha)
    w = np.logspace(math.log10(0.05), math.log10(math.pi / DT * 0.999), 25)
    for cut in (("dmc.cmd", "pid_r.cmd"), ("plant.h", "sensor.h")):
        ref_sys = lin._open_loop(syss, conns, cut, DT)
        ref = np.ravel(control.frequency_response(ref_sys, w).complex)
        got = lin._fast_open_loop(syss, conns, cut, DT, dmc_response)(w)
        rel = np.abs(got - ref) / np.abs(ref)
        assert np.all(rel < 1e-9 + 1e-11 * np.abs(ref)), (cut, rel.max())
    sensor = lin._open_loop(syss, conns, ("plant.h", "sensor.h"), DT)
    closed = control.feedback(sensor, 1, sign=-1)
    A, c = frequency.Network.of(syss, lin._links(conns, None)).closed_loop("plant.h")
    assert A.shape == closed.A.shape
    ref_rho = lin._spectral_radius(closed)
    assert frequency.spectral_radius(A, c) == pytest.approx(ref_rho, abs=1e-10)
    ref_eig = np.sort_complex(np.round(np.linalg.eigvals(closed.A), 6))
    got_eig = np.sort_complex(np.round(np.linalg.eigvals(A), 6))
    assert np.abs(got_eig - ref_eig).max() < 1e-4  # the same poles (clustered ones to 1e-4)


# --------------------------------------------------------------------------- 3. analysis


def integrator_with_delay(k: float, d: int) -> Callable[[np.ndarray], np.ndarray]:
    """L = k dt z^-d / (z - 1) through a Network of two python-control blocks, cut at the
    integrator's input (negative feedback, as cascade_margins' loops)."""
    integ = control.ss([[1.0]], [[1.0]], [[k * DT]], [[0.0]], DT, inputs=["e"], outputs=["x"])
    integ.name = "int"
    delay = control.ss(control.tf([1.0], [1.0] + [0.0] * d, DT), inputs=["x"], outputs=["y"])
    delay.name = "delay"
    net = frequency.Network.of([integ, delay], [["delay.x", "int.x"]])
    evaluate = net.evaluator("int.e", "delay.y", DT)
    return lambda w: evaluate(w)


@settings(max_examples=40)
@given(k_dt=st.floats(0.02, 1.5), d=st.integers(0, 12))
def test_integrator_with_delay_margins_in_closed_form(k_dt: float, d: int) -> None:
    r""":math:`|L| = k\Delta t / (2\sin(\theta/2))`, :math:`\angle L = -\pi/2 - (d + 1/2)\theta`
    at :math:`\theta = \omega\Delta t`: phase crossovers at
    :math:`\theta_n = (4n + 1)\pi/(2d + 1)`, gain margin :math:`2\sin(\theta_n/2)/(k\Delta t)`;
    gain crossover :math:`\theta_c = 2\arcsin(k\Delta t/2)`, phase margin
    :math:`90° - (d + 1/2)\theta_c`."""
    w = frequency.margin_grid(DT, 400)
    got = frequency.loop_crossings(integrator_with_delay(k_dt / DT, d), w)
    theta_max = math.pi * 0.999
    theta_n = [(4 * n + 1) * math.pi / (2 * d + 1) for n in range(d + 1)]
    theta_n = [t for t in theta_n if t < theta_max]
    np.testing.assert_allclose(got.w_phase, np.array(theta_n) / DT, rtol=1e-10, atol=0)
    gm = [2 * math.sin(t / 2) / k_dt for t in theta_n]
    np.testing.assert_allclose(got.gain, gm, rtol=1e-9, atol=0)
    theta_c = 2 * math.asin(k_dt / 2)
    assert got.w_gain == pytest.approx([theta_c / DT], rel=1e-10)
    pm = 90.0 - math.degrees((d + 0.5) * theta_c)
    pm = (pm + 180.0) % 360.0 - 180.0
    assert got.phase == pytest.approx([pm], abs=1e-8)
    margins = lin._margins_of(got.gain, got.phase, got.w_gain)
    up = [g for g in gm if g > 1.0]
    want = 20 * math.log10(min(up)) if up else math.inf  # d = 0: the phase stops at -180
    assert margins.gain_margin_db == pytest.approx(want, abs=1e-8)
    assert margins.phase_margin == pytest.approx(pm, abs=1e-8)


def test_no_crossing_gives_infinite_margins() -> None:
    """A constant loop gain of 0.5: no crossing of either kind on the grid."""
    got = frequency.loop_crossings(lambda w: np.full(np.size(w), 0.5 + 0j), np.logspace(-3, 2))
    assert got.gain.size == got.phase.size == 0
    m = lin._margins_of(got.gain, got.phase, got.w_gain)
    assert (m.gain_margin_db, m.lower_gain_margin_db, m.phase_margin) == (
        math.inf,
        -math.inf,
        math.inf,
    )
    assert math.isnan(m.crossover_frequency)


# --------------------------------------------------------------------------- 4. cascade_margins


def test_default_cascade_equals_the_reference_path() -> None:
    """Today's function (the interconnect, 800 points) against the fast path, both defaults."""
    cascade = admc.dmc_loop()
    assert_margins_equal(
        lin.cascade_margins(cascade), lin.cascade_margins(cascade, method="interconnect")
    )


@slow
@pytest.mark.parametrize("case", [c for c in CASES if c != "default"])
def test_shipped_cascades_equal_the_reference_path(case: str) -> None:
    make, ff = CASES[case]
    cascade = make()
    fast = lin.cascade_margins(cascade, feed_forward=ff)
    ref = lin.cascade_margins(cascade, feed_forward=ff, method="interconnect")
    assert_margins_equal(fast, ref)


TUNINGS = st.tuples(
    st.integers(5, 60),  # p
    st.integers(1, 20),  # c (clipped to p)
    st.floats(1e-4, 10.0).map(lambda r: float(r)),
    st.floats(0.0, 0.95),
)


def tuned(p: int, c: int, r: float, alpha: float) -> Any:
    return admc.dmc_loop(p=p, c=min(c, p), r=r, alpha=alpha)


def assert_crossings_are_the_interconnects(cascade: Any) -> None:
    """At the fast path's crossings, the interconnect's loop (python-control) has |L| = 1
    or a real negative value, and the margins read off it are the fast path's."""
    syss, conns, dmc, _ = blocks(cascade, None)
    dmc_response = frequency.dmc_frequency_response(dmc, DT)
    grid = frequency.margin_grid(DT, 800)
    for cut in (("dmc.cmd", "pid_r.cmd"), ("plant.h", "sensor.h")):
        loop = lin._fast_open_loop(syss, conns, cut, DT, dmc_response)
        got = frequency.loop_crossings(loop, grid)
        ref_sys = lin._open_loop(syss, conns, cut, DT)
        if got.w_gain.size:
            at = np.ravel(control.frequency_response(ref_sys, got.w_gain).complex)
            np.testing.assert_allclose(np.abs(at), 1.0, rtol=0, atol=1e-8)
            pm = np.remainder(np.angle(at, deg=True), 360.0) - 180.0
            np.testing.assert_allclose(got.phase, pm, rtol=0, atol=1e-6)
        if got.w_phase.size:
            at = np.ravel(control.frequency_response(ref_sys, got.w_phase).complex)
            assert np.all(at.real < 0)
            np.testing.assert_allclose(at.imag / np.abs(at), 0.0, rtol=0, atol=1e-8)
            np.testing.assert_allclose(got.gain, 1.0 / np.abs(at), rtol=1e-8, atol=0)


@settings(max_examples=6)
@given(TUNINGS)
@example((5, 1, 1e-4, 0.0))  # the reference's spline is 0.012 dB off here (sensor break)
@example((5, 1, 0.0078125, 0.0))  # the reference fails here (FITPACK refuses its grid data)
def test_drawn_tunings_crossings_are_the_interconnects(
    tuning: tuple[int, int, float, float],
) -> None:
    assert_crossings_are_the_interconnects(tuned(*tuning))


@slow
@settings(max_examples=25)
@given(TUNINGS)
def test_drawn_tunings_equal_the_reference_path(tuning: tuple[int, int, float, float]) -> None:
    """To 0.05 dB here: the reference's spline is off by up to 0.012 dB on drawn tunings (at
    (5, 1, 1e-4, 0) it gives 12.6795 dB where python-control's interconnect evaluated at the
    crossing gives 12.6918 dB, the fast path's value). Where the reference fails (its grid
    meets a numerically singular point near z = 1, control's FRD spline refuses the data and
    ``stability_margins`` raises ValueError: (5, 1, 0.0078125, 0)), the fast path's
    crossings are checked on the interconnect instead."""
    cascade = tuned(*tuning)
    fast = lin.cascade_margins(cascade)
    try:
        ref = lin.cascade_margins(cascade, method="interconnect")
    except ValueError:
        assert_crossings_are_the_interconnects(cascade)
        return
    assert_margins_equal(fast, ref, db=0.05)


# --------------------------------------------------------------------------- 5. bad input


@pytest.mark.parametrize("method", ["Fast", "", "slow"])
def test_unknown_method_is_a_problem_error_naming_it(method: str) -> None:
    with pytest.raises(ProblemError, match=r"^method: .* is not one of 'fast', 'interconnect'"):
        lin.cascade_margins(admc.dmc_loop(), method=method)


# --------------------------------------------------------------------------- 6. the benchmark


def test_bench_rows_describe_the_calls_made(monkeypatch: pytest.MonkeyPatch) -> None:
    """The benchmark's statistics over the calls it made (counted by a wrapper), not a
    verdict on their speed."""
    from admc.apps.bench import margins as bench

    calls: list[str] = []
    real = lin.cascade_margins

    def counted(*args: Any, **kwargs: Any) -> lin.CascadeMargins:
        calls.append(kwargs.get("method", "fast"))
        return real(*args, **kwargs)

    monkeypatch.setattr(lin, "cascade_margins", counted)
    rows = bench.margins_timing(calls=3, reference_calls=0, n_freq=100)
    assert [r.method for r in rows] == ["fast"] and rows[0].calls == 3
    assert calls == ["fast"] * 4  # one untimed call first
    r = rows[0]
    assert 0 < r.median_s <= r.p99_s <= r.max_s and r.cpu_median_s > 0
    assert bench.timing_markdown_row(r).count("|") == bench.TIMING_MARKDOWN_HEAD.count("|") // 2


def test_margins_follow_the_gain_scale_an_adaptation_sets() -> None:
    """The altitude PID's gains are proportional to the mass and the plant is 1/(m s²), so a
    PID scaled by 1.5 on a vehicle 1.5 times heavier is the nominal loop again (the loop
    model, and the DMC's, are the same): its margins must be the nominal ones (DMC₀: a
    filter's force noise is in newtons, so a filtered loop is not mass-invariant). Analysing
    the unscaled gains instead (the gains an adaptation does not fly) differs by degrees."""
    from admc import dmc_loop

    heavy = QuadrotorParams(mass=QuadrotorParams().mass * 1.5)
    nominal = lin.cascade_margins(dmc_loop())
    scaled = dmc_loop()
    scaled.inner.set_gain_scale(1.5)
    got = lin.cascade_margins(scaled, heavy)
    for brk in ("outer", "sensor"):
        a, b = getattr(got, brk), getattr(nominal, brk)
        assert a.phase_margin == pytest.approx(b.phase_margin, abs=1e-6)
        assert a.gain_margin_db == pytest.approx(b.gain_margin_db, abs=1e-6)
    unscaled = lin.cascade_margins(dmc_loop(), heavy)
    assert abs(unscaled.sensor.phase_margin - nominal.sensor.phase_margin) > 1.0
