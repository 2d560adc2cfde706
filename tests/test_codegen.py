"""The DMC step in C (admc.codegen, ``DMC(engine="c")``) against the Python step.

The reference is the Python step (admc/dmc/controller.py): both controllers, built from the
same arguments, are fed the same measurements, set-points and applied thrusts in lockstep
while the Python one flies the plant, and the inputs they return must agree to 1e-12 (scaled
by the size of the data: a 1e6 m spike makes numbers of 1e6, whose rounding is 1e-10), with
the same status, fallback and counters, on every shipped scenario.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from admc.apps.bench.codegen_checks import TwinInputs
from admc.codegen.build import compiler
from admc.codegen.exceptions import ExportError
from admc.dmc.controller import DMC
from admc.dmc.problem import Constraints, OutputConstraint
from admc.exceptions import ProblemError
from admc.models.quadrotor import Quadrotor
from admc.sim.loops import dmc_loop
from admc.sim.scenarios import SCENARIOS
from admc.sim.simulate import simulate

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")
TOL = 1e-12
BOX = Constraints(u_min=0, u_max=1, du_min=-0.1, du_max=0.1)


def _status(x: Any) -> str:
    return str(getattr(x, "value", x))


class Lockstep(TwinInputs):
    """The Python DMC flies; the C DMC gets the same inputs; every answer is compared."""

    def __init__(self, py: DMC, c: DMC) -> None:
        self.py, self.c, self.p = py, c, py.p
        self.worst = 0.0  # |u_py - u_c| / max(1, |data|)
        self.mismatch: list[tuple[int, str, str]] = []
        self.scale = 1.0

    def step(self, y: float, setpoint: Any) -> float:
        if math.isfinite(y):
            self.scale = max(self.scale, abs(y))
        a = self.py.step(y, setpoint)
        b = self.c.step(y, setpoint)
        self.worst = max(self.worst, abs(a - b) / self.scale)
        sa = (_status(self.py.last_status), self.py.last_fallback, self.py.last_fast_path)
        sb = (_status(self.c.last_status), self.c.last_fallback, self.c.last_fast_path)
        if sa != sb:
            self.mismatch.append((self.py.n_steps, str(sa), str(sb)))
        return a

    def counters(self, dmc: DMC) -> tuple[int, ...]:
        return (dmc.n_steps, dmc.n_solves, dmc.n_fast_path, dmc.n_fallbacks, dmc.n_invalid)


@needs_cc
@pytest.mark.parametrize("sigma_y", [None, 0.02], ids=["DMC0", "DMC+filter"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_c_step_equals_python_step_on_every_shipped_case(name: str, sigma_y: float | None) -> None:
    casc = dmc_loop(sigma_y=sigma_y)
    twin = dmc_loop(sigma_y=sigma_y, engine="c").outer
    assert twin.engine == "c"
    lock = Lockstep(casc.outer, twin)
    casc.outer = lock
    simulate(Quadrotor(), casc, SCENARIOS[name], seed=7)
    assert lock.worst <= TOL, name
    assert lock.mismatch == []
    assert lock.counters(lock.py) == lock.counters(lock.c)
    np.testing.assert_allclose(
        lock.c.free_response, lock.py.free_response, rtol=0, atol=1e-12 * lock.scale * 1e3
    )
    used, failed = twin.arena
    assert failed == 0 and used > 0


@needs_cc
def test_the_fallbacks_and_invalid_inputs_are_exercised_and_equal() -> None:
    """The shipped cases above reach every path; this checks that they do (so that the
    equality covers the fallbacks), on the cases that reach them."""
    seen: dict[str, int] = {}
    for name in ("payload80", "spike", "dropout", "nan_burst"):
        casc = dmc_loop()
        lock = Lockstep(casc.outer, dmc_loop(engine="c").outer)
        casc.outer = lock
        simulate(Quadrotor(), casc, SCENARIOS[name], seed=3)
        assert lock.worst <= TOL and lock.mismatch == []
        assert lock.counters(lock.py) == lock.counters(lock.c)
        seen["fallbacks"] = seen.get("fallbacks", 0) + lock.c.n_fallbacks
        seen["invalid"] = seen.get("invalid", 0) + lock.c.n_invalid
        seen["solves"] = seen.get("solves", 0) + lock.c.n_solves
    assert all(v > 0 for v in seen.values()), seen


def _small_dmc(engine: str, gain: float, pole: float, r: float, alpha: float, **kw: Any) -> DMC:
    s = gain * (1.0 - pole ** np.arange(1, 31))
    return DMC(s, 6, 3, r, alpha=alpha, solver="daqp", u0=0.5, engine=engine, **kw)


_inputs = st.lists(
    st.tuples(
        st.one_of(
            st.floats(-5, 5),
            st.sampled_from([math.nan, math.inf, 1e150, 1e6]),
        ),
        st.one_of(st.floats(-5, 5), st.lists(st.floats(-5, 5), min_size=6, max_size=6)),
        st.floats(-3, 3),
    ),
    min_size=1,
    max_size=60,
)


@needs_cc
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    gain=st.floats(0.2, 3.0),
    pole=st.floats(0.0, 0.95),
    r=st.floats(1e-3, 10.0),
    alpha=st.floats(0.0, 0.95),
    du=st.floats(0.01, 2.0),
    u_span=st.floats(0.05, 3.0),
    with_output=st.booleans(),
    inputs=_inputs,
)
def test_c_step_equals_python_step_on_random_problems(
    gain: float,
    pole: float,
    r: float,
    alpha: float,
    du: float,
    u_span: float,
    with_output: bool,
    inputs: list[tuple[float, Any, float]],
) -> None:
    """Random models, weights, bounds (tight ones make the QP infeasible and reach the
    fallbacks) and inputs (NaN, inf, huge, vector set-points)."""
    cons = Constraints(u_min=0.5 - u_span, u_max=0.5 + u_span, du_min=-du, du_max=du)
    kw: dict[str, Any] = {"constraints": cons}
    if with_output:
        g = 0.8 * (1.0 - 0.7 ** np.arange(1, 12))
        kw["output_constraint"] = OutputConstraint(
            g, lower=-0.3, upper=0.6, rate_lower=-0.2, rate_upper=0.2, horizon=4
        )
        kw["z0"] = 0.1
    py = _small_dmc("python", gain, pole, r, alpha, **kw)
    c = _small_dmc("c", gain, pole, r, alpha, **kw)
    assert c.engine == "c"
    lock = Lockstep(py, c)
    for y, sp, z in inputs:
        lock.step(y, sp)
        if with_output:
            lock.record_output(z)
        py.record_applied(py.u_prev + 0.01 * z)
        c.record_applied(c.u_prev + 0.01 * z)
    assert lock.worst <= TOL
    assert lock.mismatch == []
    assert lock.counters(py) == lock.counters(c)
    np.testing.assert_allclose(c.plan, py.plan, rtol=0, atol=1e-9 * lock.scale)


@needs_cc
def test_a_swapped_model_and_known_inputs_are_equal() -> None:
    """set_step_response (the adaptation's refresh), feed_forward and add_known_input."""
    sd = 0.3 * (1.0 - 0.8 ** np.arange(1, 31))
    box = Constraints(u_min=-1, u_max=2, du_min=-0.3, du_max=0.3)
    py, c = (
        _small_dmc(e, 1.0, 0.8, 0.1, 0.5, disturbance_response=sd, constraints=box)
        for e in ("python", "c")
    )
    lock = Lockstep(py, c)
    rng = np.random.default_rng(5)
    for k in range(300):
        if k == 100:
            new = 1.4 * (1.0 - 0.7 ** np.arange(1, 31))
            py.set_step_response(new)
            c.set_step_response(new)
        d = 0.5 * math.sin(k / 20)
        py.feed_forward(d)
        c.feed_forward(d)
        lock.step(float(rng.normal()), 1.0 if k < 150 else 0.2)
        if k % 17 == 0:
            py.add_known_input(0.05)
            c.add_known_input(0.05)
    assert lock.worst <= TOL and lock.mismatch == []
    assert c.n_solves > 0 and lock.counters(py) == lock.counters(c)
    np.testing.assert_allclose(c.free_response, py.free_response, rtol=0, atol=1e-10)


@needs_cc
def test_daqp_allocates_nothing_after_set_up() -> None:
    casc = dmc_loop(engine="c")
    used = casc.outer.arena
    simulate(Quadrotor(), casc, SCENARIOS["payload80"], seed=1)
    assert casc.outer.arena == used  # every solve ran in the memory of the set-up
    assert casc.outer.n_solves > 0


def test_without_a_compiler_the_python_step_runs_and_says_so(monkeypatch, tmp_path) -> None:
    from admc.dmc import c_engine

    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(c_engine, "_warned", set())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        c = _small_dmc("c", 1.0, 0.5, 0.1, 0.3)
        c2 = _small_dmc("c", 1.0, 0.5, 0.1, 0.3)
    lines = [str(w.message) for w in caught]
    assert len(lines) == 1 and "no C compiler" in lines[0] and "Python step" in lines[0]
    assert type(c) is DMC and type(c2) is DMC and c.engine == "python"
    py = _small_dmc("python", 1.0, 0.5, 0.1, 0.3)
    for k in range(50):
        assert c.step(0.01 * k, 1.0) == py.step(0.01 * k, 1.0)


@pytest.mark.parametrize("solver", ["osqp", "closed-form", "closed-form-clipped"])
def test_a_backend_with_no_c_path_is_refused_naming_the_solver(solver: str) -> None:
    with pytest.raises(ExportError, match=r"^solver: "):
        DMC(np.linspace(0.1, 1, 30), 6, 3, 0.1, solver=solver, engine="c", constraints=BOX)


def test_sizes_above_the_limits_and_bad_engines_are_refused() -> None:
    from admc.dmc.c_engine import MAX_C

    with pytest.raises(ExportError, match=r"^c: "):
        DMC(
            np.linspace(0.01, 1, 200),
            MAX_C + 1,
            MAX_C + 1,
            0.1,
            solver="daqp",
            engine="c",
            constraints=BOX,
        )
    with pytest.raises(ProblemError, match=r"^engine: "):
        DMC(np.linspace(0.1, 1, 30), 6, 3, 0.1, engine="fortran")
    assert issubclass(ExportError, ProblemError) and issubclass(ExportError, ValueError)

    class Sub(DMC):  # a subclass has no C engine: refused, not silently the Python step
        pass

    with pytest.raises(ProblemError, match=r"^engine: "):
        Sub(np.linspace(0.1, 1, 30), 6, 3, 0.1, engine="c")


# -- the whole cascade in C (estimator + DMC + PID): admc.sim.c_cascade ---------------------------


class CascadeLockstep:
    """The Python cascade flies; the C cascade gets the same measurements and thrusts."""

    def __init__(self, py: Any, c: Any) -> None:
        self.py, self.c = py, c
        self.p = getattr(py, "p", None)
        self.worst = 0.0
        self.scale = 1.0
        self.mismatch: list[tuple[str, str]] = []

    def step(self, y: float, setpoint: Any) -> float:
        if math.isfinite(y):
            self.scale = max(self.scale, abs(y))
        a = self.py.step(y, setpoint)
        b = self.c.step(y, setpoint)
        self.worst = max(self.worst, abs(a - b) / self.scale)
        if hasattr(self.py, "last_command"):
            cmd_a, cmd_b = self.py.last_command, self.c.last_command
            if not (math.isnan(cmd_a) and math.isnan(cmd_b)):
                self.worst = max(self.worst, abs(cmd_a - cmd_b) / self.scale)
            sa, sb = str(self.py.last_status), str(self.c.last_status)
            fa = self.py.trace_fields() if self.py.estimator is not None else {}
            fb = self.c.trace_fields() if self.c.trace_fields is not None else {}
            if sa != sb or fa.get("sensor_fault") != fb.get("sensor_fault"):
                self.mismatch.append((sa, sb))
        return a

    def record_applied(self, thrust: float) -> None:
        self.py.record_applied(thrust)
        self.c.record_applied(thrust)


@needs_cc
@pytest.mark.parametrize("sigma_y", [None, 0.02], ids=["DMC0", "DMC+filter"])
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_c_cascade_equals_python_cascade_on_every_shipped_case(
    name: str, sigma_y: float | None
) -> None:
    from admc.sim.c_cascade import compile_cascade

    c = compile_cascade(dmc_loop(sigma_y=sigma_y))
    assert c is not None
    lock = CascadeLockstep(dmc_loop(sigma_y=sigma_y), c)
    simulate(Quadrotor(), lock, SCENARIOS[name], seed=11)
    assert lock.worst <= TOL, name
    assert lock.mismatch == []


@needs_cc
@pytest.mark.parametrize("name", ["spike", "stuck", "nan_burst", "dropout", "payload80"])
def test_c_cascade_with_the_pid_on_the_raw_sensor_equals_python(name: str) -> None:
    """The robust preset (filter_pid=False): a rejected sample reaches the PID as the
    filter's prediction in C as in Python (the fault cases exercise the switch)."""
    from admc import ROBUST_TUNING
    from admc.sim.c_cascade import compile_cascade

    make = lambda: dmc_loop(sigma_y=0.02, **ROBUST_TUNING)  # noqa: E731
    c = compile_cascade(make())
    assert c is not None
    lock = CascadeLockstep(make(), c)
    simulate(Quadrotor(), lock, SCENARIOS[name].with_(noise_std=0.02), seed=11)
    assert lock.worst <= TOL, name
    assert lock.mismatch == []


@needs_cc
@pytest.mark.parametrize("name", ["step", "sensor", "pid", "pid+filter"])
def test_simulate_with_engine_c_gives_the_python_trace(name: str) -> None:
    """Closed loop, each engine flying its own plant: the traces agree to rounding (the
    1e-13 differences of one sample propagate through the plant, stay that small)."""
    from admc.sim.loops import pid_loop

    scenario = SCENARIOS["dropout" if name == "sensor" else "payload80"]
    makers = {"pid": lambda: pid_loop(), "pid+filter": lambda: pid_loop(sigma_y=0.02)}
    make = makers.get(name, lambda: dmc_loop(sigma_y=0.02))
    a = simulate(Quadrotor(), make(), scenario, seed=2)
    b = simulate(Quadrotor(), make(), scenario, seed=2, engine="c")
    np.testing.assert_allclose(b.thrust, a.thrust, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.altitude, a.altitude, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.command, a.command, rtol=0, atol=1e-9)
    assert a.status == b.status and a.controller == b.controller
    assert set(a.extra) == set(b.extra)
    for key in a.extra:
        if a.extra[key].dtype.kind == "f":
            np.testing.assert_allclose(b.extra[key], a.extra[key], rtol=0, atol=1e-8)
        else:
            assert (a.extra[key] == b.extra[key]).all()


def test_what_has_no_c_path_is_refused_before_the_run() -> None:
    from admc.sim.loops import admc_loop

    # the default ADMC has a C path (tests/test_codegen_admc.py); the other variants have not
    with pytest.raises(ExportError, match=r"^outer: ForceAdaptiveDMC has no C path"):
        simulate(Quadrotor(), admc_loop(variant="force"), SCENARIOS["step"], engine="c")
    with pytest.raises(ExportError, match=r"^solver: "):
        simulate(Quadrotor(), dmc_loop(solver="osqp"), SCENARIOS["step"], engine="c")
    with pytest.raises(ProblemError, match=r"^engine: "):
        simulate(Quadrotor(), dmc_loop(), SCENARIOS["step"], engine="fortran")  # type: ignore[arg-type]


@needs_cc
def test_the_codegen_bench_measures_what_it_says() -> None:
    """``admc bench codegen``'s parts on short runs: one timing per step, and the QP engines
    agree (OSQP polished, a second solver, against DAQP, the C step's engine)."""
    from admc.apps.bench import codegen as bench

    row = bench.step_timing("c", 300)
    assert row.steps == 300 and 0.0 < row.median_us <= row.p99_us <= row.max_us
    assert 0.0 <= row.qp_share <= 1.0
    floor = bench.floor_timing(50)
    assert floor.steps == 50 and 0.0 < floor.median_us <= floor.p99_us <= floor.max_us
    assert bench.step_row(floor).startswith("| floor | fixed C work, ordinary | 50 |")
    assert bench.step_row(floor).endswith("| – |")  # no QP share
    from admc.apps.bench.codegen_checks import qp_engines

    engines = qp_engines(300)
    assert engines[0].qps > 0 and engines[0].max_error == 0.0
    assert engines[-1].max_error < 1e-6  # OSQP eps 1e-6 + polishing finds DAQP's optimum


@needs_cc
@pytest.mark.parametrize("name", ["payload80", "noise"])
def test_the_admc_with_its_dmc_in_c_flies_the_python_trace(name: str) -> None:
    """``admc_loop(engine="c")``: the adaptation and the filter in Python, the DMC in C."""
    from admc.dmc.c_engine import CDMC
    from admc.sim.loops import admc_loop

    a = simulate(Quadrotor(), admc_loop(), SCENARIOS[name], seed=4)
    loop = admc_loop(engine="c")
    assert type(loop.outer) is CDMC
    b = simulate(Quadrotor(), loop, SCENARIOS[name], seed=4)
    np.testing.assert_allclose(b.thrust, a.thrust, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.command, a.command, rtol=0, atol=1e-9)
    assert a.status == b.status


@needs_cc
def test_the_ctypes_path_without_cffi_gives_the_same_inputs(monkeypatch) -> None:
    """cffi is only faster: with it hidden the binding calls the same C through ctypes."""
    from admc.codegen import call_path

    monkeypatch.setattr(call_path, "cffi_functions", lambda path: None)
    monkeypatch.setattr(call_path, "_pyfast", lambda: None)  # nor the CPython extension
    box = Constraints(u_min=0, u_max=1, du_min=-0.1, du_max=0.1)
    c = _small_dmc("c", 1.0, 0.6, 0.05, 0.5, constraints=box)
    py = _small_dmc("python", 1.0, 0.6, 0.05, 0.5, constraints=box)
    lock = Lockstep(py, c)
    for k in range(200):
        lock.step(0.3 * math.sin(k / 7), [0.8] * 6 if k % 2 else 0.8)
    assert lock.worst <= TOL and lock.mismatch == [] and c.n_solves > 0


@pytest.mark.parametrize("name", ["step", "ramp", "sinusoid", "hover"])
@pytest.mark.parametrize("dt", [0.025, 1e-3, 0.0137])
def test_simulate_preview_blocks_are_bitwise_the_per_sample_arrays(name: str, dt: float) -> None:
    """The block-wise preview (for speed) against the expression it replaced, sample by sample."""
    from admc.sim.simulate import _preview

    scenario = SCENARIOS[name]
    n = min(round(scenario.t_end / dt), 3000)
    t = np.arange(n) * dt
    block = _preview(scenario, t[5:n], dt, 20)
    times = t.tolist()
    for k in range(5, n, 7):
        old = np.array([scenario.setpoint(times[k] + i * dt) for i in range(1, 21)])
        assert np.array_equal(block[k - 5], old)


@needs_cc
def test_a_dmc_study_with_engine_c_gives_the_python_rows(tmp_path, monkeypatch) -> None:
    """``fixed.engine = "c"`` flies each run's whole cascade in C (compiled once a run, in
    this process with one worker): the metrics equal the Python runs' to rounding (a
    different setting, so a different key)."""
    import admc.sim.c_cascade as cc
    from admc.apps.study.runner import run_study
    from admc.apps.study.spec import Study

    compiled = []
    real = cc.compile_cascade

    def counting(controller):
        out = real(controller)
        compiled.append(out is not None)
        return out

    monkeypatch.setattr(cc, "compile_cascade", counting)

    def study(engine: str) -> Study:
        return Study(
            name=f"e_{engine}",
            controller="dmc",
            scenarios=("disturbance", "noise"),
            grid={"r": (0.01, 1.0)},
            fixed={"solver": "daqp", "engine": engine, "sigma_y": 0.02},
            t_end=6.0,
        )

    py = run_study(study("python"), tmp_path / "py.csv", workers=1).sort_values(["r", "scenario"])
    assert compiled == []  # the Python engine compiles nothing
    c = run_study(study("c"), tmp_path / "c.csv", workers=1).sort_values(["r", "scenario"])
    assert compiled == [True] * 4  # every C run was one compiled cascade
    assert (py.status == "ok").all() and (c.status == "ok").all()
    assert set(py.key).isdisjoint(c.key)
    for col in ("iae", "ise", "peak_deviation", "thrust_tv", "max_abs_altitude"):
        np.testing.assert_allclose(c[col].to_numpy(), py[col].to_numpy(), rtol=1e-9, atol=1e-12)


@needs_cc
def test_an_admc_study_with_engine_c_flies_the_whole_admc_in_c(tmp_path, monkeypatch) -> None:
    """An ``admc`` study (the default physical variant) with ``engine = "c"`` compiles each
    run's whole ADMC (a ``CADMC``: filter, adaptation, DMC, PID in C); its metrics and the
    adaptive columns (mode switches, disturbance share) equal the Python runs' to rounding.
    A ``paper`` variant keeps ``engine`` as its DMC's option (nothing compiled)."""
    import admc.sim.c_cascade as cc
    from admc.apps.study.runner import run_study
    from admc.apps.study.spec import Study

    compiled: list[str] = []
    real = cc.compile_cascade

    def counting(controller):
        out = real(controller)
        compiled.append(type(out).__name__)
        return out

    monkeypatch.setattr(cc, "compile_cascade", counting)

    def study(engine: str, grid: dict | None = None, **fixed: object) -> Study:
        return Study(
            name=f"a_{engine}_{len(fixed)}",
            controller="admc",
            scenarios=("payload80", "disturbance"),
            grid=grid or {"sigma_y": (0.003, 0.02)},
            fixed={"solver": "daqp", "engine": engine, **fixed},
            t_end=8.0,
        )

    py = run_study(study("python"), tmp_path / "py.csv", workers=1)
    assert compiled == []
    c = run_study(study("c"), tmp_path / "c.csv", workers=1)
    assert compiled and set(compiled) == {"CADMC"}
    keys = ["sigma_y", "scenario"]
    py, c = py.sort_values(keys), c.sort_values(keys)
    assert (py.status == "ok").all() and (c.status == "ok").all()
    cols = ("iae", "peak_deviation", "thrust_tv", "mode_switches", "disturbance_share")
    for col in cols:
        np.testing.assert_allclose(c[col].to_numpy(), py[col].to_numpy(), rtol=1e-8, atol=1e-10)
    compiled.clear()
    paper_study = study("c", grid={"r": (0.01, 0.1)}, variant="paper")
    paper = run_study(paper_study, tmp_path / "p.csv", workers=1)
    assert compiled == [] and (paper.status == "ok").all()
