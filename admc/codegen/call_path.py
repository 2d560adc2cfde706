"""How a Python call reaches the compiled step: :func:`fast_step` binds one controller's
``step(y, setpoint)`` through the first available call path of :data:`CALL_PATHS` — the
CPython extension (``c/admc_pyfast.c``, built by :func:`admc.codegen.build.fast_extension`),
cffi's ABI mode, ctypes — with every lookup bound; :func:`using` narrows the choice (the
benchmark compares the paths). The same C function, buffers and branches on every path.
"""

from __future__ import annotations

import ctypes
import importlib.util
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import numpy as np

from .build import fast_extension, record_fast_failure


@lru_cache(maxsize=64)
def cffi_functions(path: str) -> Any:
    """The per-sample functions through cffi's ABI mode when cffi is installed (measured ~30 %
    less call overhead than ctypes here), else ``None`` (ctypes does everything)."""
    try:
        import cffi
    except ImportError:
        return None
    ffi = cffi.FFI()
    ffi.cdef(
        "double admc_dmc_step(void *s, double y, const double *sp, int n);"
        "double admc_cascade_step(void *c, double y, const double *sp, int n);"
        "void admc_cascade_record_applied(void *c, double thrust);"
    )
    return ffi, ffi.dlopen(path)


#: The ways :func:`fast_step` may call the C step, in order of preference: the CPython
#: extension (``c/admc_pyfast.c``, :func:`admc.codegen.build.fast_extension`), cffi's ABI mode,
#: ctypes. :func:`using` narrows it (the benchmark compares them).
CALL_PATHS: tuple[str, ...] = ("cpython", "cffi", "ctypes")
_paths: list[tuple[str, ...]] = [CALL_PATHS]


@contextmanager
def using(*paths: str) -> Iterator[None]:
    """Within the block, controllers built bind their step through the first available of
    ``paths`` (a subset of :data:`CALL_PATHS`; ctypes is always available)."""
    unknown = set(paths) - set(CALL_PATHS)
    if unknown or not paths:
        raise ValueError(f"using: call paths are {CALL_PATHS}, got {paths}")
    _paths.append(paths)
    try:
        yield
    finally:
        _paths.pop()


@lru_cache(maxsize=8)
def _import_pyfast(path: str) -> Any:
    spec = importlib.util.spec_from_file_location("admc_pyfast", path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pyfast() -> Any:
    """The ``admc_pyfast`` extension module, built and imported on first use, or ``None``
    (the reason in :func:`admc.codegen.build.fast_failure`)."""
    path = fast_extension()
    if path is None:
        return None
    try:
        return _import_pyfast(str(path))
    except (ImportError, OSError) as err:
        record_fast_failure(f"the CPython extension did not import: {err}")
        return None


def fast_step(dmc: Any, fn: Any, addr: Any, served: tuple[int, Any] | None = None) -> Any:
    """``step(y, setpoint)`` of ``dmc`` (an :class:`admc.codegen.binding.CDMCStep`) calling
    ``fn(addr, y, setpoint buffer, n)`` with every lookup bound: a float64 array of the
    horizon's shape and a float take the short paths. The call goes through the CPython
    extension (``admc_pyfast.Step``: the same C function, buffers and branches without a Python
    frame) when it builds, else through cffi when installed, else ctypes; ``dmc.call_path``
    says which. ``served``: ``(address of an int, service)``: ``service()`` is called after a
    call that left the int nonzero (:meth:`admc.codegen.binding.CCascadeStep.served_step`)."""
    sp1, spp, view, p = dmc._sp1, dmc._spp, dmc._spp_view, dmc.p
    shape = (p,)
    ndarray = np.ndarray
    slow = dmc.setpoint
    allowed = _paths[-1]
    ext = _pyfast() if "cpython" in allowed else None
    if ext is not None:

        def rest(setpoint: Any) -> int | None:
            # the branches below that the extension does not take itself
            if type(setpoint) is ndarray and setpoint.shape == shape:
                view[:] = setpoint
                return p
            return slow(setpoint)

        request_addr, service = (0, None) if served is None else served
        keep = (dmc, dmc.lib, dmc._mem, dmc._sp1, dmc._spp)
        fast = ext.Step(
            int(ctypes.cast(fn, ctypes.c_void_p).value or 0),
            int(addr),
            ctypes.addressof(dmc._sp1),
            ctypes.addressof(dmc._spp),
            p,
            ndarray,
            rest,
            keep,
            request_addr,
            service,
        )
        dmc.call_path = "cpython"
        return fast
    found = cffi_functions(str(dmc.lib._name)) if "cffi" in allowed else None
    request: Any = None
    if served is not None:
        request = (ctypes.c_int * 1).from_address(served[0])
    dmc.call_path = "ctypes"
    if found is not None:
        ffi, clib = found
        name = getattr(fn, "__name__", "")
        fn = getattr(clib, name)
        addr = ffi.cast("void *", addr)
        sp1 = ffi.cast("double *", ctypes.addressof(dmc._sp1))
        spp = ffi.cast("double *", ctypes.addressof(dmc._spp))
        if served is not None:
            request = ffi.cast("int *", served[0])
        dmc.call_path = "cffi"
    if served is not None:
        service = served[1]

        def served_step(y: float, setpoint: Any) -> float:
            tp = type(setpoint)
            if tp is ndarray and setpoint.shape == shape:
                view[:] = setpoint
                u = fn(addr, y, spp, p)
            elif tp is float:
                sp1[0] = setpoint
                u = fn(addr, y, sp1, 1)
            elif slow(setpoint) is None:
                u = fn(addr, y, sp1, 1)
            else:
                u = fn(addr, y, spp, p)
            if request[0]:
                service()
            return u

        return served_step

    def step(y: float, setpoint: Any) -> float:
        tp = type(setpoint)
        if tp is ndarray and setpoint.shape == shape:
            view[:] = setpoint
            return fn(addr, y, spp, p)
        if tp is float:
            sp1[0] = setpoint
            return fn(addr, y, sp1, 1)
        if slow(setpoint) is None:
            return fn(addr, y, sp1, 1)
        return fn(addr, y, spp, p)

    return step
