"""Soak tests: long closed loops that must never raise, never emit a non-finite input, keep the
RLS covariance symmetric positive definite and bounded, switch no faster than the dwell allows
and hold memory flat (``admc soak``; a short version runs in the tests).

Two loops:

- :func:`soak_adaptive`: :class:`admc.AdaptiveDMC` (the RLS variant, DAQP, p = c = 5) on the
  paper's ARX plant (eqs 6-7) with measurement noise, random set-point jumps, random step input
  disturbances, random plant-gain changes (a payload on the ARX), occasional NaN and huge
  measurements and stuck sensor stretches (no excitation: the RLS wind-up case);
- :func:`soak_closed_loop`: the default ADMC cascade (:func:`admc.admc_loop`) on the nonlinear
  quadrotor (eqs 1-2) with noise, set-point jumps, force disturbances, payload and rotor
  efficiency changes.

Each returns a :class:`SoakReport`; :attr:`SoakReport.ok` is the contract. ``engine="c"`` runs
the loop's DMC step as generated C (``DMC(engine="c")``, docs/codegen.md; the adaptation, the
filter and the PID stay in Python): the same samples, the same verdict to rounding.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dmc.history import DEFAULT_HISTORY_LENGTH
from ..exceptions import ProblemError


def _rss_mb() -> float:
    """Resident set size of this process (MB), from /proc (0 where unavailable)."""
    try:
        with open("/proc/self/statm") as fh:
            pages = int(fh.read().split()[1])
    except (OSError, ValueError, IndexError):
        return 0.0
    import os

    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


@dataclass
class SoakReport:
    """What a soak measured. ``ok`` holds when every count is zero and every bound holds."""

    loop: str
    steps: int
    seconds: float
    exceptions: int = 0
    first_exception: str = ""
    non_finite_inputs: int = 0
    outside_box: int = 0
    outside_envelope: int = 0
    switches: int = 0
    min_switch_interval: float = math.inf
    dwell: int = 0
    min_eig_P: float = math.inf
    max_asym_P: float = 0.0
    max_trace_P: float = 0.0
    trace_max: float = math.inf
    rss_after_warmup_mb: float = 0.0
    rss_end_mb: float = 0.0
    notes: dict[str, float] = field(default_factory=dict)

    @property
    def memory_growth_mb(self) -> float:
        """RSS growth from the end of the warm-up (10 % of the steps) to the end."""
        return self.rss_end_mb - self.rss_after_warmup_mb

    @property
    def ok(self) -> bool:
        """The contract: nothing raised, every input finite and in its box, the output in its
        envelope (the quadrotor within :data:`ENVELOPE`: above the ground), P SPD and
        bounded, switches at least ``dwell`` apart, memory flat (< 20 MB growth)."""
        return (
            self.exceptions == 0
            and self.non_finite_inputs == 0
            and self.outside_box == 0
            and self.outside_envelope == 0
            and self.min_switch_interval >= self.dwell
            and self.min_eig_P > 0
            and self.max_asym_P == 0.0
            and self.max_trace_P <= self.trace_max * (1 + 1e-12)
            and self.memory_growth_mb < 20.0
        )

    def to_markdown(self) -> str:
        """One Markdown table row (with :data:`MARKDOWN_HEAD`); "–" where the loop has no
        covariance to check."""
        measured = math.isfinite(self.min_eig_P)
        eig = f"{self.min_eig_P:.2e}" if measured else "–"
        trace = f"{self.max_trace_P:.3g} / {self.trace_max:.3g}" if measured else "–"
        return (
            f"| {self.loop} | {self.steps:,} | {self.seconds:.0f} | {self.exceptions} "
            f"| {self.non_finite_inputs} | {self.outside_box} | {self.outside_envelope} "
            f"| {self.switches} "
            f"| {self.min_switch_interval:g} (dwell {self.dwell}) | {eig} | {trace} "
            f"| {self.memory_growth_mb:+.1f} "
            f"| {'yes' if self.ok else 'NO'} |"
        )


MARKDOWN_HEAD = (
    "| loop | steps | s | exceptions | non-finite inputs | outside box | outside envelope "
    "| switches | min switch interval | min eig P | max tr P / bound | RSS growth MB | ok |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


#: The altitudes (m) the quadrotor soak must stay within. The lower bound is the ground: the
#: plant model has no ground contact, so an altitude below 0 is a crash the model hides, and
#: a hover soak must never go there. The upper bound leaves 1 m above the highest set-point.
ENVELOPE = (0.0, 4.0)

#: The set-points (m) of the hover soak: jumps between 1 and 3 m, never to the ground (a
#: landing is not a hover, and at 0 m the 1 cm noise alone would cross the ground). With the
#: worst events together (-1 N, +30 % payload, 15 % thrust lost) the loop sags about 0.55 m
#: below its set-point, so 1 m leaves a margin the soak measures (``lowest_altitude``).
SETPOINTS = (1.0, 3.0)


#: |y| bound of the ARX soak: the plant (DC gain 1, at most 1.6 after a gain change) driven by
#: |u| <= 1.2 and |d| <= 0.6 cannot leave it while it is controlled.
ARX_ENVELOPE = 5.0


def _switch_intervals(switches: list[tuple[int, str]]) -> float:
    ks = [k for k, _ in switches]
    return float(min(np.diff(ks))) if len(ks) > 1 else math.inf


def _checkpoint(
    report: SoakReport,
    k: int,
    steps: int,
    progress: Callable[[int, int], None] | None,
    every: int,
) -> None:
    """The memory reading after the warm-up (10 % of the steps) and the progress callback."""
    if k == steps // 10:
        gc.collect()
        report.rss_after_warmup_mb = _rss_mb()
    if progress is not None and k % every == 0:
        progress(k, steps)


def _finish(report: SoakReport, t0: float, switches: list[tuple[int, str]]) -> None:
    gc.collect()
    report.rss_end_mb = _rss_mb()
    report.seconds = time.perf_counter() - t0
    report.switches = len(switches)
    report.min_switch_interval = _switch_intervals(switches)


class _ArxWorld:
    """The ARX soak's plant (eqs 6-7; a payload changes its gain) and its random events:
    set-point jumps, step input disturbances, gain changes, stuck sensor stretches and NaN or
    huge measurements, drawn from ``rng`` in chunks of 10,000 samples."""

    a1, a2, b1 = -1.80, 0.8050, 0.0050
    chunk = 10_000

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.y1 = self.y2 = 0.0
        self.sp, self.d, self.gain = 0.0, 0.0, 1.0
        self.stuck, self.stuck_value = 0, 0.0
        self.noise = rng.normal(0.0, 0.005, self.chunk)
        self.events = rng.random((self.chunk, 5))

    def measure(self, k: int) -> float:
        """Sample ``k``'s events (they change ``sp``, ``d``, ``gain``), then the measurement."""
        rng = self.rng
        j = k % self.chunk
        if j == 0 and k:
            self.noise = rng.normal(0.0, 0.005, self.chunk)
            self.events = rng.random((self.chunk, 5))
        ev = self.events[j]
        if ev[0] < 2e-3:
            self.sp = float(rng.uniform(-1.0, 1.0))
        if ev[1] < 1e-3:
            self.d = float(rng.choice([0.0, 0.0, 0.3, -0.3, 0.6]))
        if ev[2] < 2e-4:
            self.gain = float(rng.uniform(0.6, 1.6))  # a payload / thrust change on the ARX
        if ev[3] < 1e-4 and not self.stuck:
            self.stuck, self.stuck_value = int(rng.integers(200, 4000)), self.y1  # a frozen sensor
        y = self.y1 + self.noise[j]
        if self.stuck:  # the measurement repeats: no excitation, the RLS wind-up case
            self.stuck -= 1
            y = self.stuck_value
        if ev[4] < 2e-5:
            y = math.nan if ev[4] < 1e-5 else 1e300
        return y

    def advance(self, u: float) -> float:
        """One sample of the plant under the input ``u`` and the disturbance; its new output."""
        y_next = -self.a1 * self.y1 - self.a2 * self.y2 + self.b1 * self.gain * (u + self.d)
        self.y2, self.y1 = self.y1, y_next
        return y_next


def _guarded_step(
    report: SoakReport, k: int, ctl: Any, y: float, sp: float, u_prev: float, cons: Any
) -> float:
    """``ctl.step(y, sp)``, counting what breaks the contract: an exception or a non-finite
    input (both replaced by ``u_prev``), an input outside the box ``cons``."""
    try:
        u = ctl.step(y, sp)
    except Exception as err:  # the contract: nothing raises; counted, and the loop goes on
        report.exceptions += 1
        if not report.first_exception:
            report.first_exception = f"step {k}: {type(err).__name__}: {err}"
        u = u_prev
    if not math.isfinite(u):
        report.non_finite_inputs += 1
        u = u_prev
    elif not (cons.u_min - 1e-9 <= u <= cons.u_max + 1e-9):
        report.outside_box += 1
    return u


#: The ``engine=`` values of the soaks (:class:`admc.DMC`'s engines).
ENGINES = ("python", "c")


def _engine(engine: object) -> str:
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ProblemError(f"engine: expected 'python' or 'c', got {engine!r}")
    return engine


def _check_covariance(report: SoakReport, rls: Any) -> None:
    """The RLS covariance's smallest eigenvalue, asymmetry and trace, into ``report``."""
    P = rls.P
    report.min_eig_P = min(report.min_eig_P, float(np.linalg.eigvalsh(P).min()))
    report.max_asym_P = max(report.max_asym_P, float(np.abs(P - P.T).max()))
    report.max_trace_P = max(report.max_trace_P, rls.trace_P)


def soak_adaptive(
    steps: int = 1_000_000,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    history_length: int | None = None,
    engine: str = "python",
) -> SoakReport:
    """:class:`admc.AdaptiveDMC` on the paper's ARX plant for ``steps`` samples (its history
    ring ``history_length`` long, default the controller's; its DMC step in ``engine``)."""
    from ..adaptive import MEASURED_RULE, AdaptiveDMC
    from .bench.common import CONSTRAINTS

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 10:
        raise ProblemError(f"steps: must be an integer >= 10, got {steps!r}")
    engine = _engine(engine)
    rng = np.random.default_rng(seed)
    ctl = AdaptiveDMC(
        p=5,
        c=5,
        r=0.01,
        constraints=CONSTRAINTS,
        solver="daqp",
        supervisor=MEASURED_RULE,
        dither=0.02,
        history_length=history_length or DEFAULT_HISTORY_LENGTH,
        engine=engine,
    )
    cons = CONSTRAINTS
    name = "AdaptiveDMC on the ARX" + (", C step" if engine == "c" else "")
    report = SoakReport(name, steps, 0.0, dwell=MEASURED_RULE.dwell)
    report.trace_max = ctl.rls.trace_max
    world = _ArxWorld(rng)
    u_prev = 0.0
    t0 = time.perf_counter()
    gc.collect()
    for k in range(steps):
        y = world.measure(k)
        u = _guarded_step(report, k, ctl, y, world.sp, u_prev, cons)
        y_next = world.advance(u)
        if not abs(y_next) <= ARX_ENVELOPE:  # the plant's true output (NaN counts)
            report.outside_envelope += 1
        u_prev = u
        if k % 1000 == 0:
            _check_covariance(report, ctl.rls)
        _checkpoint(report, k, steps, progress, 50_000)
    _finish(report, t0, ctl.switch_times)
    report.notes = {
        "rls_rejected": ctl.rls.n_rejected,
        "rls_bounded": ctl.rls.n_bounded,
        "model_updates": ctl.n_model_updates,
        "models_rejected": ctl.n_rejected,
        "dmc_fallbacks": ctl.dmc.n_fallbacks,
        "dmc_invalid": ctl.dmc.n_invalid,
        "history_held": len(ctl.history),
    }
    return report


def soak_closed_loop(
    steps: int = 100_000,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    history_length: int | None = None,
    variant: str = "physical",
    setpoints: tuple[float, float] = SETPOINTS,
    engine: str = "python",
) -> SoakReport:
    """The ADMC cascade (``variant``: the default ``physical``, or ``force``) on the nonlinear
    quadrotor for ``steps`` samples (40 Hz), its DMC step in ``engine``.

    The vehicle starts hovering at ``setpoints[0]``, then the set-point jumps uniformly within
    ``setpoints`` (m). The contract's envelope
    :data:`ENVELOPE` starts at the ground: any sample below 0 m breaks it.
    """
    from .._validate import real
    from ..models.quadrotor import Quadrotor
    from ..sim.loops import admc_loop

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 10:
        raise ProblemError(f"steps: must be an integer >= 10, got {steps!r}")
    if not isinstance(setpoints, tuple) or len(setpoints) != 2:
        raise ProblemError(f"setpoints: expected (low, high) in m, got {setpoints!r}")
    sp_low = real("setpoints[0]", setpoints[0], low=ENVELOPE[0], high=ENVELOPE[1])
    sp_high = real("setpoints[1]", setpoints[1], low=sp_low, high=ENVELOPE[1])
    engine = _engine(engine)
    dt = 0.025
    rng = np.random.default_rng(seed)
    if variant not in ("physical", "force"):
        raise ProblemError(f"variant: expected 'physical' or 'force', got {variant!r}")
    if variant == "force":  # its supervisor's dwell and bounded history are in the contract
        ctl = admc_loop(
            dt=dt,
            variant="force",
            history_length=history_length or DEFAULT_HISTORY_LENGTH,
            engine=engine,
        )
        dwell = ctl.outer.supervisor.config.dwell
    else:  # the CUSUM enters on an alarm and leaves ``hold`` samples after the last one
        ctl = admc_loop(dt=dt, sigma_y=0.01, engine=engine)
        dwell = 1
    plant = Quadrotor()
    plant.reset(sp_low)  # hovering at the first set-point, as every scenario starts (h0)
    nominal_mass = plant.mass
    max_thrust = plant.params.max_thrust
    name = f"ADMC ({variant}) cascade on the quadrotor" + (", C step" if engine == "c" else "")
    report = SoakReport(name, steps, 0.0, dwell=dwell)
    sp, force = sp_low, 0.0
    thrust_prev = float(plant.last_applied[0])
    lowest, highest = math.inf, -math.inf
    t0 = time.perf_counter()
    for k in range(steps):
        if rng.random() < 2e-3:
            sp = float(rng.uniform(sp_low, sp_high))
        # events kept within what the rotors can hold (max thrust = 2x hover): a payload up to
        # +30 %, 15 % rotor efficiency lost, ±1 N: at worst 1.3/0.85 + 0.19 = 1.7x hover
        if rng.random() < 1e-3:
            force = float(rng.choice([0.0, 0.0, -1.0, 1.0, -0.5, 0.5]))
        if rng.random() < 2e-4:
            plant.set_mass(nominal_mass * float(rng.uniform(1.0, 1.3)))
        if rng.random() < 2e-4:
            plant.set_thrust_efficiency(float(rng.uniform(0.85, 1.0)))
        h = plant.altitude()
        y = h + float(rng.normal(0.0, 0.01))
        try:
            thrust = float(ctl.step(y, sp))
        except Exception as err:
            report.exceptions += 1
            if not report.first_exception:
                report.first_exception = f"step {k}: {type(err).__name__}: {err}"
            thrust = thrust_prev
        if not math.isfinite(thrust):
            report.non_finite_inputs += 1
            thrust = thrust_prev
        elif not (-1e-9 <= thrust <= max_thrust):
            report.outside_box += 1
        plant.step(thrust, dt, force)
        ctl.record_applied(float(plant.last_applied[0]))
        thrust_prev = thrust
        lowest, highest = min(lowest, h), max(highest, h)
        if not (ENVELOPE[0] <= h <= ENVELOPE[1]):
            report.outside_envelope += 1
        _checkpoint(report, k, steps, progress, 10_000)
    adaptation = getattr(ctl, "adaptation", None)
    _finish(report, t0, (adaptation or ctl.outer).switch_times)
    report.notes = {
        "lowest_altitude": lowest,
        "highest_altitude": highest,
        "dmc_fallbacks": getattr(ctl.outer, "dmc", ctl.outer).n_fallbacks,
    }
    if adaptation is None:
        report.notes["history_held"] = len(ctl.outer.history)
    else:
        report.notes["model_refreshes"] = adaptation.n_refresh
        report.notes["rejected_readings"] = ctl.n_faults
    return report
