"""The whole run in C (``admc_run``, :mod:`admc.sim.c_run`) against the per-sample loop.

``simulate(engine="c")`` flies the whole closed loop in C when the plant has its generated C.
The references are the per-sample loop of :func:`admc.simulate` calling the same compiled
cascade once per sample (``c_run.prepare`` answering ``None``, the engine as it was before
the whole run existed) — which must give the same trace bitwise — and the Python engine (the
Python controllers), which must give it to rounding. The plant's state after the run, the
chunked run, the pause on ``admc_cascade.request`` and the fallback are checked against runs
computed independently. No verdict depends on timing: ``compute_time`` and ``deadline_miss``
are the clocks' and are only compared by their shape, and the deadline test replays the plant
from the trace's own miss flags.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from admc.codegen.binding import _field_addr
from admc.codegen.build import compiler
from admc.models.quadrotor import Quadrotor
from admc.sim import c_cascade, c_run
from admc.sim.loops import dmc_loop, pid_loop
from admc.sim.scenarios import SCENARIOS
from admc.sim.simulate import simulate
from admc.sim.trace import Trace

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")

#: The trace's columns that the controller and the plant compute (not the clock's).
COLUMNS = (
    "t",
    "altitude",
    "measured",
    "setpoint",
    "command",
    "thrust_cmd",
    "thrust",
    "disturbance",
    "noise",
    "mass",
    "thrust_efficiency",
)
LOOPS: dict[str, Callable[[], Any]] = {
    "PID": lambda: pid_loop(),
    "PID+filter": lambda: pid_loop(sigma_y=0.02),
    "DMC": lambda: dmc_loop(),
    "DMC+filter": lambda: dmc_loop(sigma_y=0.02),
}


def _per_sample(monkeypatch: pytest.MonkeyPatch, *args: Any, **kw: Any) -> tuple[Trace, bool]:
    """``simulate(engine="c")`` through the per-sample loop (no whole run), and whether a
    whole run was asked for (it must have been, for the comparison to mean anything)."""
    asked = []
    real = c_run.prepare

    def refuse(plant: Any, controller: Any) -> None:
        asked.append(real(plant, controller) is not None)
        return None

    with monkeypatch.context() as m:
        m.setattr(c_run, "prepare", refuse)
        tr = simulate(*args, engine="c", **kw)
    return tr, asked == [True]


def _whole(*args: Any, **kw: Any) -> Trace:
    return simulate(*args, engine="c", **kw)


def _scaled(x: np.ndarray, tol: float) -> float:
    """``tol`` times the column's size (at least 1): rounding relative to the data."""
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    finite = np.abs(x[np.isfinite(x)])
    return tol * max(1.0, float(finite.max()) if finite.size else 1.0)


def _same(a: Trace, b: Trace, atol: float = 0.0) -> None:
    """Every column equal (``atol`` 0: bitwise, NaN where NaN; else to ``atol`` times the
    column's size), the status and the extra columns too (their dtypes), the clocks' columns
    of the same shape."""
    for col in COLUMNS:
        x, y = getattr(a, col), getattr(b, col)
        assert x.dtype == y.dtype and x.shape == y.shape, col
        if atol == 0.0:
            assert np.array_equal(x, y, equal_nan=True), col
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=_scaled(x, atol), err_msg=col)
    assert a.status == b.status
    assert a.controller == b.controller and a.name == b.name and a.dt == b.dt
    assert a.compute_time.shape == b.compute_time.shape == a.deadline_miss.shape
    assert a.compute_time.dtype == b.compute_time.dtype == np.float64
    assert (a.compute_time >= 0).all() and (b.compute_time >= 0).all()
    assert list(a.extra) == list(b.extra)
    for key in a.extra:
        x, y = a.extra[key], b.extra[key]
        assert x.dtype == y.dtype and x.shape == y.shape, key
        if x.dtype.kind == "f" and atol > 0.0:
            np.testing.assert_allclose(x, y, rtol=0, atol=_scaled(x, atol), err_msg=key)
        elif x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), key
        else:
            assert (x == y).all(), key
    assert a.info.keys() == b.info.keys()


def _plant_state(p: Quadrotor) -> dict[str, Any]:
    return {
        "state": p.state,
        "last_applied": p.last_applied,
        "rotors": p.last_rotor_speeds,
        "time": p.time,
        "last_disturbance": p.last_disturbance,
        "mass": p.mass,
        "eta": p.thrust_efficiency,
        "w": p._w.copy(),
        "phase": p._phase,
        "torques": p._torques,
    }


def _same_plant(a: Quadrotor, b: Quadrotor, atol: float = 0.0) -> None:
    sa, sb = _plant_state(a), _plant_state(b)
    for key in sa:
        if atol == 0.0 or key in ("phase", "torques", "time", "mass", "eta"):
            assert np.array_equal(sa[key], sb[key]), key
        else:
            np.testing.assert_allclose(
                sa[key], sb[key], rtol=0, atol=_scaled(sa[key], atol), err_msg=key
            )
    assert a._x is a._xs[a._phase]


@pytest.mark.parametrize("loop", list(LOOPS))
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_whole_run_is_the_per_sample_trace_bitwise(
    monkeypatch: pytest.MonkeyPatch, name: str, loop: str
) -> None:
    """Every shipped scenario (noise, gust, payloads, thrust losses, sensor faults), every
    loop, with the preview (the DMC's default): the same trace and plant, bit for bit."""
    scenario = SCENARIOS[name]
    if scenario.noise_std == 0.0 and name in ("step", "payload80", "dropout"):
        scenario = scenario.with_(noise_std=0.02)  # the noise stream through faults too
    pa, pb = Quadrotor(), Quadrotor()
    a, asked = _per_sample(monkeypatch, pa, LOOPS[loop](), scenario, seed=3)
    assert asked
    b = _whole(pb, LOOPS[loop](), scenario, seed=3)
    _same(a, b)
    _same_plant(pa, pb)


#: |C - Python| relative to each column's size (the largest measured: 4.5e-12 N on thrust_cmd
#: of the DMC on "noise", 6e-13 of its 7.2 N; the per-sample C engine has the same, the two C
#: runs being bitwise equal: the 1e-13 differences of a QP answer, through the PID's gains).
PY_TOL = 1e-12


@pytest.mark.parametrize("loop", list(LOOPS))
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_the_whole_run_is_the_python_engine_trace_to_rounding(name: str, loop: str) -> None:
    """Against the Python controllers on the Python loop: every column to 1e-12, the status
    strings and the fault codes equal."""
    scenario = SCENARIOS[name]
    pa, pb = Quadrotor(), Quadrotor()
    a = simulate(pa, LOOPS[loop](), scenario, seed=5)
    b = _whole(pb, LOOPS[loop](), scenario, seed=5)
    # and to the data's size: a 1e6 m spike makes numbers of 1e6 in the DMC (2.5e-8 m on the
    # command of "spike", 2.5e-14 of the spike), as in tests/test_codegen.py
    tol = _scaled(a.measured, PY_TOL)
    _same(a, b, atol=tol)
    _same_plant(pa, pb, atol=tol)


@pytest.mark.parametrize("preview", [True, False])
def test_seeds_noise_levels_and_the_scalar_setpoint(
    monkeypatch: pytest.MonkeyPatch, preview: bool
) -> None:
    for seed in (None, 0, 11):
        scenario = SCENARIOS["ramp"].with_(noise_std=0.05, gust_std=0.3, t_end=6.0)
        if seed is None:  # an unseeded run: only its shapes can be compared
            b = _whole(Quadrotor(), dmc_loop(sigma_y=0.05), scenario, preview=preview)
            assert len(b) == 240 and np.isfinite(b.thrust).all()
            continue
        a, asked = _per_sample(
            monkeypatch, Quadrotor(), dmc_loop(sigma_y=0.05), scenario, seed=seed, preview=preview
        )
        b = _whole(Quadrotor(), dmc_loop(sigma_y=0.05), scenario, seed=seed, preview=preview)
        assert asked
        _same(a, b)


def test_a_chunked_run_is_the_unchunked_run(monkeypatch: pytest.MonkeyPatch) -> None:
    """At most 7 samples a call (a preview block each): the same trace and plant."""
    scenario = SCENARIOS["stuck"].with_(noise_std=0.02, t_end=9.0)
    pa, pb = Quadrotor(), Quadrotor()
    a = _whole(pa, dmc_loop(sigma_y=0.02), scenario, seed=1)
    calls = []
    real = c_run._admc_run

    def counting(path: str) -> Any:
        fn = real(path)

        def run(*args: Any) -> int:
            calls.append(args[3] - args[2])
            return int(fn(*args))

        return run

    monkeypatch.setattr(c_run, "MAX_SAMPLES_PER_CALL", 7)
    monkeypatch.setattr(c_run, "_admc_run", counting)
    b = _whole(pb, dmc_loop(sigma_y=0.02), scenario, seed=1)
    assert len(calls) == math.ceil(len(b) / 7) and max(calls) == 7
    _same(a, b)
    _same_plant(pa, pb)


class _GainChange:
    """Wraps a compiled cascade for the per-sample loop; after the samples in ``after`` (counted
    from 1) it scales the C PID's kp as the pause hook does: an independent reference."""

    def __init__(self, compiled: Any, after: set[int], factor: float) -> None:
        self._c = compiled
        self._after, self._factor = after, factor
        self._k = 0
        self.p, self.name = compiled.p, compiled.name
        self.step = compiled.step

    def record_applied(self, thrust: float) -> None:
        self._c.record_applied(thrust)
        self._k += 1
        if self._k in self._after:
            _scale_kp(self._c, self._factor)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._c, name)


def _scale_kp(compiled: Any, factor: float) -> None:
    step = compiled._c
    kp = ctypes.c_double.from_address(_field_addr(step.lib, step.addr, "pid"))  # kp is first
    kp.value *= factor


def _request(compiled: Any) -> ctypes.c_int:
    step = compiled._c
    return ctypes.c_int.from_address(_field_addr(step.lib, step.addr, "request"))


def test_a_request_pauses_the_run_and_service_runs_before_the_next_sample(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The request is set before the first sample (as a part would during it): ``admc_run``
    returns after that sample, ``service`` changes the controller, the flag is cleared and the
    run resumes. The reference applies the same change after sample 1 in the per-sample loop."""
    scenario = SCENARIOS["step"].with_(t_end=4.0)
    seen: list[tuple[float, int]] = []
    real = c_cascade.compile_cascade

    def armed(controller: Any) -> Any:
        out = real(controller)
        _request(out).value = 1

        def service() -> None:
            seen.append((plant.time, _request(out).value))
            _scale_kp(out, 1.5)

        out.service = service
        return out

    plant = Quadrotor()
    with monkeypatch.context() as m:
        m.setattr(c_cascade, "compile_cascade", armed)
        b = _whole(plant, dmc_loop(), scenario, seed=1)
    assert seen == [(0.025, 1)]  # once, right after sample 0, with the flag still set
    ref = _GainChange(real(dmc_loop()), {1}, 1.5)
    a = simulate(Quadrotor(), ref, scenario, seed=1)
    _same(a, b)
    plain = _whole(Quadrotor(), dmc_loop(), scenario, seed=1)
    assert not np.array_equal(plain.thrust, b.thrust)  # the change did act


def test_many_pauses_across_chunks_each_serviced_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """A part raising the request at several samples (simulated: the call is cut there and the
    flag set, as admc_run returns when a step sets it), chunks of 64: each pause is serviced
    once, in order, and the trace is the reference's."""
    after = {5, 6, 64, 65, 100, 159}
    scenario = SCENARIOS["disturbance"].with_(t_end=4.0, noise_std=0.02)
    real = c_run._admc_run
    seen: list[int] = []
    holder: dict[str, Any] = {}

    def raising(path: str) -> Any:
        fn = real(path)

        def run(addr: int, io: Any, k0: int, k1: int) -> int:
            stop = min([k for k in after if k0 < k <= k1] or [k1])
            done = int(fn(addr, io, k0, stop))
            if k0 + done in after:
                _request(holder["c"]).value = 1
            return done

        return run

    original = c_cascade.compile_cascade

    def with_hook(controller: Any) -> Any:
        out = original(controller)
        holder["c"] = out

        def service() -> None:
            seen.append(round(plant.time / 0.025))
            _scale_kp(out, 0.9)

        out.service = service
        return out

    plant = Quadrotor()
    with monkeypatch.context() as m:
        m.setattr(c_run, "MAX_SAMPLES_PER_CALL", 64)
        m.setattr(c_run, "_admc_run", raising)
        m.setattr(c_cascade, "compile_cascade", with_hook)
        b = _whole(plant, dmc_loop(sigma_y=0.02), scenario, seed=2)
    assert seen == sorted(after)
    a = simulate(
        Quadrotor(), _GainChange(original(dmc_loop(sigma_y=0.02)), after, 0.9), scenario, seed=2
    )
    _same(a, b)


def test_a_request_without_a_service_is_cleared_and_the_run_goes_on(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    real = c_cascade.compile_cascade
    flags = []

    def armed(controller: Any) -> Any:
        out = real(controller)
        _request(out).value = 1
        flags.append(out)
        return out

    scenario = SCENARIOS["noise"].with_(t_end=3.0)
    with monkeypatch.context() as m:
        m.setattr(c_cascade, "compile_cascade", armed)
        b = _whole(Quadrotor(), dmc_loop(), scenario, seed=4)
    assert _request(flags[0]).value == 0
    _same(_whole(Quadrotor(), dmc_loop(), scenario, seed=4), b)


def test_deadline_hold_replays_from_the_traces_own_miss_flags() -> None:
    """``deadline="hold"`` at a dt short enough for late samples: the plant, replayed in
    Python from the trace's thrust commands and miss flags (a late sample leaves the previous
    command), gives the trace's altitude and applied thrust bitwise — whichever samples the
    clock found late."""
    runs = [(dt, make) for dt in (2e-7, 3e-6) for make in (dmc_loop, pid_loop)]
    for dt, make in runs:  # at 2e-7 s every sample is late here, at 3e-6 s a few
        scenario = SCENARIOS["step"].with_(t_ref=0.0, t_end=400 * dt)
        b = _whole(Quadrotor(), make(), scenario, dt=dt, seed=1, deadline="hold")
        replay = Quadrotor()
        replay.reset(scenario.h0)
        prev = replay.last_thrust
        for k in range(len(b)):
            assert replay.altitude() == b.altitude[k]
            u = prev if b.deadline_miss[k] else float(b.thrust_cmd[k])
            replay.step(u, dt, float(b.disturbance[k]))
            assert replay.last_thrust == b.thrust[k]
            prev = float(b.thrust_cmd[k])


def test_the_plant_without_generated_c_takes_the_per_sample_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """CasADi's evaluation, CVODES, ``ADMC_CODEGEN=0``: no whole run; the traces are the
    per-sample C engine's (the CasADi plant's to rounding) and, with codegen off, the
    Python engine's bitwise (one warning: the C step is not available)."""
    scenario = SCENARIOS["dropout"].with_(noise_std=0.02, t_end=7.0)
    ref = _whole(Quadrotor(), dmc_loop(sigma_y=0.02), scenario, seed=6)
    answered = []
    real = c_run.prepare
    monkeypatch.setattr(c_run, "prepare", lambda p, c: answered.append(real(p, c)) or real(p, c))
    vm = Quadrotor(codegen=False)
    assert vm.step_library is None and vm.backend == "casadi"
    a = simulate(vm, dmc_loop(sigma_y=0.02), scenario, seed=6, engine="c")
    assert answered == [None]
    _same(a, ref, atol=1e-12)
    cv = Quadrotor(integrator="cvodes")
    assert cv.step_library is None
    c = simulate(cv, dmc_loop(sigma_y=0.02), scenario.with_(t_end=2.0), seed=6, engine="c")
    assert len(c) == 80 and np.isfinite(c.altitude).all() and answered[-1] is None
    monkeypatch.setenv("ADMC_CODEGEN", "0")
    with pytest.warns(UserWarning, match="runs the Python step"):
        off = simulate(Quadrotor(), dmc_loop(sigma_y=0.02), scenario, seed=6, engine="c")
    py = simulate(Quadrotor(), dmc_loop(sigma_y=0.02), scenario, seed=6)
    _same(off, py)


def test_a_non_finite_thrust_raises_as_the_per_sample_loop(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A PID whose kp is NaN gives a NaN thrust: the same ProblemError as the
    per-sample loop's plant raises, naming u_cmd, with the plant left as that loop leaves it."""
    from admc.exceptions import ProblemError

    def nan_pid() -> Any:
        pid = pid_loop()
        object.__setattr__(pid.gains, "kp", math.nan)
        return pid

    scenario = SCENARIOS["step"].with_(t_end=1.0)
    pa, pb = Quadrotor(), Quadrotor()
    with pytest.raises(ProblemError, match=r"^u_cmd: contains non-finite values") as ea:
        _per_sample(monkeypatch, pa, nan_pid(), scenario, seed=1)
    with pytest.raises(ProblemError, match=r"^u_cmd: contains non-finite values") as eb:
        _whole(pb, nan_pid(), scenario, seed=1)
    assert str(ea.value) == str(eb.value)
    _same_plant(pa, pb)


def test_the_codegen_bench_has_its_whole_run_rows() -> None:
    """``admc bench codegen``'s new rows on short runs: every engine label is run (the
    per-sample one through the per-sample loop), the study counts its runs."""
    from admc.apps.bench import codegen as bench

    rows = bench.simulate_rates(("DMC", "ADMC"), ("hover",), repeats=1, t_end=1.0)
    assert [(r.loop, r.engine) for r in rows] == [
        (loop, engine)
        for loop in ("DMC", "ADMC")
        for engine in ("python", "c per-sample", "c whole-run")
    ]
    assert all(r.steps == 40 and r.median > 0 for r in rows)
    dl = bench.deadline_misses(("DMC",), dt=1e-3, steps=50, engines=("c per-sample", "c whole-run"))
    assert [r.engine for r in dl] == ["c per-sample", "c whole-run"]
    assert all(r.steps == 50 and 0 <= r.misses <= 50 for r in dl)
    with c_run.per_sample_only():
        assert c_run.prepare(Quadrotor(), c_cascade.compile_cascade(dmc_loop())) is None
    assert c_run.prepare(Quadrotor(), c_cascade.compile_cascade(dmc_loop())) is not None
    study = bench.study_wall("c", replicates=1, workers=1)
    assert study.runs == 10 and study.ok == 10


@pytest.mark.parametrize("dt", [0.025, 1e-3, 0.0137])
def test_the_vectorised_profiles_are_bitwise_the_scalar_methods(dt: float) -> None:
    """``Scenario.setpoints`` and ``profiles`` (what simulate now precomputes) against the
    scalar methods the loop used to call per sample, on every shipped scenario and on moved
    times (a preview's t + i dt), element by element."""
    for name, scenario in SCENARIOS.items():
        for sc in (scenario, scenario.with_(reference="ramp", amplitude=0.3, t_ref=0.5)):
            n = min(round(sc.t_end / dt), 4000)
            t = np.arange(n) * dt
            times = t.tolist()
            assert np.array_equal(sc.setpoints(t), [sc.setpoint(v) for v in times]), name
            force, mass, eta = sc.profiles(t, 0.55)
            assert np.array_equal(force, [sc.disturbance_force(v) for v in times]), name
            assert np.array_equal(mass, [sc.mass(v, 0.55) for v in times]), name
            assert np.array_equal(eta, [sc.efficiency(v) for v in times]), name
            moved = t[::50, None] + (np.arange(1, 21) * dt)[None, :]
            want = [[sc.setpoint(v) for v in row] for row in moved.tolist()]
            assert np.array_equal(sc.setpoints(moved), want), name
    sine = SCENARIOS["sinusoid"]
    t = np.arange(1000) * 0.025
    assert np.array_equal(sine.setpoints(t), [sine.setpoint(v) for v in t.tolist()])


def test_a_scenario_subclass_overriding_the_scalar_methods_is_asked_per_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The vectorised profiles are the base class's: a subclass's own ``setpoint``, ``mass``
    and ``disturbance_force`` are asked at every time, as the loop used to, in both loops."""
    from admc.sim.scenarios import Scenario

    class Odd(Scenario):
        def setpoint(self, t: float) -> float:
            return 1.0 + 0.1 * math.floor(t)

        def disturbance_force(self, t: float) -> float:
            return -0.2 if 1.0 <= t < 1.5 else 0.0

        def mass(self, t: float, nominal: float) -> float:
            return nominal * (1.1 if t >= 2.0 else 1.0)

    odd = Odd("odd", t_end=3.0)
    b = _whole(Quadrotor(), dmc_loop(), odd, seed=1)
    t = np.arange(120) * 0.025
    assert np.array_equal(b.setpoint, [odd.setpoint(v) for v in t.tolist()])
    assert np.array_equal(b.mass, [odd.mass(v, 0.55) for v in t.tolist()])
    assert (b.disturbance[(t >= 1.0) & (t < 1.5)] == -0.2).all()
    a, asked = _per_sample(monkeypatch, Quadrotor(), dmc_loop(), odd, seed=1)
    assert asked
    _same(a, b)


def test_the_real_time_block_restores_the_policy_and_says_what_it_got(monkeypatch) -> None:
    """``admc.apps.bench.common.realtime``: the policy before is the policy after, whatever
    was granted; refused (an unprivileged user), it says so and the block still runs; the
    deadline rows say which scheduling they ran under."""
    import os

    from admc.apps.bench import codegen as bench
    from admc.apps.bench.common import realtime

    before = os.sched_getscheduler(0)
    with realtime() as got:
        assert got.startswith(("SCHED_FIFO", "not granted"))
        if got.startswith("SCHED_FIFO"):
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
    assert os.sched_getscheduler(0) == before

    def refuse(*args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with realtime() as got:
        assert got.startswith("not granted: Operation not permitted")
    assert os.sched_getscheduler(0) == before
    rests: list[float] = []
    monkeypatch.setattr(bench.time, "sleep", rests.append)  # the idle before each run
    dl = bench.deadline_misses(("DMC",), dt=1e-3, steps=50, engines=("c whole-run",), realtime=True)
    assert dl[0].scheduling.startswith("not granted") and 0 <= dl[0].misses <= 50
    assert rests == [bench.RT_IDLE_S]
