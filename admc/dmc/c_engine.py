"""``DMC(engine="c")``: the same controller with its step in compiled C (admc.codegen).

:func:`dmc_data` reads a configured :class:`admc.DMC` into the arrays the C step loads (the
exact arrays the Python step and its DAQP backend use) and refuses, naming the setting, a
configuration the C step does not have (:class:`admc.exceptions.ExportError`). :class:`CDMC`
is what ``DMC(..., engine="c")`` returns: a :class:`admc.DMC` whose per-sample methods run in
C; without a compiler it warns once and stays the Python controller.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from solvers import Status

from ..codegen.binding import CDMCStep, DMCData
from ..codegen.build import Sizes, arena_bytes, last_failure, library
from ..codegen.exceptions import ExportError
from ..exceptions import ProblemError
from .controller import DMC, ENGINES, FALLBACKS
from .solve import CLOSED_FORMS

#: The largest sizes the generator accepts (static arrays: about 2 MB per controller here).
MAX_C = 64
MAX_P = 1000
MAX_MODEL = 20000
MAX_ROWS = 2000

_DAQP_FLAGS = {
    2: Status.OPTIMAL_INACCURATE,
    1: Status.OPTIMAL,
    -1: Status.PRIMAL_INFEASIBLE,
    -2: Status.ERROR,
    -3: Status.DUAL_INFEASIBLE,
    -4: Status.MAX_ITER,
    -5: Status.ERROR,
    -6: Status.ERROR,
    -7: Status.TIME_LIMIT,
    -8: Status.ERROR,
}
_FALLBACK_NAMES = (None, *FALLBACKS)


def dmc_data(dmc: DMC) -> DMCData:
    """The C step's data for ``dmc``, or :class:`ExportError` naming what it cannot export."""
    sizes_hint = f"(limits: c <= {MAX_C}, p <= {MAX_P}, model <= {MAX_MODEL}, rows <= {MAX_ROWS})"
    if dmc.solver in CLOSED_FORMS:
        raise ExportError(
            f"solver: {dmc.solver!r} has no C path; the C step solves its QP with DAQP "
            "(solver='daqp' or 'auto')"
        )
    backend = dmc._backend
    if dmc._bounded and dmc.solver != "daqp":
        raise ExportError(
            f"solver: {dmc.solver!r} has no C path; the C step solves its QP with DAQP "
            "(solver='daqp' or 'auto')"
        )
    aux = dmc._aux
    m = dmc._s_ext.size
    nz = aux.g.size if aux is not None else 0
    hz = aux.h if aux is not None else 0
    nrows = dmc._A.shape[0]
    for name, value, limit in (
        ("c", dmc.c, MAX_C),
        ("p", dmc.p, MAX_P),
        ("n_model", m, MAX_MODEL),
        ("output_constraint", nz, MAX_MODEL),
        ("output_constraint.horizon", nrows, MAX_ROWS),
    ):
        if value > limit:
            raise ExportError(f"{name}: {value} is above the C generator's limit {sizes_hint}")
    prefix = False
    daqp = np.zeros(10)
    P = dmc._P
    if backend is not None and dmc.solver == "daqp":
        st = backend.settings
        if st.time_limit is not None:
            raise ExportError("solver_settings: time_limit has no C path (no clock in the C step)")
        kind = getattr(backend, "_kind", "plain")
        if kind == "gather":
            raise ExportError("solver_settings: simple_bounds=True has no C path (use 'auto')")
        prefix = kind == "prefix"
        daqp = np.array(
            [
                st.primal_tol,
                st.dual_tol,
                st.zero_tol,
                st.pivot_tol,
                st.progress_tol,
                st.cycle_tol,
                st.iter_limit,
                st.eps_prox,
                st.eta_prox,
                0.0,
            ]
        )
        P = backend._P  # the Hessian DAQP was set up with
    oc = dmc._oc
    cons = dmc.constraints
    rate = bool(aux is not None and aux.rate)
    scal = np.array(
        [
            dmc.alpha,
            dmc._u0,
            cons.u_min,
            cons.u_max,
            cons.du_min,
            cons.du_max,
            oc.lower if oc is not None else 0.0,
            oc.upper if oc is not None else 0.0,
            oc.rate_lower if rate and oc is not None else 0.0,
            oc.rate_upper if rate and oc is not None else 0.0,
            aux.z_init if aux is not None else 0.0,
        ],
        dtype=np.float64,
    )
    flags = (
        int(dmc._bounded)
        | int(dmc.fast_path) << 1
        | int(aux is not None) << 2
        | int(rate) << 3
        | int(dmc._sd is not None) << 4
        | int(aux is not None and aux.sd is not None) << 5
        | int(prefix) << 6
    )
    A = np.array(dmc._A, dtype=np.float64)
    g = None if aux is None else aux.g
    if aux is not None and aux.scale != 1.0:  # the rows as built; the scale is state
        g = aux._nominal[0]
        if A.shape[0] > 2 * dmc.c:
            A[2 * dmc.c :] = aux._nominal[2]
    lower = getattr(dmc, "_lower", np.full(nrows, -np.inf))
    upper = getattr(dmc, "_upper", np.full(nrows, np.inf))
    sizes = Sizes(dmc.p, dmc.c, m, nz, hz, nrows, arena_bytes(dmc.c, nrows))
    return DMCData(
        sizes=sizes,
        flags=flags,
        scal=scal,
        daqp=daqp,
        A=np.ascontiguousarray(A),
        g=g,
        sd=dmc._sd,
        sdz=None if aux is None else aux.sd,
        s_ext=dmc._s_ext,
        H=np.ascontiguousarray(dmc._H),
        neg_Gt=np.ascontiguousarray(dmc._neg_Gt),
        P=np.ascontiguousarray(P),
        lower=np.array(lower, dtype=np.float64),
        upper=np.array(upper, dtype=np.float64),
    )


_warned: set[str] = set()


def warn_fallback(what: str) -> None:
    """One warning line per reason and process: the Python step runs instead of the C one."""
    reason = last_failure() or "the C library is not available"
    key = f"{what}:{reason}"
    if key not in _warned:
        _warned.add(key)
        warnings.warn(f"engine='c': {reason}; {what} runs the Python step", stacklevel=3)


_SHADOWED = (
    "last_status",
    "last_fallback",
    "last_fast_path",
    "last_iterations",
    "n_steps",
    "n_solves",
    "n_fast_path",
    "n_fallbacks",
    "n_invalid",
    "u_prev",
)


class CDMC(DMC):
    """A :class:`admc.DMC` whose step runs in C (``DMC(..., engine="c")``); see the module.

    Everything but the per-sample work stays Python (validation, model preparation); the
    state lives in the C object, and the attributes of :class:`admc.DMC` read it.
    """

    engine = "c"
    _cs: CDMCStep | None = None

    def __init__(self, *args: Any, engine: str = "c", **kwargs: Any) -> None:
        self._shadow: dict[str, Any] = {}
        super().__init__(*args, engine="c", **kwargs)
        data = dmc_data(self)  # ExportError before anything is built
        path = library(data.sizes)
        if path is None:
            warn_fallback("DMC")
            for name in _SHADOWED:  # become the Python controller, state as it is
                self.__dict__[name] = self._shadow[name]
            self.__class__ = DMC  # type: ignore[assignment]
            return
        cs = CDMCStep(path, data)
        if cs.setup_flag < 0 and cs.setup_flag not in (-1, -6):
            raise ProblemError(f"solver: DAQP refused the model in C (exit flag {cs.setup_flag})")
        used, failed = cs.arena
        if failed:
            raise ProblemError(f"engine: DAQP's static arena is too small ({used} bytes used)")
        self._cs = cs
        self.step = cs.step  # type: ignore[method-assign]
        self.feed_forward = cs.feed_forward  # type: ignore[method-assign]
        self.add_known_input = cs.add_known_input  # type: ignore[method-assign]

    # -- the state, read from C ----------------------------------------------------------------
    def reset(self, y: float | None = None, u: float | None = None) -> None:
        cs = self._cs
        if cs is None:
            super().reset(y, u)
            return
        DMC.reset(self, y, u)  # validation and the Python-side fields
        cs.reset(None if y is None else float(y), self._u0 if u is None else float(u))

    def record_output(self, z: float) -> None:
        cs = self._cs
        if cs is None:
            super().record_output(z)
        else:
            cs.record_output(float(z))

    def record_applied(self, u: float) -> None:
        cs = self._cs
        if cs is None:
            super().record_applied(u)
        else:
            cs.record_applied(float(u))

    def shift_origin(self, delta: float) -> None:
        cs = self._cs
        if cs is None:
            super().shift_origin(delta)
        else:
            cs.shift_origin(float(delta))

    def set_alpha(self, alpha: float) -> None:
        super().set_alpha(alpha)
        if self._cs is not None:
            self._cs.set_alpha(self.alpha)

    def set_output_scale(self, scale: float) -> None:
        cs = self._cs
        if cs is None:
            super().set_output_scale(scale)
            return
        aux = self._aux
        if aux is None or not self._output_scale_wanted(scale):
            return
        scale = float(scale)
        if cs.set_output_scale(scale) < 0:  # refused in C: the old rows kept there
            self.n_output_scale_rejected += 1
            self._refused_scale = scale
        else:  # the Python side's copy of the rows follows (output_scale, checks)
            aux.set_scale(scale)
            self._A[2 * self.c :] = aux.A

    def set_step_response(self, step_response: Any, *, repredict: bool = True) -> None:
        cs = self._cs
        if cs is None:
            super().set_step_response(step_response, repredict=repredict)
            return
        try:
            model = self.prepare_step_response(step_response)
        except ProblemError as err:
            raise ProblemError(f"step_response: rejected ({err})") from err
        P = model.P
        Pn = 0.5 * (P + P.T)  # as Solver.update_trusted_hessian
        flag = cs.set_model(model.s_ext, model.H, model.neg_Gt, Pn, repredict)
        if flag < 0 and flag not in (-1, -6):
            raise ProblemError(f"step_response: rejected (DAQP exit flag {flag})")
        self._install(model)

    @property
    def free_response(self) -> np.ndarray:
        cs = self._cs
        return self._y0.copy() if cs is None else cs.y0.copy()

    @property
    def plan(self) -> np.ndarray:
        cs = self._cs
        return self._plan.copy() if cs is None else cs.plan_view.copy()

    @property
    def disturbance(self) -> float:
        cs = self._cs
        return self._d if cs is None else cs.disturbance

    @property
    def arena(self) -> tuple[int, int]:
        """DAQP's static arena: bytes in use and requests that did not fit (0)."""
        assert self._cs is not None
        return self._cs.arena


def _status(self: CDMC) -> Any:
    cs = self._cs
    if cs is None:
        return self._shadow["last_status"]
    code = cs.flag("last_status")
    if code == 4:
        return _DAQP_FLAGS.get(cs.flag("last_exitflag"), Status.ERROR)
    return ("reset", Status.OPTIMAL, "invalid_input", Status.ERROR)[code]


def _fallback(self: CDMC) -> Any:
    cs = self._cs
    if cs is None:
        return self._shadow["last_fallback"]
    return _FALLBACK_NAMES[cs.flag("last_fallback")]


def _make(name: str, read: Any) -> property:
    def get(self: CDMC) -> Any:
        if self._cs is None:
            return self._shadow[name]
        return read(self)

    def put(self: CDMC, value: Any) -> None:
        self._shadow[name] = value

    return property(get, put)


_PROPERTIES: dict[str, property] = {
    "last_status": property(_status, _make("last_status", None).fset),
    "last_fallback": property(_fallback, _make("last_fallback", None).fset),
    "last_fast_path": _make("last_fast_path", lambda s: bool(s._cs.flag("last_fast_path"))),
    "last_iterations": _make("last_iterations", lambda s: s._cs.flag("last_iterations")),
    "u_prev": _make("u_prev", lambda s: s._cs.u_prev),
}
for _n in ("n_steps", "n_solves", "n_fast_path", "n_fallbacks", "n_invalid"):
    _PROPERTIES[_n] = _make(_n, lambda s, _n=_n: s._cs.count(_n))
for _n, _prop in _PROPERTIES.items():
    setattr(CDMC, _n, _prop)
ENGINES["c"] = CDMC
