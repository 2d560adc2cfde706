"""The default ADMC in C (``admc_adapt.c``: :class:`admc.sim.c_cascade.CADMC`) against the
Python ADMC (``admc_loop()``: :class:`admc.adaptive.physical.PhysicalAdaptation` in a
:class:`admc.sim.cascade.Cascade`).

The reference is the Python controller run side by side: both are fed the same measurements,
set-points and applied thrusts in lockstep while the Python one flies the plant, and every
sample's applied thrust, altitude command, estimator columns, mode, effective mass, RLS
estimate and feed-forward are compared, then the switches and the refresh counts.

Two references. ``admc_loop(engine="c")`` runs the adaptation, the filter and the PID in Python
and only its DMC in C: the very part this file is about (estimator, adaptation, PID) is then
Python against C, and everything must agree to 1e-12 (it is bitwise equal). Against the
all-Python ``admc_loop()`` the adaptation's columns are still bitwise equal (they see only the
measurements and the applied thrust), while the thrust carries the DMC's own rounding (DAQP is
compiled with its wheel's ``-fassociative-math``: ~1e-15 per sample, accumulated by the DMC and
the PID's integral and amplified by the PID's gain, measured 3e-11 N on ``payload80``), which
tests/test_codegen.py bounds for the DMC itself; here it is bounded at 1e-9 N.

Noise levels: the scenario's sensor noise 0, 1 and 2 cm, each with the declared noise
``sigma_y`` of the filter it is flown with (above 5 mm the adaptation is quiet), and the full
adaptation (``sigma_y`` = 3 mm: the supervisor, the fast gain and the feed-forward run) on a
noise-free and a 3 mm sensor. A declared noise of 0 is not a filter (``sigma_y`` > 0), so
"0 cm" is the noise-free sensor under a declared 3 mm or 2 cm.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from admc.codegen.build import C_DIR, compiler
from admc.codegen.exceptions import ExportError
from admc.estimation.vertical import VerticalKalman
from admc.models.quadrotor import Quadrotor
from admc.sim.loops import admc_loop, dmc_loop
from admc.sim.presets import ROBUST_ADMC
from admc.sim.scenarios import SCENARIOS
from admc.sim.simulate import simulate

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")
TOL = 1e-12
PLANT_CHANGES = (
    "payload",
    "payload50",
    "payload80",
    "thrust_loss",
    "thrust_loss40",
    "disturbance",
    "gust",
)
SENSOR_FAULTS = ("bias_step", "drift", "dropout", "nan_burst", "spike", "stuck")
#: (scenario noise, declared sigma_y) in m
NOISE = ((0.0, 0.003), (0.003, 0.003), (0.0, 0.02), (0.01, 0.01), (0.02, 0.02))
_FLOATS = ("altitude_estimate", "force_estimate", "effective_mass")
_M0 = admc_loop().adaptation.params.mass
#: a supervisor that switches every few samples on a 3 mm sensor (false alarms)
HAIR_TRIGGER = {"threshold": 0.5, "hold": 1, "warmup": 0, "drift": 0.0}


class ADMCLockstep:
    """The Python ADMC flies; the C ADMC gets the same inputs; every sample is compared."""

    def __init__(self, py: Any, c: Any) -> None:
        self.py, self.c, self.p = py, c, py.p
        self.worst: dict[str, float] = {}
        self.mismatch: list[tuple[int, str, Any, Any]] = []
        self.k = 0

    def _diff(self, key: str, a: float, b: float) -> None:
        d = 0.0 if (math.isnan(a) and math.isnan(b)) else abs(a - b)
        if not d <= self.worst.get(key, 0.0):
            self.worst[key] = d

    def step(self, y: float, setpoint: Any) -> float:
        py, c = self.py, self.c
        a, b = py.step(y, setpoint), c.step(y, setpoint)
        self._diff("thrust", a, b)
        self._diff("command", py.last_command, c.last_command)
        fa, fb = py.trace_fields(), c.trace_fields()
        if list(fa) != list(fb):
            self.mismatch.append((self.k, "fields", list(fa), list(fb)))
        for key in _FLOATS:
            self._diff(key, fa[key], fb[key])
        for key in ("sensor_fault", "mode"):
            if fa[key] != fb[key]:
                self.mismatch.append((self.k, key, fa[key], fb[key]))
        ad = py.adaptation
        self._diff("mass_estimate", ad.mass_estimator.mass, c.mass_estimate)
        self._diff("feed_forward", ad._force_ff, c.force_feed_forward)
        self._diff("rate", py.estimator.rate, float(c._x[1]))
        if str(py.last_status) != str(c.last_status):
            self.mismatch.append((self.k, "status", py.last_status, c.last_status))
        self.k += 1
        return a

    def record_applied(self, thrust: float) -> None:
        self.py.record_applied(thrust)
        self.c.record_applied(thrust)

    def counts(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        ad, c = self.py.adaptation, self.c
        py = (ad.n_refresh, ad.n_refresh_rejected, self.py.n_faults, ad.n_redesign)
        py_design = (ad.design_sigma,) if ad.n_redesign else ()
        c_design = (c.design_sigma,) if c.n_redesign else ()
        return (*py, *py_design), (
            c.n_refresh,
            c.n_refresh_rejected,
            c.n_faults,
            c.n_redesign,
            *c_design,
        )


def _fly(
    name: str, noise_std: float, sigma_y: float, reference: str = "c-dmc", seed: int = 5, **kw: Any
) -> Any:
    from admc.sim.c_cascade import CADMC, compile_cascade

    c = compile_cascade(admc_loop(sigma_y=sigma_y, **kw))
    assert isinstance(c, CADMC)
    engine = {"engine": "c"} if reference == "c-dmc" else {}
    lock = ADMCLockstep(admc_loop(sigma_y=sigma_y, **engine, **kw), c)
    simulate(Quadrotor(), lock, SCENARIOS[name].with_(noise_std=noise_std), seed=seed)
    return lock


def _assert_equal(lock: ADMCLockstep, tol: float = TOL, thrust_tol: float = TOL) -> None:
    for key, worst in lock.worst.items():
        assert worst <= (thrust_tol if key in ("thrust", "command") else tol), (key, worst)
    assert lock.mismatch == []
    py_counts, c_counts = lock.counts()
    assert py_counts == c_counts
    assert lock.py.switch_times == lock.c.switch_times


@needs_cc
@pytest.mark.parametrize(("noise", "sigma_y"), NOISE, ids=[f"{n}-{s}" for n, s in NOISE])
@pytest.mark.parametrize("name", PLANT_CHANGES + SENSOR_FAULTS)
def test_c_admc_equals_python_admc_on_every_shipped_case(
    name: str, noise: float, sigma_y: float
) -> None:
    lock = _fly(name, noise, sigma_y)
    _assert_equal(lock)


@needs_cc
@pytest.mark.parametrize("seed", [11, 23])
@pytest.mark.parametrize("sigma_y", [0.003, 0.01, 0.02])
def test_other_noise_draws_are_equal_too(sigma_y: float, seed: int) -> None:
    """The noisy pairs again on other noise draws (the plant changes)."""
    for name in PLANT_CHANGES:
        _assert_equal(_fly(name, sigma_y, sigma_y, seed=seed))


@needs_cc
def test_the_cases_reach_refreshes_switches_faults_and_both_schedules() -> None:
    """What the equality above covers, counted on the Python reference: refreshes under the
    full and the quiet schedule, supervisor switches, rejected samples."""
    full = _fly("payload80", 0.003, 0.003)
    quiet = _fly("thrust_loss40", 0.02, 0.02)
    faults = _fly("bias_step", 0.003, 0.003)
    assert full.py.adaptation.n_refresh > 0 and quiet.py.adaptation.n_refresh > 0
    assert not full.py.adaptation.quiet(0.003) and quiet.py.adaptation.quiet(0.02)
    assert len(full.py.switch_times) > 0 and len(faults.py.switch_times) > 0
    assert faults.py.n_faults > 0
    for lock in (full, quiet, faults):
        _assert_equal(lock)


@needs_cc
@pytest.mark.parametrize("name", ["payload80", "thrust_loss40", "gust", "spike"])
@pytest.mark.parametrize("sigma_y", [0.003, 0.02])
def test_c_admc_against_the_all_python_admc(name: str, sigma_y: float) -> None:
    """Against ``admc_loop()`` (the DMC in Python too): the adaptation's columns bitwise, the
    thrust within the DMC's rounding (module docstring)."""
    lock = _fly(name, sigma_y, sigma_y, reference="python")
    _assert_equal(lock, thrust_tol=1e-9)
    for key in (*_FLOATS, "mass_estimate", "feed_forward", "rate"):
        assert lock.worst.get(key, 0.0) == 0.0, key


@needs_cc
@settings(max_examples=60, deadline=None)
@given(
    mass=st.floats(0.05, 50.0),
    sigma_y=st.sampled_from([0.001, 0.0025, 0.005, 0.01, 0.02, 0.04, 0.32]),
    full=st.booleans(),
)
def test_the_c_refresh_design_is_the_python_filter_bitwise(
    c_admc: Any, mass: float, sigma_y: float, full: bool
) -> None:
    """``admc_adapt_design`` (the refresh the C step designs itself) against
    ``kalman_data(VerticalKalman.redesigned(...))`` of the filter the C ADMC was built from:
    every number of the design equal, for any mass and noise level."""
    from admc.sim.c_cascade import kalman_data

    rate = 0.3 if full else 0.05
    c, template = c_admc
    got = c._c.design(mass, sigma_y, rate)
    expected = kalman_data(template.redesigned(mass=mass, sigma_y=sigma_y, force_rate=rate))
    assert got is not None
    want = expected.values[:24].copy()
    want[22] = 0.0  # the smoothing factor: a design keeps the filter's
    assert got.tolist() == want.tolist()


@needs_cc
@pytest.mark.parametrize(
    ("mass", "sigma_y", "rate"),
    [
        (2e6, 0.02, 0.05),
        (-1.0, 0.02, 0.05),
        (math.nan, 0.02, 0.05),
        (0.5, 2e3, 0.05),
        (0.5, 0.0, 0.05),
        (0.5, 0.02, 2e6),
        (0.5, 0.02, math.inf),
    ],
)
def test_the_c_refresh_design_refuses_what_python_refuses(
    c_admc: Any, mass: float, sigma_y: float, rate: float
) -> None:
    """Where ``redesigned`` raises (a ValueError: the mass, the noise or the rate out of the
    filter's range), the C design refuses (counted by the step as a rejected refresh, the last
    model kept)."""
    c, template = c_admc
    with pytest.raises(ValueError):
        template.redesigned(mass=mass, sigma_y=sigma_y, force_rate=rate)
    assert c._c.design(mass, sigma_y, rate) is None


@pytest.fixture(scope="module")
def c_admc() -> tuple[Any, VerticalKalman]:
    """A compiled default ADMC and the Python filter it was built from."""
    from admc.sim.c_cascade import compile_cascade

    loop = admc_loop(sigma_y=0.02)
    c = compile_cascade(loop)
    if c is None:  # the build failed and said why (a warning line)
        pytest.skip("the C library did not build on this machine")
    return c, loop.estimator


@needs_cc
def test_many_switches_are_collected_through_the_request() -> None:
    """A hair-trigger supervisor (false alarms on every few samples of a 3 mm sensor) makes
    far more switches than the C buffer holds: they reach Python through ``request``."""
    from admc.codegen.binding import ADAPT_SWITCHES

    lock = _fly("hover", 0.003, 0.003, supervisor=HAIR_TRIGGER)
    assert len(lock.py.switch_times) > 4 * ADAPT_SWITCHES
    _assert_equal(lock)
    assert int(lock.c._fields["n_switches_lost"].value) == 0
    text = (C_DIR / "admc_adapt.h").read_text()
    assert f"#define ADMC_SWITCHES {ADAPT_SWITCHES}\n" in text


@needs_cc
@pytest.mark.parametrize(
    "options",
    [
        {"adapt": False},
        {"feed_forward": False},
        {"estimate_mass": False},
        {"quiet_sigma": None},
        {"tolerance": 0.1, "quiet_tolerance": 0.2},
        ROBUST_ADMC,  # the PID on the raw sensor, the LTR filter, always quiet
    ],
    ids=lambda o: "robust" if o is ROBUST_ADMC else ",".join(o),
)
def test_the_adaptation_options_are_equal(options: dict[str, Any]) -> None:
    for sigma_y in (0.003, 0.02):
        _assert_equal(_fly("payload80", sigma_y, sigma_y, **options))
        if options is ROBUST_ADMC:  # its raw-sensor PID meets the faults
            _assert_equal(_fly("spike", sigma_y, sigma_y, **options))


@needs_cc
def test_the_c_step_alone_refreshes_as_python_does() -> None:
    """No Python between samples (the raw C call; ``request`` never served, only cleared): the
    C ADMC designs its refreshed filters itself, on the samples the Python ADMC does, to the
    same model masses bitwise (the trace's ``effective_mass`` column, written by the Python
    ADMC that flew the plant)."""
    from admc.sim.c_cascade import compile_cascade

    c = compile_cascade(admc_loop(sigma_y=0.003))
    assert c is not None
    raw = c._c.step  # the C call without CADMC.step's service
    tr = simulate(Quadrotor(), admc_loop(sigma_y=0.003), SCENARIOS["payload80"], seed=5)
    masses = []
    for k in range(len(tr)):
        raw(float(tr.measured[k]), float(tr.setpoint[k]))
        c._request.value = 0
        c.record_applied(float(tr.thrust[k]))
        masses.append(c.model_mass)
    expected = tr.to_pandas()["effective_mass"].to_numpy()
    assert c.n_refresh > 3 and c.n_services == 0
    assert np.array_equal(np.array(masses), expected)


@needs_cc
@pytest.mark.parametrize("name", ["payload80", "thrust_loss40", "dropout"])
@pytest.mark.parametrize("sigma_y", [0.003, 0.02])
def test_simulate_with_engine_c_flies_the_python_admc_trace(name: str, sigma_y: float) -> None:
    """Closed loop, each flying its own plant: ``simulate(admc_loop(), engine="c")`` against
    ``admc_loop(engine="c")`` (the same C DMC, the rest Python) to 1e-12 (bitwise, measured),
    and against the all-Python ADMC to 1e-8: the DMC's rounding (module docstring), grown
    through the plant and the PID's gain (measured 2.7e-9 N on ``payload80`` at 2 cm)."""
    scenario = SCENARIOS[name].with_(noise_std=sigma_y)
    a = simulate(Quadrotor(), admc_loop(sigma_y=sigma_y, engine="c"), scenario, seed=2)
    b = simulate(Quadrotor(), admc_loop(sigma_y=sigma_y), scenario, seed=2, engine="c")
    p = simulate(Quadrotor(), admc_loop(sigma_y=sigma_y), scenario, seed=2)
    for ref, tol in ((a, TOL), (p, 1e-8)):
        np.testing.assert_allclose(b.thrust, ref.thrust, rtol=0, atol=tol)
        np.testing.assert_allclose(b.altitude, ref.altitude, rtol=0, atol=tol)
        np.testing.assert_allclose(b.command, ref.command, rtol=0, atol=tol)
        assert b.status == ref.status and b.controller == ref.controller
        assert list(b.extra) == list(ref.extra)
        for key in ref.extra:
            if ref.extra[key].dtype.kind == "f":
                np.testing.assert_allclose(b.extra[key], ref.extra[key], rtol=0, atol=tol)
            else:
                assert (b.extra[key] == ref.extra[key]).all(), key


def test_what_has_no_c_path_is_still_refused_naming_it() -> None:
    from admc.sim.c_cascade import compile_cascade

    class Other:
        def swap(self, est: Any) -> Any:
            return est

        def update(self, est: Any, pid: Any) -> None:
            pass

    loop = dmc_loop(sigma_y=0.02)
    loop.adaptation = Other()
    with pytest.raises(ExportError, match=r"^adaptation: Other has no C path"):
        compile_cascade(loop)
    for variant, part in (("force", "outer"), ("rls", "outer"), ("paper", "outer")):
        with pytest.raises(ExportError, match=rf"^{part}: "):
            compile_cascade(admc_loop(variant=variant))
    bare = admc_loop()
    bare.estimator = None
    with pytest.raises(ExportError, match=r"^estimator: "):
        compile_cascade(bare)
    other_inner = admc_loop(scale_filter=True)  # the adaptation reads the PID's T_f
    other_inner.inner = Other()
    with pytest.raises(ExportError, match=r"^inner: Other has no C path"):
        compile_cascade(other_inner)
    from admc.sim.export import export

    with pytest.raises(ExportError, match=r"^adaptation: Other has no C path"):
        export(loop, "/nonexistent/never-written")


@needs_cc
def test_the_admc_bench_measures_what_it_says() -> None:
    """``admc bench codegen``'s ADMC part on short runs: one timing per sample, the samples
    that designed a refresh timed, a row per engine."""
    from admc.apps.bench import codegen_admc as bench

    row = bench.admc_step_timing("c", 400, "payload80", 0.003)
    assert row.steps == 400 and 0.0 < row.median_us <= row.p99_us <= row.max_us
    assert row.refreshes > 0 and 0.0 < row.design_max_us <= row.max_us
    py = bench.admc_step_timing("python", 400, "payload80", 0.003)
    assert py.refreshes == row.refreshes and py.services == 0
    assert 0.0 < py.design_max_us <= py.max_us
    for engine in ("c", "python"):
        d = bench.design_timing(engine, 1e-4, 5)
        assert d.calls == 5 and 0.0 < d.median_us <= d.p99_us <= d.max_us
        assert bench.design_row(d).startswith(f"| {engine} | 0.0001 | 5 |")
    rates = bench.admc_simulate_rates(("payload80",), (0.003,), repeats=1, t_end=2.0)
    assert [r.engine for r in rates] == ["python", "c (DMC)", "c"]
    assert all(r.steps == 80 and r.median > 0 for r in rates)
    assert "| c | payload80 | 0.3 cm | 400 |" in bench.admc_step_row(row)


@needs_cc
def test_the_ctypes_path_without_cffi_serves_the_same(monkeypatch) -> None:
    """cffi is only faster: with it hidden the served step reads ``request`` through ctypes
    (the switches collected, the refreshes designed in C)."""
    from admc.codegen import call_path

    monkeypatch.setattr(call_path, "cffi_functions", lambda path: None)
    monkeypatch.setattr(call_path, "_pyfast", lambda: None)  # nor the CPython extension
    lock = _fly("payload80", 0.003, 0.003)
    assert lock.c.n_refresh > 0
    _assert_equal(lock)
    lock = _fly("hover", 0.003, 0.003, supervisor=HAIR_TRIGGER)  # many switches to collect
    assert lock.c.n_services > 0
    _assert_equal(lock)


@needs_cc
@pytest.mark.parametrize("name", ["payload80", "spike"])
def test_the_adaptation_on_the_pid_alone_is_equal(name: str) -> None:
    """A cascade without an outer controller (PID + filter) with the adaptation: the C step
    without a DMC serves its requests too."""
    from admc.adaptive.physical import PhysicalAdaptation
    from admc.sim.c_cascade import CADMC, compile_cascade
    from admc.sim.loops import pid_loop

    def make() -> Any:
        loop = pid_loop(sigma_y=0.003)
        loop.adaptation = PhysicalAdaptation(None, 0.025)
        return loop

    c = compile_cascade(make())
    assert isinstance(c, CADMC) and c.dmc is None
    lock = ADMCLockstep(make(), c)
    simulate(Quadrotor(), lock, SCENARIOS[name].with_(noise_std=0.003), seed=5)
    _assert_equal(lock)
    if name == "payload80":
        assert lock.py.adaptation.n_refresh > 0


@needs_cc
@pytest.mark.parametrize(
    ("name", "noise_std", "sigma_y"),
    [("payload80", 0.0, 0.02), ("hover", 0.02, 0.005), ("nan_burst", 0.02, 0.005)],
)
def test_the_measured_noise_redesigns_as_python_does(
    name: str, noise_std: float, sigma_y: float
) -> None:
    """noise="measured" (the default): a noise-free sensor declared at 2 cm, a 2 cm one
    declared at 5 mm, and the same through a NaN burst (the rejected samples' skips) re-design
    the filter; the C ADMC re-designs on the same samples to the same levels (the Python
    reference's count is > 0, so the path is exercised)."""
    lock = _fly(name, noise_std, sigma_y, seed=9)
    assert lock.py.adaptation.n_redesign > 0
    _assert_equal(lock)
    assert lock.c.design_sigma == lock.py.adaptation.design_sigma


@needs_cc
@pytest.mark.parametrize(
    ("name", "noise_std", "sigma_y"),
    [
        ("payload80", 0.0, 0.005),
        ("payload80", 0.02, 0.02),
        ("gust", 0.003, 0.003),
        ("nan_burst", 0.02, 0.005),
    ],
)
def test_the_whole_run_in_c_flies_the_per_sample_admc_trace(
    name: str, noise_std: float, sigma_y: float
) -> None:
    """``simulate(admc_loop(), engine="c")`` flies the whole run in ``admc_run``, pausing for
    ``CADMC.service`` at each refresh and re-design; the per-sample C loop
    (``c_run.per_sample_only``) is the reference: every column, status and extra column
    (the mode and the effective mass included, their dtypes too) bitwise."""
    from admc.sim import c_run

    scenario = SCENARIOS[name].with_(noise_std=noise_std)
    whole_ctl = admc_loop(sigma_y=sigma_y)
    whole = simulate(Quadrotor(), whole_ctl, scenario, seed=9, engine="c")
    with c_run.per_sample_only():
        each = simulate(Quadrotor(), admc_loop(sigma_y=sigma_y), scenario, seed=9, engine="c")
    python = admc_loop(sigma_y=sigma_y)
    simulate(Quadrotor(), python, scenario, seed=9)
    assert python.adaptation.n_refresh + python.adaptation.n_redesign > 0  # the pauses happen
    for key in ("thrust", "thrust_cmd", "altitude", "measured", "command"):
        np.testing.assert_array_equal(getattr(whole, key), getattr(each, key), err_msg=key)
    assert whole.status == each.status
    assert list(whole.extra) == list(each.extra)
    for key, ref in each.extra.items():
        assert whole.extra[key].dtype == ref.dtype, key
        np.testing.assert_array_equal(whole.extra[key], ref, err_msg=key)
