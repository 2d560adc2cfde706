"""Closed-loop simulation of a controller on the nonlinear quadrotor: :func:`simulate`."""

from __future__ import annotations

import gc
import math
import time
from typing import Any, Literal

import numpy as np

from .._validate import boolean, choice, instance, real
from ..exceptions import InputTypeError, ProblemError
from ..models.quadrotor import Quadrotor
from .scenarios import Scenario
from .trace import Trace

#: The longest run :func:`simulate` accepts (samples): about a day at 1 kHz.
MAX_SAMPLES = 10**8


def simulate(  # ~150 lines: the sample loop stays in one frame (locals, no calls per sample)
    plant: Quadrotor,
    controller: Any,
    scenario: Scenario,
    dt: float = 0.025,
    t_end: float | None = None,
    seed: int | None = None,
    *,
    preview: bool | None = None,
    deadline: Literal["flag", "hold"] = "flag",
    name: str | None = None,
    engine: Literal["python", "c"] = "python",
) -> Trace:
    """Run ``controller`` against ``plant`` through ``scenario`` and record everything.

    Each sample :math:`k` (time :math:`t = k\\,dt`): the mass and rotor efficiency of the
    scenario are set, the altitude is measured (plus seeded Gaussian noise),
    ``controller.step(y, sp)`` returns the thrust (timed), the plant applies its motor limits
    and integrates one step under the scenario's disturbance force (step plus gust), and the
    applied thrust is handed back through ``controller.record_applied`` if it has one.

    Parameters
    ----------
    plant
        The quadrotor; it is reset to hover at ``scenario.h0`` first.
    controller
        Anything with ``step(y, setpoint) -> thrust``: :class:`admc.models.pid.PID`,
        :class:`admc.sim.loops.Cascade` (DMC or ADMC on the PID's altitude command).
    scenario
        A :class:`admc.Scenario` (see :data:`admc.SCENARIOS`).
    dt
        Sampling time of the controller and step of the integrator (s).
    t_end
        Duration (default: the scenario's).
    seed
        Seed of the random inputs. The measurement noise is drawn from
        ``numpy.random.default_rng(seed)``, exactly as before gusts existed; the gust
        (:meth:`admc.Scenario.gust_force`) from an independent stream, the first child of
        ``numpy.random.SeedSequence(seed).spawn``, so adding a gust leaves the noise unchanged.
    preview
        Give controllers that have a prediction horizon ``p`` the set-point over the next
        ``p`` samples (eq. 19's :math:`y^{sp}(k+1 \\dots k+p)`) instead of the current value.
        ``None`` (default): preview whenever the controller has a horizon — the scenario knows
        its reference, as a flight plan does (docs/adaptive.md, "Set-point preview");
        ``False``: the current set-point only, as the paper's Figs 7-8.
    deadline
        ``"flag"`` only marks samples whose compute time exceeded ``dt``; ``"hold"`` also makes
        the plant keep, for a late sample, the command computed at the sample before (as a
        real-time loop whose output register still holds the last value); the late command
        itself is superseded by the next sample's unless that one is late too.
    engine
        ``"python"`` (default) steps ``controller`` itself; ``"c"`` runs a fresh copy of its
        configuration as one compiled call per sample (:func:`admc.sim.c_cascade.compile_cascade`:
        a :class:`Cascade` of a DAQP DMC, the PID and the Kalman filter, the default ADMC with
        its adaptation, or a PID; equal to the Python step to rounding, docs/codegen.md); the
        object passed is then not stepped. When the plant also has its generated C step
        (:attr:`Quadrotor.step_library`), the whole run is flown in C (:mod:`admc.sim.c_run`:
        the same trace, bitwise, as calling the C cascade once per sample from this loop,
        which is what runs otherwise).
        A part with no C path raises :class:`admc.codegen.exceptions.ExportError` before the
        run; without a C compiler one warning line says so and the Python controller runs.

    Notes
    -----
    The loop runs with Python's cyclic garbage collector paused (re-enabled after), as a
    real-time loop would: a collection pause is not the controller's compute time, and the
    deadline statistics of the sampling-time case would otherwise measure the collector.
    Reference counting still frees every per-sample object.
    """
    dt, n, preview = _checked(plant, controller, scenario, dt, t_end, seed, preview, deadline, name)
    choice("engine", engine, ("python", "c"))
    whole = None
    if engine == "c":
        from .c_cascade import compile_cascade
        from .c_run import prepare

        compiled = compile_cascade(controller)  # ExportError before the run
        if compiled is not None:
            controller = compiled
            whole = prepare(plant, controller)  # None: the per-sample loop below
    seeds = np.random.SeedSequence(seed)
    rng = np.random.default_rng(seeds)  # the same stream as default_rng(seed)
    gust_rng = np.random.default_rng(seeds.spawn(1)[0])
    plant.reset(scenario.h0)
    nominal_mass = plant.params.mass
    horizon = getattr(controller, "p", None) if preview else None

    t = np.arange(n) * dt
    noise = rng.normal(0.0, scenario.noise_std, n) if scenario.noise_std > 0 else np.zeros(n)
    gust = scenario.gust_force(n, dt, gust_rng)
    # the scenario's profiles, sample by sample, before the loop (bitwise the values the loop
    # used to ask for at each t[k]: Scenario.setpoints, profiles); the loop then only reads
    # lists and writes arrays
    setpoint_a = scenario.setpoints(t)
    force, mass_a, eta_a = scenario.profiles(t, nominal_mass)
    force = force + gust
    fault_offset, fault_replace, fault_hold = scenario.sensor_faults(t)
    faulty = scenario.sensor_fault != "none"
    status: Any
    extra: dict[str, Any]
    if whole is not None:  # the whole run in C (admc.sim.c_run), the same arithmetic
        flown = whole.fly(
            dt=dt,
            hold=deadline == "hold",
            noise=noise,
            force=force,
            masses=mass_a,
            efficiencies=eta_a,
            faults=(fault_offset, fault_replace, fault_hold),
            faulty=faulty,
            setpoint=setpoint_a,
            preview=(lambda a, b: _preview(scenario, t[a:b], dt, horizon)) if horizon else None,
        )
        altitude, reading, command = flown.altitude, flown.measured, flown.command
        thrust_cmd, thrust_applied = flown.thrust_cmd, flown.thrust
        compute_time, status, extra = flown.compute_time, flown.status, flown.extra
    else:  # the per-sample loop: Python controllers, a plant without generated C
        setpoint, masses, efficiencies = setpoint_a.tolist(), mass_a.tolist(), eta_a.tolist()
        noise_k, force_k = noise.tolist(), force.tolist()
        offset_k, replace_k, hold_k = (
            a.tolist() for a in (fault_offset, fault_replace, fault_hold)
        )
        reading = np.empty(n)
        y_last = math.nan
        altitude = np.empty(n)
        command = np.empty(n)
        thrust_cmd = np.empty(n)
        thrust_applied = np.empty(n)
        compute_time = np.empty(n)
        status = []
        extra = {}
        record = getattr(controller, "record_applied", None)
        fields = getattr(controller, "trace_fields", None)
        control_step = controller.step
        plant_step = plant.step
        clock = time.perf_counter
        hold = deadline == "hold"
        thrust_prev = plant.last_thrust
        mass, eta = plant.mass, plant.thrust_efficiency
        block_start = block_end = 0
        block = np.empty((0, 0))
        # the cyclic garbage collector is paused for the loop, as a real-time loop would run:
        # its pauses (up to milliseconds once the trace holds many objects) are not the
        # controller's compute time; reference counting frees everything meanwhile
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            for k in range(n):
                if masses[k] != mass:
                    mass = masses[k]
                    plant.set_mass(mass)
                if efficiencies[k] != eta:
                    eta = efficiencies[k]
                    plant.set_thrust_efficiency(eta)
                h = plant.altitude()
                y = h + noise_k[k]
                if faulty:  # the altimeter's fault (Scenario.sensor_faults)
                    if hold_k[k]:
                        y = y_last
                    else:
                        if replace_k[k] == replace_k[k]:  # not NaN: the reading is replaced
                            y = replace_k[k]
                        else:
                            y += offset_k[k]
                        y_last = y
                reading[k] = y
                sp: Any = setpoint[k]
                if horizon:
                    if k >= block_end:
                        block_start, block_end = k, min(n, k + _PREVIEW_BLOCK)
                        block = _preview(scenario, t[block_start:block_end], dt, horizon)
                    sp = block[k - block_start]
                t0 = clock()
                thrust = float(control_step(y, sp))
                elapsed = clock() - t0
                # "hold": a late sample leaves the previous command on the motors
                plant_step(thrust_prev if (hold and elapsed > dt) else thrust, dt, force_k[k])
                applied = plant.last_thrust
                if record is not None:
                    record(applied)
                thrust_prev = thrust
                altitude[k] = h
                command[k] = getattr(controller, "last_command", thrust)
                thrust_cmd[k] = thrust
                thrust_applied[k] = applied
                compute_time[k] = elapsed
                status.append(str(getattr(controller, "last_status", "ok")))
                if fields is not None:
                    for key, value in fields().items():
                        extra.setdefault(key, []).append(value)
        finally:
            if gc_was_enabled:
                gc.enable()

    cols = {
        "altitude": altitude,
        "measured": reading,  # the y the controller saw: altitude + noise, and any fault
        "setpoint": setpoint_a,
        "command": command,
        "thrust_cmd": thrust_cmd,
        "thrust": thrust_applied,
        "disturbance": force,
        "noise": noise,
        "mass": mass_a,
        "thrust_efficiency": eta_a,
        "compute_time": compute_time,
    }
    miss = compute_time > dt
    label = name or getattr(controller, "name", type(controller).__name__)
    return Trace(
        name=scenario.name,
        controller=str(label),
        dt=dt,
        t=t,
        deadline_miss=miss,
        status=tuple(status),
        extra={k: np.asarray(v) for k, v in extra.items()},
        info={"seed": seed, "preview": preview, "deadline": deadline, "scenario": scenario},
        **cols,
    )


#: Samples whose set-point preview :func:`_preview` computes at once.
_PREVIEW_BLOCK = 2048


def _preview(scenario: Scenario, t: np.ndarray, dt: float, horizon: int) -> np.ndarray:
    """``scenario.setpoint(t[k] + i * dt)`` for ``i = 1 … horizon``, one row per sample.

    The times are the same floats the loop used to form one by one (``t[k] + i * dt``: the
    same two roundings elementwise), and :meth:`Scenario.setpoints` gives bitwise the scalar
    set-points (a sinusoid: once per distinct time, most are shared by neighbouring rows), so
    the rows are bitwise the arrays built per sample.
    """
    return scenario.setpoints(t[:, None] + (np.arange(1, horizon + 1) * dt)[None, :])


def _checked(
    plant: Any,
    controller: Any,
    scenario: Any,
    dt: float,
    t_end: float | None,
    seed: int | None,
    preview: bool | None,
    deadline: str,
    name: str | None,
) -> tuple[float, int, bool]:
    """:func:`simulate`'s arguments checked before the run: ``(dt, samples, preview)``."""
    instance("plant", plant, Quadrotor, "an admc.Quadrotor")
    instance("scenario", scenario, Scenario, "an admc.Scenario")
    dt = real("dt", dt, low=0.0, low_open=True)
    duration = scenario.t_end if t_end is None else real("t_end", t_end, low=0.0, low_open=True)
    choice("deadline", deadline, ("flag", "hold"))
    if preview is None:
        preview = getattr(controller, "p", None) is not None
    preview = boolean("preview", preview)
    if name is not None:
        instance("name", name, str, "a str or None")
    if not callable(getattr(controller, "step", None)):
        raise InputTypeError("controller: needs a step(y, setpoint) method")
    ratio = duration / dt  # both finite and > 0; the ratio may still overflow
    if not (math.isfinite(ratio) and 0.5 <= ratio < MAX_SAMPLES + 0.5):
        raise ProblemError(f"dt: t_end / dt = {ratio:.3g} samples; need 1 to {MAX_SAMPLES:.0e}")
    n = round(ratio)
    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0
    ):
        raise ProblemError(f"seed: must be None or an integer >= 0, got {seed!r}")
    return dt, n, preview
