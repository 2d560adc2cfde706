"""The whole closed loop in C: :func:`prepare` and :meth:`WholeRun.fly` (``simulate(engine="c")``).

:func:`admc.simulate` with ``engine="c"`` compiles the cascade (:mod:`admc.sim.c_cascade`);
when the plant also steps through its generated C (:attr:`admc.Quadrotor.step_library`: RK4,
a compiler, ``ADMC_CODEGEN`` on), :func:`prepare` answers a :class:`WholeRun` and every sample
of the run is flown by ``admc_run`` (``admc/codegen/c/admc_run.c``): the scenario's inputs,
which ``simulate`` computes before its loop, go to C as arrays, the trace comes back as
arrays, and the plant's own state arrays are the ones C integrates. ``admc_run`` repeats the
Python loop's arithmetic operation for operation, so the trace equals the per-sample engine's
(bitwise in the tests; ``compute_time`` is C's ``clock_gettime`` around the cascade step).

The pause contract: ``admc_run`` returns right after a sample whose cascade step left
``admc_cascade.request`` nonzero; :meth:`WholeRun.fly` then brings the plant object up to
date (as the per-sample loop leaves it after that sample), calls the controller's
``service()`` if it has one (the flag still set), clears the flag and resumes at the next
sample (without a ``service`` the flag is cleared and the run goes on). It also flies at most
:data:`MAX_SAMPLES_PER_CALL` samples per call (the preview block of one call).

Otherwise (a plant without generated C, CVODES, a library without ``admc_run``)
:func:`prepare` answers ``None`` and ``simulate`` runs its per-sample loop.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..codegen.binding import _field_addr
from ..estimation.vertical import FAULTS
from ..exceptions import ProblemError
from ..models.quadrotor import Quadrotor
from ..models.quadrotor.params import IZ
from ..models.quadrotor.plant import STEP_INPUT_NAMES
from .c_cascade import _DAQP_STATUS, _FALLBACK_TEXT, _MODES, _STATUS_TEXT, CADMC, CCascade

#: Samples one ``admc_run`` call flies at most (and the rows of one set-point preview block).
MAX_SAMPLES_PER_CALL = 16384

_P = ctypes.c_void_p
_I = ctypes.c_int
_F = ctypes.c_double
#: ``admc_run.h``'s ADMC_W_* and ADMC_X_Z, checked against the plant's layout.
_LAYOUT = {"u1": 0, "previous_thrust": 4, "mass": 5, "disturbance": 6}
_LAYOUT |= {"thrust_efficiency": 7, "dt": 8}
_NONFINITE, _PLANT_FAILED = 1, 2
_PER_SAMPLE: list[bool] = []


@contextmanager
def per_sample_only() -> Iterator[None]:
    """Within the block :func:`prepare` answers ``None``: ``simulate(engine="c")`` calls the C
    cascade once per sample from its Python loop, as before the whole run existed (the
    reference of the benchmark, ``admc bench codegen``)."""
    _PER_SAMPLE.append(True)
    try:
        yield
    finally:
        _PER_SAMPLE.pop()


class _IO(ctypes.Structure):
    """``admc_run_io`` (``admc_run.h``), field for field; its size is checked against C's."""

    _fields_ = [
        ("plant", _P),
        ("arg", _P),
        ("res", _P),
        ("iw", _P),
        ("work", _P),
        ("x", _P * 2),
        ("w", _P),
        ("aux", _P),
        ("phase", _I),
        ("faulty", _I),
        ("hold", _I),
        ("bare_pid", _I),
        ("has_estimator", _I),
        ("p", _I),
        ("dt", _F),
        *((name, _P) for name in ("noise", "force", "mass", "eta", "offset", "replace")),
        ("setpoint", _P),
        ("preview", _P),
        ("hold_k", _P),
        ("preview_start", ctypes.c_long),
        ("thrust_prev", _F),
        ("y_last", _F),
        ("time", _F),
        *((name, _P) for name in ("altitude", "measured", "command", "thrust_cmd", "thrust")),
        ("compute_time", _P),
        ("altitude_estimate", _P),
        ("force_estimate", _P),
        ("status", _P),
        ("fault", _P),
        ("mode", _P),
        ("effective_mass", _P),
        ("error", _I),
    ]


@lru_cache(maxsize=64)
def _admc_run(path: str) -> Any:
    """``admc_run`` of the controller library at ``path`` (``None``: it has none, or its
    ``admc_run_io`` is not :class:`_IO`)."""
    lib = ctypes.CDLL(path)
    if not hasattr(lib, "admc_run"):
        return None
    size = lib.admc_run_io_size
    size.restype, size.argtypes = ctypes.c_size_t, []
    if int(size()) != ctypes.sizeof(_IO):
        return None
    fn = lib.admc_run
    fn.restype = ctypes.c_long
    fn.argtypes = [_P, ctypes.POINTER(_IO), ctypes.c_long, ctypes.c_long]
    return fn


@lru_cache(maxsize=16)
def _plant_function(path: Path) -> tuple[int, tuple[int, int, int, int]] | None:
    """The address of ``admc_quadrotor_plant`` in the plant's library and its work sizes
    (``admc_quadrotor_plant_work``: arg, res, iw, w), or ``None``."""
    try:
        lib = ctypes.CDLL(str(path))
        fn, work = lib.admc_quadrotor_plant, lib.admc_quadrotor_plant_work
    except (OSError, AttributeError):
        return None
    sizes = [ctypes.c_longlong() for _ in range(4)]
    work.restype = ctypes.c_int
    work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
    if work(*sizes) != 0:
        return None
    a, r, iw, w = (int(s.value) for s in sizes)
    return int(ctypes.cast(fn, ctypes.c_void_p).value or 0), (max(a, 2), max(r, 2), iw, w)


def prepare(plant: Quadrotor, controller: Any) -> WholeRun | None:
    """A :class:`WholeRun` of ``controller`` (a :class:`CCascade`) on ``plant``, or ``None``
    when the run cannot be flown in C (the module docstring says when)."""
    if _PER_SAMPLE or not isinstance(controller, CCascade) or plant.step_library is None:
        return None
    if any(STEP_INPUT_NAMES[i] != name for name, i in _LAYOUT.items()) or IZ != 2:
        return None
    step = controller._c
    run = _admc_run(str(step.lib._name))
    found = _plant_function(plant.step_library)
    if run is None or found is None:
        return None
    return WholeRun(plant, controller, run, *found)


@dataclass
class Flown:
    """What :meth:`WholeRun.fly` gives :func:`admc.simulate`: the trace's columns."""

    altitude: np.ndarray
    measured: np.ndarray
    command: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    compute_time: np.ndarray
    status: tuple[str, ...]
    extra: dict[str, np.ndarray]


class WholeRun:
    """One run of a compiled cascade on a plant with generated C, flown by ``admc_run``.

    Parameters
    ----------
    plant
        The quadrotor (already reset by the caller); C integrates its own state arrays.
    controller
        The compiled cascade; its C object is the one stepped.
    run
        ``admc_run`` (ctypes).
    plant_fn, work
        The address of the generated plant function and its work sizes.
    """

    def __init__(
        self,
        plant: Quadrotor,
        controller: CCascade,
        run: Any,
        plant_fn: int,
        work: tuple[int, int, int, int],
    ) -> None:
        self.plant = plant
        self.controller = controller
        self._run = run
        step = controller._c
        self._addr = step.addr
        self._request = ctypes.c_int.from_address(_field_addr(step.lib, step.addr, "request"))
        n_arg, n_res, n_iw, n_w = work
        # the plant function's work arrays, Python's memory for the whole run
        self._arg = (_P * n_arg)()
        self._res = (_P * n_res)()
        self._iw = (ctypes.c_longlong * max(n_iw, 1))()
        self._work = (ctypes.c_double * max(n_w, 1))()
        self._plant_fn = plant_fn

    def fly(
        self,
        *,
        dt: float,
        hold: bool,
        noise: np.ndarray,
        force: np.ndarray,
        masses: np.ndarray,
        efficiencies: np.ndarray,
        faults: tuple[np.ndarray, np.ndarray, np.ndarray],
        faulty: bool,
        setpoint: np.ndarray,
        preview: Callable[[int, int], np.ndarray] | None,
    ) -> Flown:
        """Fly samples ``0 … n-1`` (``n = noise.size``) as :func:`admc.simulate`'s loop does.

        Parameters
        ----------
        dt, hold
            The sampling time; deadline ``"hold"``.
        noise, force, masses, efficiencies, faults, faulty, setpoint
            The scenario's per-sample inputs, as ``simulate`` computed them (``faults``:
            :meth:`admc.Scenario.sensor_faults`' offset, replace and hold).
        preview
            ``preview(a, b)``: the set-point preview rows of samples ``a … b-1`` (``None``:
            the scalar set-point).

        Raises
        ------
        ProblemError
            When a sample's thrust is not finite (as :meth:`admc.Quadrotor.step` raises in the
            per-sample loop; the plant is left as that loop leaves it).
        """
        plant, c = self.plant, self.controller
        n = int(noise.size)
        f64 = np.float64
        inputs = {
            "noise": np.ascontiguousarray(noise, dtype=f64),
            "force": np.ascontiguousarray(force, dtype=f64),
            "mass": np.ascontiguousarray(masses, dtype=f64),
            "eta": np.ascontiguousarray(efficiencies, dtype=f64),
            "offset": np.ascontiguousarray(faults[0], dtype=f64),
            "replace": np.ascontiguousarray(faults[1], dtype=f64),
            "setpoint": np.ascontiguousarray(setpoint, dtype=f64),
        }
        hold_k = np.ascontiguousarray(faults[2], dtype=np.uint8)
        names = ("altitude", "measured", "command", "thrust_cmd", "thrust", "compute_time")
        out = {name: np.empty(n) for name in names}
        has_kf = c.trace_fields is not None
        m = n if has_kf else 0
        est = {name: np.empty(m) for name in ("altitude_estimate", "force_estimate")}
        status = np.empty(n, dtype=np.intc)
        fault = np.empty(m, dtype=np.intc)
        has_adapt = isinstance(c, CADMC)
        mode = np.empty(n if has_adapt else 0, dtype=np.intc)
        effective_mass = np.empty(n if has_adapt else 0)
        io = _IO()
        io.plant = self._plant_fn
        io.arg, io.res = ctypes.addressof(self._arg), ctypes.addressof(self._res)
        io.iw, io.work = ctypes.addressof(self._iw), ctypes.addressof(self._work)
        xs, w = plant._xs, plant._w
        io.x[0], io.x[1] = xs[0].ctypes.data, xs[1].ctypes.data
        io.w, io.aux = w.ctypes.data, plant._aux.ctypes.data
        io.phase = plant._phase
        io.faulty, io.hold, io.bare_pid, io.has_estimator = faulty, hold, c._bare_pid, has_kf
        horizon = int(c.p) if preview is not None and c.p else 0
        io.p, io.dt = horizon, dt
        for name, arr in inputs.items():
            setattr(io, name, arr.ctypes.data)
        io.hold_k = hold_k.ctypes.data
        io.thrust_prev, io.y_last, io.time = plant.last_thrust, float("nan"), plant.time
        for name, arr in (*out.items(), *est.items()):
            setattr(io, name, arr.ctypes.data)
        io.status, io.fault = status.ctypes.data, fault.ctypes.data
        io.mode, io.effective_mass = mode.ctypes.data, effective_mass.ctypes.data
        keep: Any = None
        k = 0
        while k < n and not io.error:
            end = min(n, k + MAX_SAMPLES_PER_CALL)
            if horizon and preview is not None:
                keep = np.ascontiguousarray(preview(k, end), dtype=f64)
                io.preview, io.preview_start = keep.ctypes.data, k
            while k < end and not io.error:
                k += int(self._run(self._addr, ctypes.byref(io), k, end))
                if self._request.value:
                    service = getattr(c, "service", None)
                    if service is not None:
                        self._write_back(io, k, inputs["force"])  # the plant as of now
                        service()
                    self._request.value = 0
        self._write_back(io, k, inputs["force"])
        if io.error == _NONFINITE:
            u = float(out["thrust_cmd"][k])
            raise ProblemError(f"u_cmd: contains non-finite values {[u, 0.0, 0.0, 0.0]}")
        if io.error:
            raise ProblemError(f"plant: the generated step failed at sample {k}")
        extra: dict[str, np.ndarray] = {}
        if has_kf:
            codes = np.unique(fault)
            width = max((len(FAULTS[i]) for i in codes.tolist()), default=1)
            extra = {
                "altitude_estimate": est["altitude_estimate"],
                "force_estimate": est["force_estimate"],
                "sensor_fault": np.array(FAULTS)[fault].astype(f"<U{width}"),
            }
        if has_adapt:  # CADMC.trace_fields' columns
            used = np.unique(mode).tolist()
            width = max((len(_MODES[i]) for i in used), default=1)
            extra["mode"] = np.array(_MODES)[mode].astype(f"<U{width}")
            extra["effective_mass"] = effective_mass
        return Flown(**out, status=status_texts(status), extra=extra)

    def _write_back(self, io: _IO, k: int, force: np.ndarray) -> None:
        """The plant as the per-sample loop leaves it after ``k`` samples (its state arrays
        are already C's: the phase, the clock, the mass, the efficiency and the force)."""
        plant = self.plant
        plant._phase = int(io.phase)
        plant._x = plant._xs[plant._phase]
        plant.set_mass(float(plant._w[5]))
        plant.set_thrust_efficiency(float(plant._w[7]))
        if k > 0:
            plant.time = float(io.time)
            plant.last_disturbance = float(force[k - 1])
            plant._torques = False


def status_text(code: int) -> str:
    """The string :attr:`CCascade.last_status` gives for ``admc_run_status``'s ``code``."""
    if code == 0:
        return "ok"
    if code >= 1000:
        return _FALLBACK_TEXT[code - 1000]
    if code == 1:
        return "fast_path"
    if code < 50:
        return _STATUS_TEXT[code - 10]
    return _DAQP_STATUS.get(code - 100, "error")


def status_texts(codes: np.ndarray) -> tuple[str, ...]:
    """:func:`status_text` of every sample (each distinct code translated once)."""
    distinct, where = np.unique(codes, return_inverse=True)
    texts = np.array([status_text(int(v)) for v in distinct.tolist()], dtype=object)
    return tuple(texts[where].tolist())
