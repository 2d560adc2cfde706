"""The C step called through the CPython extension (``admc/codegen/c/admc_pyfast.c``) against
the same C controller called through cffi (or ctypes without cffi).

The reference is the FFI path of :func:`admc.codegen.call_path.fast_step`, which the extension
replaces: two copies of one controller, one bound each way, get the same measurements,
set-points and applied thrusts in lockstep while the reference flies the plant, and every
returned input must be bitwise equal (the same C function on the same buffers), with the same
counters, the same services and the same exceptions. Set-points of every type the step
accepts are fed, the unusual ones going through the extension's Python fallback. No timing
here (docs/performance.md has the measurements).
"""

from __future__ import annotations

import gc
import importlib.util
import math
import struct
import weakref
from typing import Any

import numpy as np
import pytest

from admc.apps.bench.codegen_checks import TwinInputs
from admc.codegen import build, call_path
from admc.codegen.build import compiler
from admc.exceptions import ProblemError
from admc.models.quadrotor import Quadrotor
from admc.sim.loops import admc_loop, dmc_loop
from admc.sim.scenarios import SCENARIOS
from admc.sim.simulate import simulate

needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler on this machine")
#: the independent path: cffi's ABI mode when installed, else ctypes
REFERENCE = "cffi" if importlib.util.find_spec("cffi") is not None else "ctypes"


@pytest.fixture(params=["numpy", "buffer"])
def preview_copy(request: Any, monkeypatch: Any) -> str:
    """Both builds of the extension: a preview read through numpy's headers, or through the
    buffer protocol (a numpy without its headers; ``build.FAST_NUMPY = False``)."""
    if request.param == "buffer":
        monkeypatch.setattr(build, "FAST_NUMPY", False)
    module = call_path._pyfast()
    assert module is not None, build.fast_failure()
    if request.param == "numpy" and build.numpy_include() is None:
        pytest.skip("numpy has no C headers here")
    assert module.PREVIEW_COPY == request.param
    return str(request.param)


def _bits(u: float) -> bytes:
    return struct.pack("<d", u)


def _built(path: str, make: Any) -> Any:
    with call_path.using(path):
        return make()


def _path(ctl: Any) -> str:
    from admc.apps.bench.codegen import call_path_of

    return call_path_of(ctl)


class _Sub(np.ndarray):
    """An ndarray subclass: not the exact type, so the extension's fallback."""


def _odd_setpoints(sp: Any) -> list[Any]:
    """``sp`` (a float or a preview) as every type the step accepts, same values or not."""
    if isinstance(sp, np.ndarray):
        first = float(sp[0])
        ro = sp.copy()
        ro.flags.writeable = False
        doubled = np.repeat(sp, 2)
        return [
            sp,
            sp.tolist(),
            tuple(sp.tolist()),
            sp.astype(np.float32),
            doubled[::2],  # not contiguous
            sp.astype(">f8"),  # byte-swapped
            sp.view(_Sub),
            ro,  # read-only: still the buffer path
            np.asfortranarray(sp),
            sp.astype(np.int64),
            first,
            np.float64(first),
            np.float32(first),
            np.array(first),
            round(first),
        ]
    return [sp, np.float64(sp), np.array(sp), np.float32(sp), [sp], round(sp)]


class Twin(TwinInputs):
    """The reference controller flies; the fast copy gets the same inputs; every answer is
    compared bit for bit. ``odd``: the set-point is fed as a rotating choice of types."""

    def __init__(self, ref: Any, fast: Any, odd: bool = False) -> None:
        self.ref, self.fast, self.odd = ref, fast, odd
        self.py, self.c = ref, fast  # TwinInputs forwards the other inputs to both
        self.p = ref.p
        self.k = 0
        self.unequal: list[tuple[int, float, float]] = []
        self.kinds: set[str] = set()

    def step(self, y: float, setpoint: Any) -> float:
        sp, yy = setpoint, y
        if self.odd:
            choices = _odd_setpoints(setpoint)
            sp = choices[self.k % len(choices)]
            yy = (y, np.float64(y), np.array(y))[self.k % 3]
            self.kinds.add(type(sp).__name__)
        a = self.ref.step(yy, sp)
        b = self.fast.step(yy, sp)
        if type(a) is not type(b) or _bits(a) != _bits(b):
            self.unequal.append((self.k, a, b))
        self.k += 1
        return a

    def __getattr__(self, name: str) -> Any:
        return getattr(self.ref, name)


def _counters(dmc: Any) -> tuple[Any, ...]:
    names = ("n_steps", "n_solves", "n_fast_path", "n_fallbacks", "n_invalid", "u_prev")
    return tuple(getattr(dmc, n) for n in names)


@needs_cc
@pytest.mark.parametrize("odd", [False, True], ids=["previews", "odd-types"])
@pytest.mark.parametrize("name", ["noise", "payload80", "spike", "nan_burst", "dropout"])
def test_the_dmc_step_is_bitwise_the_ffi_step(name: str, odd: bool, preview_copy: str) -> None:
    """``DMC(engine="c").step`` (``admc_dmc_step``), closed loop on shipped cases."""
    ref = _built(REFERENCE, lambda: dmc_loop(engine="c"))
    fast = _built("cpython", lambda: dmc_loop(engine="c").outer)
    assert (_path(ref.outer), _path(fast)) == (REFERENCE, "cpython")
    twin = Twin(ref.outer, fast, odd)
    ref.outer = twin
    simulate(Quadrotor(), ref, SCENARIOS[name], seed=7)
    assert twin.k > 100 and twin.unequal == []
    assert _counters(twin.ref) == _counters(fast)
    if odd:  # every kind reached the step
        assert {"list", "tuple", "float", "float64", "float32", "int", "_Sub"} <= twin.kinds


@needs_cc
@pytest.mark.parametrize("odd", [False, True], ids=["previews", "odd-types"])
@pytest.mark.parametrize("name", ["noise", "payload80", "stuck"])
def test_the_cascade_step_is_bitwise_the_ffi_step(name: str, odd: bool, preview_copy: str) -> None:
    """A compiled DMC + filter cascade (``admc_cascade_step``), closed loop."""
    from admc.sim.c_cascade import compile_cascade

    ref = _built(REFERENCE, lambda: compile_cascade(dmc_loop(sigma_y=0.02)))
    fast = _built("cpython", lambda: compile_cascade(dmc_loop(sigma_y=0.02)))
    assert (_path(ref), _path(fast)) == (REFERENCE, "cpython")
    twin = Twin(ref, fast, odd)
    simulate(Quadrotor(), twin, SCENARIOS[name].with_(noise_std=0.02), seed=11)
    assert twin.k > 100 and twin.unequal == []
    assert _counters(_Counts(ref)) == _counters(_Counts(fast))


class _Counts:
    """A compiled cascade's DMC counters under :func:`_counters`' names."""

    def __init__(self, casc: Any) -> None:
        d = casc.dmc
        for name in ("n_steps", "n_solves", "n_fast_path", "n_fallbacks", "n_invalid"):
            setattr(self, name, d.count(name))
        self.u_prev = d.u_prev


@needs_cc
@pytest.mark.parametrize("odd", [False, True], ids=["previews", "odd-types"])
@pytest.mark.parametrize(
    ("name", "noise_std", "sigma_y"),
    [("payload80", 0.003, 0.003), ("hover", 0.02, 0.005), ("noise", 0.02, 0.02)],
)
def test_the_served_admc_step_is_bitwise_the_ffi_step(
    name: str, noise_std: float, sigma_y: float, odd: bool, preview_copy: str
) -> None:
    """The default ADMC in C (``CADMC.step``: the served step) with its refreshes and
    re-designs: the same inputs, the same services (the switches collected) at the same
    samples."""
    from admc.sim.c_cascade import CADMC, compile_cascade

    ref = _built(REFERENCE, lambda: compile_cascade(admc_loop(sigma_y=sigma_y)))
    fast = _built("cpython", lambda: compile_cascade(admc_loop(sigma_y=sigma_y)))
    assert isinstance(ref, CADMC) and isinstance(fast, CADMC)
    assert (_path(ref), _path(fast)) == (REFERENCE, "cpython")
    served: list[list[int]] = [[], []]
    for i, ctl in enumerate((ref, fast)):
        service = ctl.service

        def counted(service: Any = service, i: int = i, ctl: Any = ctl) -> None:
            served[i].append(ctl.n_services)
            service()

        path = REFERENCE if i == 0 else "cpython"
        ctl.step = _built(path, lambda ctl=ctl, counted=counted: ctl._c.served_step(counted))
        if ctl is fast:
            assert ctl.step.served  # the extension's own request check
    twin = Twin(ref, fast, odd)
    simulate(Quadrotor(), twin, SCENARIOS[name].with_(noise_std=noise_std), seed=5)
    assert twin.unequal == []
    assert served[0] == served[1] and ref.n_services == fast.n_services
    assert (ref.n_refresh, ref.n_redesign, ref.switch_times) == (
        fast.n_refresh,
        fast.n_redesign,
        fast.switch_times,
    )
    if name == "payload80":
        assert ref.n_refresh > 0
    if name == "hover":
        assert ref.n_redesign > 0


@needs_cc
def test_an_exception_from_service_propagates_at_the_same_sample(preview_copy: str) -> None:
    """``service()`` runs right after a step that left ``request`` set; what it raises is
    what the step raises (as from the Python closure)."""
    from admc.sim.c_cascade import compile_cascade

    # a hair-trigger supervisor: switches every few samples, collected through ``request``
    sup = {"threshold": 0.5, "hold": 1, "warmup": 0, "drift": 0.0}
    hover = SCENARIOS["hover"].with_(noise_std=0.003)
    tr = simulate(Quadrotor(), admc_loop(sigma_y=0.003, supervisor=sup), hover, seed=5)
    raised: list[tuple[int, str]] = []
    for path in (REFERENCE, "cpython"):
        c = _built(path, lambda: compile_cascade(admc_loop(sigma_y=0.003, supervisor=sup)))

        def boom(c: Any = c) -> None:
            c.service()
            raise KeyError("boom")

        step = _built(path, lambda c=c, boom=boom: c._c.served_step(boom))
        for k in range(len(tr)):
            try:
                step(float(tr.measured[k]), float(tr.setpoint[k]))
            except KeyError as err:
                raised.append((k, str(err)))
            c.record_applied(float(tr.thrust[k]))
    half = len(raised) // 2
    assert half > 0 and raised[:half] == raised[half:]


def _outcome(step: Any, *args: Any, **kw: Any) -> tuple[Any, ...]:
    try:
        return ("ok", _bits(step(*args, **kw)))
    except (ProblemError, TypeError, ValueError) as err:
        return (type(err), str(err) if isinstance(err, ProblemError) else "")


@needs_cc
def test_odd_and_bad_arguments_do_what_the_ffi_step_does(preview_copy: str) -> None:
    """The same answer or the same exception type (ProblemError: the same message) for the
    odd inputs, one after another on both copies (a NaN set-point is a step, too)."""
    ref = _built(REFERENCE, lambda: dmc_loop(engine="c").outer)
    fast = _built("cpython", lambda: dmc_loop(engine="c").outer)
    p = fast.p
    cases = [
        (0.0, np.zeros(3)),
        (0.0, np.zeros((2, p))),
        (0.0, [1.0, 2.0]),
        (0.0, "abc"),
        (0.0, None),
        (0.0, True),
        (0.0, np.zeros(p, dtype=complex).real),
        (0.0, np.zeros((p, 2))[:, 0]),
        (None, 0.5),
        ("x", np.zeros(p)),
        (1, 0.5),
        (0.0, np.zeros(p + 1)),
        (0.0, np.zeros(0)),
        (math.nan, np.full(p, 0.5)),
        (0.2, 0.5),
    ]
    outcomes = []
    for y, sp in cases:
        a, b = _outcome(ref.step, y, sp), _outcome(fast.step, y, sp)
        assert a == b, (y, sp, a, b)
        outcomes.append(a[0])
    assert {"ok", ProblemError, TypeError, ValueError} <= set(outcomes)
    # the keyword forms and the arity
    assert _outcome(ref.step, 0.1, setpoint=0.5) == _outcome(fast.step, 0.1, setpoint=0.5)
    assert _outcome(ref.step, y=0.1, setpoint=0.4) == _outcome(fast.step, y=0.1, setpoint=0.4)
    for args, kw in [((0.1,), {}), ((0.1, 0.5, 1), {}), ((0.1,), {"sp": 0.5})]:
        with pytest.raises(TypeError):
            fast.step(*args, **kw)
        with pytest.raises(TypeError):
            ref.step(*args, **kw)
    assert _counters(ref) == _counters(fast)


@needs_cc
def test_the_step_keeps_its_controller_alive_and_is_collected_with_it() -> None:
    with call_path.using("cpython"):
        dmc = dmc_loop(engine="c").outer
    cs = dmc._cs
    step = cs.step
    assert type(step).__name__ == "Step" and step.p == cs.p and not step.served
    gone = weakref.ref(cs)
    del dmc, cs
    gc.collect()
    assert gone() is not None  # the step holds its controller
    u = step(0.0, np.zeros(step.p))
    assert math.isfinite(u)
    del step
    gc.collect()
    assert gone() is None  # the cycle (controller -> step -> controller) is collected


@needs_cc
def test_without_the_extension_the_ffi_paths_run(monkeypatch) -> None:
    """No extension: cffi (when installed), then ctypes; the same inputs either way."""
    monkeypatch.setattr(call_path, "_pyfast", lambda: None)
    a = dmc_loop(engine="c").outer
    assert _path(a) == REFERENCE
    monkeypatch.setattr(call_path, "cffi_functions", lambda path: None)
    b = dmc_loop(engine="c").outer
    assert _path(b) == "ctypes"
    pv = np.linspace(0.0, 1.0, a.p)
    for k in range(200):
        sp = pv if k % 2 else 0.8
        assert _bits(a.step(0.3 * math.sin(k / 7), sp)) == _bits(b.step(0.3 * math.sin(k / 7), sp))


@needs_cc
@pytest.mark.parametrize("why", ["env", "codegen-off", "no-python-h", "failed-build"])
def test_a_missing_extension_falls_back_and_says_why(monkeypatch, tmp_path, why: str) -> None:
    import os
    import sysconfig

    cache = os.environ.get("ADMC_CACHE_DIR")
    monkeypatch.setenv("ADMC_CACHE_DIR", str(tmp_path))
    expected = {
        "env": "ADMC_CODEGEN_EXT",
        "codegen-off": "ADMC_CODEGEN",
        "no-python-h": "no Python.h",
        "failed-build": "build failed",
    }[why]
    if why == "env":
        monkeypatch.setenv("ADMC_CODEGEN_EXT", "0")
    elif why == "codegen-off":
        monkeypatch.setenv("ADMC_CODEGEN", "off")
    elif why == "no-python-h":
        paths = dict(sysconfig.get_paths(), include=str(tmp_path))
        monkeypatch.setattr(sysconfig, "get_paths", lambda: paths)
    else:
        missing = str(tmp_path / "missing.h")
        monkeypatch.setattr(build, "FAST_CFLAGS", (*build.FAST_CFLAGS, "-include", missing))
    assert build.fast_extension() is None
    assert expected in (build.fast_failure() or "")
    assert list(tmp_path.iterdir()) == []  # nothing half-built left in the cache
    if why == "failed-build":  # not retried for every controller: the reason is kept
        runs: list[object] = []
        with monkeypatch.context() as m:
            m.setattr(build.subprocess, "run", lambda *a, **k: runs.append(a))
            assert build.fast_extension() is None and runs == []
        assert expected in (build.fast_failure() or "")
    if cache is None:  # the controller's library from the usual cache
        monkeypatch.delenv("ADMC_CACHE_DIR")
    else:
        monkeypatch.setenv("ADMC_CACHE_DIR", cache)
    if why != "codegen-off":
        dmc = dmc_loop(engine="c").outer  # the library still builds: the FFI path is taken
        assert _path(dmc) == REFERENCE
        assert math.isfinite(dmc.step(0.0, 0.5))


@needs_cc
def test_the_extension_is_built_once_and_cached(monkeypatch, tmp_path) -> None:
    import sysconfig

    monkeypatch.setenv("ADMC_CACHE_DIR", str(tmp_path))
    first = build.fast_extension()
    assert first is not None and build.fast_failure() is None
    assert first.parent == tmp_path and first.name.startswith("admc_pyfast-")
    assert first.name.endswith(str(sysconfig.get_config_var("EXT_SUFFIX")))
    assert build.fast_extension() == first
    assert [p.name for p in tmp_path.iterdir()] == [first.name]  # no temporary left
