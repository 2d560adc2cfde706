"""``admc bench codegen``'s ADMC part: the default ADMC's whole sample in C (docs/codegen.md).

- :func:`admc_step_timing`: the ADMC sample (filter, adaptation, DMC, PID) in closed loop on
  the plant, every call timed with ``perf_counter_ns`` around it: for ``engine="c"`` one C call
  through the binding (:class:`admc.sim.c_cascade.CADMC`, its request check included; the
  few samples that design a refreshed filter do it inside the C call), for ``"python"`` the
  Python :class:`admc.sim.cascade.Cascade`;
- :func:`design_timing`: the refreshed filter's design, in C (``admc_adapt_design``, through
  ctypes) and in Python (:meth:`VerticalKalman.with_mass`);
- :func:`admc_simulate_rates`: :func:`admc.simulate` steps/s of the ADMC, the Python ADMC,
  ``admc_loop(engine="c")`` (its DMC in C) and ``simulate(engine="c")`` (all of it in C)
  interleaved.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .codegen import RATE_HEAD, SimulateRate, TimedStep, call_path_of, interleaved_rates, rate_row


@dataclass(frozen=True)
class ADMCStepTiming:
    """Per-call times (µs) of the whole ADMC sample over ``steps`` closed-loop samples:
    ``CADMC.step`` (filter, adaptation, DMC and PID in one C call, the binding and the
    request check included; the samples that design a refresh included too) or the Python
    ``Cascade.step``. ``services``: the samples that called :meth:`CADMC.service` (to collect
    the supervisor's switches); ``design_max_us``: the slowest of the samples that designed a
    refreshed filter (the force model and two Riccati equations, :mod:`admc.estimation.riccati`:
    in C for ``"c"``, in Python for ``"python"``)."""

    engine: str
    scenario: str
    sigma_y: float
    steps: int
    median_us: float
    p99_us: float
    p9999_us: float
    max_us: float
    refreshes: int
    services: int
    design_max_us: float
    #: how the C step was called ("cpython", "cffi", "ctypes"; "" for Python)
    call_path: str = ""


def admc_step_timing(
    engine: str,
    steps: int = 1_000_000,
    scenario: str = "noise",
    sigma_y: float = 0.02,
    dt: float = 0.025,
    call_path: str | None = None,
) -> ADMCStepTiming:
    """The ADMC sample of ``admc_loop(sigma_y=sigma_y)`` timed over ``steps`` samples of
    ``scenario`` (stretched, its sensor noise ``sigma_y``): ``engine="c"`` the compiled
    :class:`admc.sim.c_cascade.CADMC` (its step bound through ``call_path`` if given:
    :func:`admc.codegen.call_path.using`), ``"python"`` the Python cascade."""
    from contextlib import nullcontext

    from ...codegen.call_path import using
    from ...models.quadrotor import Quadrotor
    from ...sim.c_cascade import CADMC, compile_cascade
    from ...sim.loops import admc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    loop = admc_loop(dt=dt, sigma_y=sigma_y)
    ctl: Any = loop
    if engine == "c":
        with using(call_path) if call_path else nullcontext():
            ctl = compile_cascade(loop)
        if not isinstance(ctl, CADMC):
            raise RuntimeError("admc bench codegen: no C compiler for the C ADMC")
    if engine == "c":
        fields = ctl._fields

        def designing() -> bool:
            return bool(fields["pending"].value)  # ADMC_PENDING_READY after a design

    else:
        adaptation = loop.adaptation

        def designing() -> bool:
            return adaptation._pending is not None

    timed = TimedStep(ctl, steps, designing)
    sc = SCENARIOS[scenario].with_(t_end=steps * dt, noise_std=sigma_y)
    simulate(Quadrotor(), timed, sc, dt=dt, seed=1)
    us = timed.times[: timed._k] * 1e-3
    c = engine == "c"
    refreshes = ctl.n_refresh if c else loop.adaptation.n_refresh
    return ADMCStepTiming(
        engine,
        scenario,
        sigma_y,
        int(us.size),
        float(np.median(us)),
        float(np.percentile(us, 99)),
        float(np.percentile(us, 99.99)),
        float(us.max()),
        int(refreshes),
        ctl.n_services if c else 0,
        float(us[timed.designed].max()) if timed.designed else 0.0,
        call_path_of(ctl) if c else "",
    )


def admc_simulate_rates(
    scenarios: tuple[str, ...] = ("hover", "payload80"),
    sigma_ys: tuple[float, ...] = (0.02, 0.003),
    repeats: int = 5,
    t_end: float = 60.0,
    on_row: Callable[[SimulateRate], None] | None = None,
) -> list[SimulateRate]:
    """Steps/s of ``simulate(admc_loop(sigma_y=...), engine=...)`` at dt = 25 ms: the Python
    ADMC, ``admc_loop(engine="c")`` (its DMC in C) and ``simulate(engine="c")`` (the whole
    ADMC in C), interleaved within each repeat (a fresh controller and plant per run, the C
    copy's build included; the collector off)."""
    from ...models.quadrotor import Quadrotor
    from ...sim.loops import admc_loop
    from ...sim.scenarios import SCENARIOS
    from ...sim.simulate import simulate

    variants = (("python", "python", "python"), ("c (DMC)", "c", "python"), ("c", "python", "c"))

    def runner(sigma: float, dmc_engine: str, engine: str, scenario: Any) -> Callable[[int], Any]:
        def run(seed: int) -> Any:
            controller, plant = admc_loop(sigma_y=sigma, engine=dmc_engine), Quadrotor()
            return simulate(plant, controller, scenario, seed=seed, engine=engine)  # type: ignore[arg-type]

        return run

    rows = []
    for sigma in sigma_ys:
        for case in scenarios:
            scenario = SCENARIOS[case].with_(t_end=t_end, noise_std=sigma)
            runs = {label: runner(sigma, d, e, scenario) for label, d, e in variants}
            rows += interleaved_rates(f"ADMC σ_y={sigma * 100:g} cm", case, runs, repeats, on_row)
    return rows


ADMC_STEP_HEAD = (
    "| engine | scenario | σ_y | steps | median µs | p99 µs | p99.99 µs | max µs | refreshes | "
    "services | a designing sample, max µs |\n|---|---|---|---|---|---|---|---|---|---|---|"
)


def admc_step_row(r: ADMCStepTiming) -> str:
    """One Markdown row of :data:`ADMC_STEP_HEAD`."""
    return (
        f"| {r.engine} | {r.scenario} | {r.sigma_y * 100:g} cm | {r.steps:,} | "
        f"{r.median_us:.2f} | {r.p99_us:.2f} | {r.p9999_us:.2f} | {r.max_us:.1f} | "
        f"{r.refreshes} | {r.services} | {r.design_max_us:.0f} |"
    )


@dataclass(frozen=True)
class DesignTiming:
    """Per-call times (µs) of designing a refreshed filter (two Riccati equations) at ``dt``:
    ``engine="c"`` ``admc_adapt_design`` through ctypes into a preallocated filter (the
    ctypes call included, ~0.5 µs), ``"python"`` :meth:`VerticalKalman.with_mass`."""

    engine: str
    dt: float
    calls: int
    median_us: float
    p99_us: float
    max_us: float


def design_timing(engine: str, dt: float = 0.025, calls: int = 20_000) -> DesignTiming:
    """Time ``calls`` designs of the default ADMC's filter (σ_y = 2 cm) for masses cycling
    over 1-2 m₀ (:class:`DesignTiming`)."""
    import ctypes
    import time

    from ...codegen.binding import _field_addr
    from ...sim.c_cascade import compile_cascade
    from ...sim.loops import admc_loop

    loop = admc_loop(sigma_y=0.02, dt=dt)
    m0 = loop.estimator.params.mass
    times = np.zeros(calls, dtype=np.int64)
    clock = time.perf_counter_ns
    if engine == "c":
        c = compile_cascade(loop)
        if c is None:
            raise RuntimeError("admc bench codegen: no C compiler for the C ADMC")
        lib = c._c.lib
        f, adapt = lib.admc_adapt_design, _field_addr(lib, c._c.addr, "adapt")
        out = (ctypes.c_double * int(lib.admc_cascade_size()))()  # holds an admc_kalman
        addr = ctypes.addressof(out)
        for i in range(calls):
            m = m0 * (1.0 + (i % 100) / 100.0)
            t0 = clock()
            f(adapt, m, 0.02, 0.05, addr)
            times[i] = clock() - t0
    else:
        kf = loop.estimator
        for i in range(calls):
            m = m0 * (1.0 + (i % 100) / 100.0)
            t0 = clock()
            kf.with_mass(m)
            times[i] = clock() - t0
    us = times * 1e-3
    return DesignTiming(
        engine,
        dt,
        calls,
        float(np.median(us)),
        float(np.percentile(us, 99)),
        float(us.max()),
    )


DESIGN_HEAD = "| engine | dt (s) | calls | median µs | p99 µs | max µs |\n|---|---|---|---|---|---|"


def design_row(r: DesignTiming) -> str:
    """One Markdown row of :data:`DESIGN_HEAD`."""
    return (
        f"| {r.engine} | {r.dt:g} | {r.calls:,} | {r.median_us:.2f} | {r.p99_us:.2f} | "
        f"{r.max_us:.1f} |"
    )


def print_admc_bench(steps: int = 1_000_000, repeats: int = 5) -> None:
    """``admc bench codegen``'s ADMC part: the ADMC sample's times and simulate's steps/s."""
    print("\nthe ADMC sample (filter, adaptation, DMC, PID), closed loop, timed per call\n")
    print(ADMC_STEP_HEAD, flush=True)
    for engine, n in (("c", steps), ("python", max(1, min(steps, 100_000)))):
        for scenario, sigma in (("noise", 0.02), ("payload80", 0.003)):
            print(admc_step_row(admc_step_timing(engine, n, scenario, sigma)), flush=True)
    print("\nthe refreshed filter's design (two Riccati equations), timed per call\n")
    print(DESIGN_HEAD, flush=True)
    for dt in (0.025, 1e-4):
        print(design_row(design_timing("c", dt, max(1, min(steps, 20_000)))), flush=True)
        print(design_row(design_timing("python", dt, max(1, min(steps, 200)))), flush=True)
    print(f"\nsimulate steps/s of the ADMC, dt = 25 ms, 600 s, {repeats} repeats, interleaved\n")
    print(RATE_HEAD, flush=True)
    admc_simulate_rates(
        repeats=repeats, t_end=600.0, on_row=lambda r: print(rate_row(r), flush=True)
    )
