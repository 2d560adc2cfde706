"""The binding of the compiled controller: :class:`CDMCStep` and :class:`CCascadeStep`.

Configuration and state go through ctypes; the per-sample step through a small CPython
extension (``c/admc_pyfast.c``) when it builds, else cffi's ABI mode, else ctypes
(:func:`admc.codegen.call_path.fast_step`, ``call_path``).

Knows only arrays and numbers (the controllers above this layer hand their configuration
over as a :class:`DMCData`, :class:`PIDData`, :class:`KalmanData`, :class:`AdaptData`); one
object owns one C
controller whose memory Python allocates (a ctypes array): the C code allocates nothing.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import fit_preview
from ..exceptions import ProblemError
from . import call_path
from .build import Sizes
from .call_path import fast_step

_D = ctypes.POINTER(ctypes.c_double)
#: Field order of ``admc_dmc_offsets``.
_FIELDS = (
    "u_prev",
    "n_steps",
    "n_solves",
    "n_fast_path",
    "n_fallbacks",
    "n_invalid",
    "last_status",
    "last_exitflag",
    "last_fallback",
    "last_fast_path",
    "last_iterations",
    "y0",
    "plan",
    "d",
    "arena_used",
    "arena_failed",
    "model_ok",
    "started",
)


@dataclass(frozen=True, eq=False)
class DMCData:
    """Everything ``admc_dmc_configure`` loads (float64 arrays, row-major).

    ``flags``: bounded | fast_path<<1 | has_aux<<2 | aux_rate<<3 | has_sd<<4 | has_sdz<<5 |
    prefix<<6; ``scal`` and ``daqp`` as documented in ``admc_dmc.h``.
    """

    sizes: Sizes
    flags: int
    scal: np.ndarray
    daqp: np.ndarray
    A: np.ndarray
    g: np.ndarray | None
    sd: np.ndarray | None
    sdz: np.ndarray | None
    s_ext: np.ndarray
    H: np.ndarray
    neg_Gt: np.ndarray
    P: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True, eq=False)
class PIDData:
    """``admc_pid_configure``'s 12 numbers (``admc_cascade.h``)."""

    gains: np.ndarray


@dataclass(frozen=True, eq=False)
class KalmanData:
    """``admc_kalman_configure``'s 27 numbers (``admc_cascade.h``)."""

    values: np.ndarray


@dataclass(frozen=True, eq=False)
class AdaptData:
    """``admc_adapt_configure``'s 48 numbers (``admc_adapt.h``): the default ADMC's adaptation."""

    values: np.ndarray


#: Field order of ``admc_adapt_offsets`` (``admc_adapt.c``).
_ADAPT_FIELDS = (
    "mode",
    "model_mass",
    "theta",
    "requested_mass",
    "pending",
    "n_refresh",
    "n_refresh_rejected",
    "switch_k",
    "switch_mode",
    "n_switches",
    "n_switches_total",
    "n_switches_lost",
    "force_ff",
    "me_n",
    "trace",
    "g_pos",
    "g_neg",
    "pending_kind",
    "requested_sigma",
    "requested_rate",
    "design_sigma",
    "n_redesign",
    "nz_mean",
)
#: ``ADMC_SWITCHES``: the switches the C adaptation keeps until Python reads them.
ADAPT_SWITCHES = 64


@lru_cache(maxsize=64)
def load(path: Path) -> ctypes.CDLL:
    """The library at ``path`` with its prototypes declared."""
    lib = ctypes.CDLL(str(path))
    v, i, d = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
    protos: dict[str, tuple[object, list[object]]] = {
        "admc_dmc_size": (ctypes.c_size_t, []),
        "admc_cascade_size": (ctypes.c_size_t, []),
        "admc_dmc_sizes": (i, [ctypes.POINTER(ctypes.c_int), i]),
        "admc_dmc_offsets": (i, [ctypes.POINTER(ctypes.c_long), i]),
        "admc_dmc_configure": (i, [v, i, _D, _D, _D, _D, _D, _D, _D, _D, _D, _D, _D, _D]),
        "admc_dmc_set_model": (i, [v, _D, _D, _D, _D, i]),
        "admc_dmc_reset": (None, [v, i, d, d]),
        "admc_dmc_step": (d, [v, d, _D, i]),
        "admc_dmc_feed_forward": (None, [v, d]),
        "admc_dmc_record_output": (None, [v, d]),
        "admc_dmc_record_applied": (None, [v, d]),
        "admc_dmc_add_known_input": (None, [v, d]),
        "admc_dmc_shift_origin": (None, [v, d]),
        "admc_dmc_set_alpha": (None, [v, d]),
        "admc_dmc_set_output_scale": (i, [v, d]),
        "admc_pid_configure": (None, [v, _D]),
        "admc_pid_reset": (None, [v]),
        "admc_pid_step": (d, [v, d, d]),
        "admc_pid_record_applied": (None, [v, d]),
        "admc_kalman_configure": (None, [v, _D]),
        "admc_kalman_reset": (None, [v, i, d]),
        "admc_kalman_update": (d, [v, d]),
        "admc_kalman_record_applied": (None, [v, d]),
        "admc_cascade_configure": (None, [v, i, i, i]),
        "admc_cascade_step": (d, [v, d, _D, i]),
        "admc_cascade_record_applied": (None, [v, d]),
        "admc_cascade_adapt_configure": (None, [v, _D]),
        "admc_filter_riccati": (i, [_D, _D, d, _D]),
        "admc_adapt_design": (i, [v, d, d, d, v]),
        "admc_adapt_offsets": (i, [ctypes.POINTER(ctypes.c_long), i]),
        "admc_adapt_trusted": (i, [v]),
    }
    for name, (res, args) in protos.items():
        f = getattr(lib, name)
        f.restype = res
        f.argtypes = args
    return lib


def _ptr(a: np.ndarray | None) -> object:
    if a is None:
        return None
    return a.ctypes.data_as(_D)


def _c(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else np.ascontiguousarray(a, dtype=np.float64)


class _Memory:
    """8-byte aligned memory owned by Python for one C object."""

    def __init__(self, nbytes: int) -> None:
        self.buf = (ctypes.c_double * (nbytes // 8 + 2))()
        self.addr = ctypes.addressof(self.buf)


class CDMCStep:
    """One C DMC (``admc_dmc``) in memory owned by this object.

    ``call_path``: how :meth:`step` reaches the C function, ``"cpython"`` (the extension),
    ``"cffi"`` or ``"ctypes"`` (:func:`admc.codegen.call_path.fast_step`).

    Parameters
    ----------
    path
        The compiled library (:func:`admc.codegen.build.library`).
    data
        The configuration and the prepared model.
    base
        The address of the ``admc_dmc`` inside a larger C object (a cascade), or ``None`` to
        allocate a stand-alone one.
    """

    call_path = "ctypes"

    def __init__(self, path: Path, data: DMCData, base: int | None = None, keep: object = None):
        lib = load(path)
        self.lib = lib
        self.sizes = data.sizes
        got = (ctypes.c_int * 7)()
        lib.admc_dmc_sizes(got, 7)
        want = (data.sizes.p, data.sizes.c, data.sizes.m, data.sizes.nz, data.sizes.hz)
        if tuple(got[:5]) != want or got[5] != data.sizes.nrows:
            raise ProblemError(f"engine: library built for sizes {tuple(got)}, need {want}")
        if base is None:
            self._mem: object = _Memory(int(lib.admc_dmc_size()))
            base = self._mem.addr
        else:
            self._mem = keep
        self.addr = base
        self._data = data  # keeps the configuration arrays alive for the call below
        arrays = [
            _c(a)
            for a in (
                *(data.scal, data.daqp, data.A, data.g, data.sd, data.sdz, data.s_ext),
                *(data.H, data.neg_Gt, data.P, data.lower, data.upper),
            )
        ]
        self.setup_flag = int(lib.admc_dmc_configure(base, data.flags, *map(_ptr, arrays)))
        off = (ctypes.c_long * len(_FIELDS))()
        lib.admc_dmc_offsets(off, len(_FIELDS))
        o = dict(zip(_FIELDS, off, strict=True))
        self._u_prev = ctypes.c_double.from_address(base + o["u_prev"])
        self._d = ctypes.c_double.from_address(base + o["d"])
        self._longs = {
            k: ctypes.c_long.from_address(base + o[k])
            for k in ("n_steps", "n_solves", "n_fast_path", "n_fallbacks", "n_invalid")
        }
        self._ints = {
            k: ctypes.c_int.from_address(base + o[k])
            for k in (
                "last_status",
                "last_exitflag",
                "last_fallback",
                "last_fast_path",
                "last_iterations",
                "model_ok",
                "started",
            )
        }
        self._arena = (
            ctypes.c_size_t.from_address(base + o["arena_used"]),
            ctypes.c_size_t.from_address(base + o["arena_failed"]),
        )
        m, c, p = data.sizes.m, data.sizes.c, data.sizes.p
        self.y0 = np.ctypeslib.as_array((ctypes.c_double * m).from_address(base + o["y0"]))
        self.plan_view = np.ctypeslib.as_array((ctypes.c_double * c).from_address(base + o["plan"]))
        self._sp1 = (ctypes.c_double * 1)()
        self._spp = (ctypes.c_double * p)()
        self._spp_view = np.ctypeslib.as_array(self._spp)
        self._step = lib.admc_dmc_step
        self.p = p
        self.step = fast_step(self, self._step, base)  # type: ignore[method-assign]

    # -- the per-sample calls ----------------------------------------------------------------
    def step(self, y: float, setpoint: object) -> float:
        """``admc_dmc_step``: a scalar or ``p`` set-points (checked as :meth:`admc.DMC.step`).

        Replaced per object by :func:`admc.codegen.call_path.fast_step` (the same, with its
        lookups bound)."""
        if self.setpoint(setpoint) is None:
            return float(self._step(self.addr, y, self._sp1, 1))
        return float(self._step(self.addr, y, self._spp, self.p))

    def setpoint(self, setpoint: object) -> int | None:
        """Put ``setpoint`` into the call buffers: ``None`` for a scalar, else ``p``."""
        tp = type(setpoint)
        if tp is float or tp is int or tp is np.float64 or tp is bool or tp is np.float32:
            self._sp1[0] = float(setpoint)  # type: ignore[arg-type]
            return None
        arr = np.asarray(setpoint, dtype=np.float64)
        if arr.ndim == 0:
            self._sp1[0] = float(arr)
            return None
        self._spp_view[:] = fit_preview(arr, self.p)
        return self.p

    def reset(self, y: float | None, u: float) -> None:
        """``admc_dmc_reset``."""
        self.lib.admc_dmc_reset(self.addr, 0 if y is None else 1, 0.0 if y is None else y, u)

    def set_model(
        self, s_ext: np.ndarray, H: np.ndarray, neg_Gt: np.ndarray, P: np.ndarray, repredict: bool
    ) -> int:
        """``admc_dmc_set_model``: DAQP's flag for the Hessian update (< 0: refused)."""
        arrays = [_c(a) for a in (s_ext, H, neg_Gt, P)]
        return int(self.lib.admc_dmc_set_model(self.addr, *map(_ptr, arrays), int(repredict)))

    def feed_forward(self, d: float) -> None:
        self.lib.admc_dmc_feed_forward(self.addr, d)

    def record_output(self, z: float) -> None:
        self.lib.admc_dmc_record_output(self.addr, z)

    def record_applied(self, u: float) -> None:
        self.lib.admc_dmc_record_applied(self.addr, u)

    def add_known_input(self, delta: float) -> None:
        self.lib.admc_dmc_add_known_input(self.addr, delta)

    def shift_origin(self, delta: float) -> None:
        self.lib.admc_dmc_shift_origin(self.addr, delta)

    def set_alpha(self, alpha: float) -> None:
        self.lib.admc_dmc_set_alpha(self.addr, alpha)

    def set_output_scale(self, scale: float) -> int:
        """``admc_dmc_set_output_scale``: DAQP's flag (< 0: refused, the old rows kept)."""
        return int(self.lib.admc_dmc_set_output_scale(self.addr, scale))

    # -- state ---------------------------------------------------------------------------------
    @property
    def u_prev(self) -> float:
        return float(self._u_prev.value)

    @property
    def disturbance(self) -> float:
        return float(self._d.value)

    def count(self, name: str) -> int:
        """One of ``n_steps``, ``n_solves``, ``n_fast_path``, ``n_fallbacks``, ``n_invalid``."""
        return int(self._longs[name].value)

    def flag(self, name: str) -> int:
        """``last_status``, ``last_exitflag``, ``last_fallback``, ``last_fast_path``,
        ``last_iterations``, ``model_ok``, ``started``."""
        return int(self._ints[name].value)

    @property
    def arena(self) -> tuple[int, int]:
        """DAQP's static arena: bytes in use and requests that did not fit."""
        return int(self._arena[0].value), int(self._arena[1].value)


class CCascadeStep:
    """One C cascade (``admc_cascade``): the DMC, the PID and the Kalman filter in one object.

    Parameters
    ----------
    path
        The compiled library.
    dmc, pid, kalman
        The parts' data; ``dmc`` and ``kalman`` may be ``None`` (no outer controller, the raw
        sensor).
    filter_pid
        ``admc_cascade_configure``'s flags: 1 if the PID acts on the estimate, | 2 if the
        outer controller is conditioned on the PID's saturation (as
        :class:`admc.sim.cascade.Cascade`'s ``filter_pid`` and ``condition``).
    adapt
        The default ADMC's adaptation (needs ``kalman``), or ``None``.
    """

    def __init__(
        self,
        path: Path,
        dmc: DMCData | None,
        pid: PIDData,
        kalman: KalmanData | None,
        filter_pid: int,
        adapt: AdaptData | None = None,
    ) -> None:
        lib = load(path)
        self.lib = lib
        self._mem = _Memory(int(lib.admc_cascade_size()))
        base = self._mem.addr
        self.addr = base
        # admc_cascade = {admc_dmc dmc; admc_pid pid; admc_kalman kf; ...}: the parts'
        # addresses from the C struct (offsets are not assumed)
        self.dmc: CDMCStep | None = None
        if dmc is not None:
            self.dmc = CDMCStep(path, dmc, base, self._mem)
        self._pid_addr = _field_addr(lib, base, "pid")
        self._kf_addr = _field_addr(lib, base, "kf")
        self._gains = _c(pid.gains)
        lib.admc_pid_configure(self._pid_addr, _ptr(self._gains))
        if kalman is not None:
            self._kv = _c(kalman.values)
            lib.admc_kalman_configure(self._kf_addr, _ptr(self._kv))
        lib.admc_cascade_configure(base, int(dmc is not None), int(kalman is not None), filter_pid)
        self.adapt: dict[str, Any] | None = None
        if adapt is not None:
            if kalman is None:
                raise ProblemError("adapt: the adaptation needs the Kalman filter (kalman)")
            self._av = _c(adapt.values)
            lib.admc_cascade_adapt_configure(base, _ptr(self._av))
            self.adapt = _adapt_fields(lib, _field_addr(lib, base, "adapt"))
        self._step = lib.admc_cascade_step
        self._record = lib.admc_cascade_record_applied
        if self.dmc is not None:
            self.step = fast_step(self.dmc, self._step, base)  # type: ignore[method-assign]
        record, addr = self._record, base
        found = call_path.cffi_functions(str(path))
        if found is not None:
            record, addr = found[1].admc_cascade_record_applied, found[0].cast("void *", base)

        def record_applied(thrust: float) -> None:
            record(addr, thrust)

        self.record_applied = record_applied  # type: ignore[method-assign]

    @property
    def call_path(self) -> str:
        """How :meth:`step` reaches the C function (``"cpython"``, ``"cffi"``, ``"ctypes"``;
        a cascade without a DMC steps through ctypes)."""
        return self.dmc.call_path if self.dmc is not None else "ctypes"

    def step(self, y: float, setpoint: object) -> float:
        """``admc_cascade_step`` (a cascade with a DMC binds
        :func:`admc.codegen.call_path.fast_step` instead)."""
        buf = (ctypes.c_double * 1)(float(setpoint))  # type: ignore[arg-type]
        return float(self._step(self.addr, y, buf, 1))

    def record_applied(self, thrust: float) -> None:
        """``admc_cascade_record_applied``."""
        self._record(self.addr, thrust)

    def served_step(self, service: Any) -> Any:
        """``step(y, setpoint)`` that calls ``service()`` right after a sample that left the
        cascade's ``request`` set (one Python frame: the check is inlined in the bound step)."""
        request = _field_addr(self.lib, self.addr, "request")
        if self.dmc is not None:
            return fast_step(self.dmc, self._step, self.addr, (request, service))
        flag, plain = ctypes.c_int.from_address(request), self.step

        def step(y: float, setpoint: object) -> float:
            u = plain(y, setpoint)
            if flag.value:
                service()
            return u

        return step

    def design(self, mass: float, sigma_y: float, force_rate: float) -> np.ndarray | None:
        """``admc_adapt_design`` with this cascade's adaptation: the filter it would refresh
        to, as ``admc_kalman_configure``'s first 24 numbers (A, B, K, K_fast, thresholds,
        scales, the smoothing factor, which a design keeps, left 0, and the hover thrust), or
        ``None`` where it refuses. For tests and inspection; the step calls it itself."""
        out = _Memory(int(self.lib.admc_cascade_size()))  # larger than an admc_kalman
        f = self.lib.admc_adapt_design
        adapt = _field_addr(self.lib, self.addr, "adapt")
        if f(adapt, float(mass), float(sigma_y), float(force_rate), out.addr) != 0:
            return None
        # admc_kalman starts with these doubles (admc_cascade.h): A[9], B[3], K[2][3],
        # threshold[2], scale[2], smooth, hover
        return np.array((ctypes.c_double * 24).from_address(out.addr))

    def trusted(self) -> bool:
        """``admc_adapt_trusted``: the effective mass estimate is usable."""
        return bool(self.lib.admc_adapt_trusted(_field_addr(self.lib, self.addr, "adapt")))


def _adapt_fields(lib: ctypes.CDLL, base: int) -> dict[str, Any]:
    """The adaptation's fields as ctypes views at ``base`` (an ``admc_adapt``)."""
    off = (ctypes.c_long * len(_ADAPT_FIELDS))()
    got = int(lib.admc_adapt_offsets(off, len(_ADAPT_FIELDS)))
    if got != len(_ADAPT_FIELDS):
        raise ProblemError(f"adapt: the library knows {got} fields, need {len(_ADAPT_FIELDS)}")
    o = dict(zip(_ADAPT_FIELDS, off, strict=True))
    kinds: dict[str, Any] = {
        "mode": ctypes.c_int,
        "pending": ctypes.c_int,
        "pending_kind": ctypes.c_int,
        "n_switches": ctypes.c_int,
        "switch_k": ctypes.c_long * ADAPT_SWITCHES,
        "switch_mode": ctypes.c_int * ADAPT_SWITCHES,
    }
    longs = ("n_refresh", "n_refresh_rejected", "n_switches_total")
    kinds |= dict.fromkeys((*longs, "n_switches_lost", "me_n", "n_redesign"), ctypes.c_long)
    return {
        name: kinds.get(name, ctypes.c_double).from_address(base + o[name])
        for name in _ADAPT_FIELDS
    }


def _field_addr(lib: ctypes.CDLL, base: int, name: str) -> int:
    """The address of a part of an ``admc_cascade``: ``admc_cascade_parts`` gives offsets."""
    f = lib.admc_cascade_parts
    f.restype = ctypes.c_long
    f.argtypes = [ctypes.c_int]
    return base + int(f(_PARTS[name]))


#: ``admc_cascade_parts``' numbering.
_PARTS = {
    "pid": 0,
    "kf": 1,
    "n_faults": 2,
    "last_command": 3,
    "x": 4,
    "fault": 5,
    "request": 8,
    "adapt": 9,
}
