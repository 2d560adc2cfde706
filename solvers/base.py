"""The :class:`Solver` base class: set up once, update in place, solve.

A backend implements three hooks: ``_setup_native`` (build the native solver from the data
the base class stores), ``_update_native`` (push already validated data) and ``solve``.
Everything a caller passes is validated here, *before* the native solver is touched, because
OSQP silently ignores an ``update`` with ``l > u`` (see PITFALLS) and ``daqp.Model.update``
accepts vectors of the wrong length without a word.

The hot path is ``update(q=..., l=..., u=...)`` followed by ``solve()`` on a tiny QP, so the
checks use a few numpy calls each: ``q·q`` finite proves ``q`` finite, and
``min(u - l) >= 0`` (NaN compares false) proves ``l <= u``, no NaN, no ``+inf`` in ``l`` and
no ``-inf`` in ``u``. Only when a quick check fails is the exact, slower check run to word
the error. Incoming vectors are copied into staging buffers, checked there and swapped in:
nothing is committed unless everything is valid.
"""

from __future__ import annotations

import abc
import math
from time import perf_counter
from typing import Any

import numpy as np

from .exceptions import ProblemError, QPError, SolverError
from .problem import QP, check_bounds, check_hessian
from .solution import QPSolution, Status
from .tolerances import tolerance

#: A ``max_iter``/``time_limit`` iterate larger than this times ``1 + max |q| + max |bound|``
#: is withheld: qpOASES drifts to ~6e15 on an unbounded QP and reports its iteration limit.
#: No minimiser of a QP with data of order 1 and a Hessian it can resolve is that far out.
LIMIT_ITERATE_CAP = 1e12
_LIMITS = frozenset((Status.MAX_ITER, Status.TIME_LIMIT))

_NAN = math.nan
_isfinite = math.isfinite
_sub = np.subtract
_min = np.minimum.reduce
_copyto = np.copyto
_maximum = np.maximum
_minimum = np.minimum


def _as_float(name: str, value: object, field: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ProblemError(f"{name}: update: {field}: cannot be read as float64 ({err})") from err


class Solver(abc.ABC):
    """A QP backend: ``setup(qp)`` once, then ``update(...)`` and ``solve()`` per step.

    Parameters
    ----------
    name
        The registry name the backend was created with (reported in every solution).

    Notes
    -----
    The solver keeps its own copy of the current data (``current_qp()`` returns it) so that
    every :class:`~solvers.solution.QPSolution` carries ``objective`` and
    ``primal_residual`` computed on the returned ``x`` by the same formula for every backend.
    """

    name: str
    settings: Any

    #: Appended to the error when ``l <= u`` holds but the backend's view of the bounds fails.
    _bounds_note = ""
    #: Bounds are stored clipped to ``±_clip_at`` (OSQP: its infinity), or as given if None.
    _clip_at: float | None = None

    def __init__(self, name: str) -> None:
        self.name = name
        self._ready = False
        self._setup_time = 0.0

    def __repr__(self) -> str:
        state = f"n={self._n}, m={self._m}" if self._ready else "not set up"
        return f"<{type(self).__name__} {self.name!r} ({state})>"

    # ------------------------------------------------------------------ public API
    @property
    def is_setup(self) -> bool:
        """True once :meth:`setup` has succeeded (and no native update failed since)."""
        return self._ready

    def current_qp(self) -> QP:
        """The QP the backend currently holds (after the last setup and updates)."""
        self._require_setup("current_qp")
        return QP(self._P, self._q, self._A, self._l, self._u)

    def setup(self, qp: QP) -> None:
        """Store a copy of ``qp`` and build the native solver (expensive: do it once).

        Raises
        ------
        ProblemError
            ``qp`` is not a :class:`~solvers.problem.QP` or the backend cannot represent it.
        SolverError
            The native solver failed to set up.
        """
        if not isinstance(qp, QP):
            raise ProblemError(
                f"{self.name}: setup() expects a solvers.QP, got {type(qp).__name__}"
            )
        t0 = perf_counter()
        self._ready = False
        n, m = qp.n, qp.m
        self._n, self._m = n, m
        self._nshape, self._mshape, self._pshape = (n,), (m,), (n, n)
        self._ashape = (m, n)
        self._P = np.array(qp.P)
        self._A = np.array(qp.A)
        self._q, self._q_next = np.array(qp.q), np.empty(n)
        self._l, self._u = np.empty(m), np.empty(m)
        self._l_next, self._u_next = np.empty(m), np.empty(m)
        self._d = np.empty(m)
        self._clip: tuple[np.ndarray, np.ndarray] | None = None
        if self._clip_at is not None:
            self._clip = (np.full(m, -self._clip_at), np.full(m, self._clip_at))
            _maximum(qp.l, self._clip[0], out=self._l)
            _minimum(qp.u, self._clip[1], out=self._u)
        else:
            _copyto(self._l, qp.l)
            _copyto(self._u, qp.u)
        if m and not _min(_sub(self._u, self._l, out=self._d)) >= 0.0:
            self._bounds_failure(qp.l, qp.u, "setup: ")
        self._K = np.vstack((self._P, self._A))
        self._kx = np.empty(n + m)
        self._px, self._ax = self._kx[:n], self._kx[n:]
        self._r = np.empty(2 * m)
        self._r_hi, self._r_lo = self._r[:m], self._r[m:]
        self._feas_tol = self._feasibility_tolerance()
        try:
            self._setup_native()
        except QPError:
            raise
        except Exception as err:
            raise SolverError(f"{self.name}: native setup failed: {err}") from err
        self._ready = True
        self._setup_time = perf_counter() - t0

    def update(
        self,
        *,
        q: np.ndarray | None = None,
        l: np.ndarray | None = None,  # noqa: E741
        u: np.ndarray | None = None,
        P: np.ndarray | None = None,
        A: np.ndarray | None = None,
    ) -> None:
        """Replace some of the QP data in place; the shapes and pattern are fixed at setup.

        Parameters
        ----------
        q, l, u
            New vectors of the shapes given at setup.
        P, A
            New dense matrices of the shapes given at setup. Every entry of ``P``'s upper
            triangle and of ``A`` is part of the native pattern, so entries that were zero at
            setup may become non-zero and vice versa.

        Raises
        ------
        ProblemError
            Wrong shape, NaN or inf where not allowed, ``l > u``, ``P`` not symmetric PSD.
            Nothing is changed: the solver still holds (and solves) the previous problem.
        SolverError
            Called before :meth:`setup`, or the native update failed (call ``setup`` again).
        """
        if not self._ready:
            raise SolverError(f"{self.name}: update() called before setup(qp)")
        t0 = perf_counter()
        # stage and check everything first: nothing is committed unless all of it is valid
        qn = None if q is None else self._staged_q(q)
        ln = un = None
        if l is not None or u is not None:
            ln, un = self._staged_bounds(l, u)
        Pn = None if P is None else self._staged_hessian(P)
        An = None if A is None else self._staged_constraints(A)
        self._native_update(qn, ln, un, Pn, An)
        if qn is not None:
            self._q, self._q_next = qn, self._q
        if ln is not None and un is not None:
            self._l, self._l_next = ln, self._l
            self._u, self._u_next = un, self._u
        if Pn is not None:
            self._P = Pn
            self._K[: self._n] = Pn
        if An is not None:
            self._A = An
            self._K[self._n :] = An
        self._setup_time = perf_counter() - t0

    def _staged_q(self, q: Any) -> np.ndarray:
        """``q`` copied into the staging buffer and checked (shape, finite)."""
        qn = self._q_next
        if type(q) is not np.ndarray or q.shape != self._nshape:
            q = self._checked_shape(q, self._nshape, "q")
        try:
            _copyto(qn, q)
        except (TypeError, ValueError) as err:
            raise ProblemError(f"{self.name}: update: q: {err}") from err
        if not _isfinite(qn.dot(qn)) and not np.isfinite(qn).all():
            raise ProblemError(f"{self.name}: update: q: contains non-finite values")
        return qn

    def _staged_bounds(self, l: Any, u: Any) -> tuple[np.ndarray, np.ndarray]:  # noqa: E741
        """``l``, ``u`` (None: the current one) copied, clipped and checked ``l <= u``."""
        mshape = self._mshape
        if l is None:
            l = self._l  # noqa: E741
        elif type(l) is not np.ndarray or l.shape != mshape:
            l = self._checked_shape(l, mshape, "l")  # noqa: E741
        if u is None:
            u = self._u
        elif type(u) is not np.ndarray or u.shape != mshape:
            u = self._checked_shape(u, mshape, "u")
        ln, un = self._l_next, self._u_next
        clip = self._clip
        try:
            if clip is None:
                _copyto(ln, l)
                _copyto(un, u)
            else:  # copy and clip in one pass each (NaN survives for the check below)
                _maximum(l, clip[0], out=ln)
                _minimum(u, clip[1], out=un)
        except (TypeError, ValueError) as err:
            raise ProblemError(f"{self.name}: update: l, u: {err}") from err
        try:  # u - l is NaN for l = u = ±inf: numpy warns, and raises under -W error
            ok = not self._m or _min(_sub(un, ln, out=self._d)) >= 0.0
        except (FloatingPointError, RuntimeWarning):
            ok = False
        if not ok:
            self._bounds_failure(l, u, "update: ")
        return ln, un

    def _staged_hessian(self, P: Any) -> np.ndarray:
        """A float64 copy of ``P``, checked symmetric PSD."""
        Pn = np.array(self._checked_shape(P, self._pshape, "P"), dtype=np.float64)
        check_hessian(Pn, self._n, prefix=f"{self.name}: update: ")
        return Pn

    def _staged_constraints(self, A: Any) -> np.ndarray:
        """A float64 copy of ``A``, checked finite."""
        An = np.array(self._checked_shape(A, self._ashape, "A"), dtype=np.float64)
        if not np.isfinite(An).all():
            raise ProblemError(f"{self.name}: update: A: contains non-finite values")
        return An

    def update_trusted_hessian(self, P: np.ndarray) -> None:
        """Replace ``P`` with a Hessian the caller guarantees symmetric positive definite.

        For a model refresh inside a control loop (``admc.DMC.set_step_response``): the caller
        proves definiteness itself (a successful Cholesky factorisation), so the eigenvalue check
        of :meth:`update` is skipped; the shape and finiteness are still checked (cheap).

        Raises
        ------
        ProblemError
            Wrong shape or non-finite entries; nothing is changed.
        SolverError
            Called before :meth:`setup`, or the native update failed (call ``setup`` again).
        """
        if not self._ready:
            raise SolverError(f"{self.name}: update() called before setup(qp)")
        if type(P) is not np.ndarray or P.shape != self._pshape or P.dtype != np.float64:
            P = np.array(self._checked_shape(P, self._pshape, "P"), dtype=np.float64)
        if not _isfinite(float(np.abs(P).sum())):
            raise ProblemError(f"{self.name}: update: P: contains non-finite values")
        Pn = 0.5 * (P + P.T)  # exactly symmetric, and a private copy
        self._native_update(None, None, None, Pn, None)
        self._P = Pn
        self._K[: self._n] = Pn

    def _native_update(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        """:meth:`_update_native` with its failures as :class:`SolverError` (not set up)."""
        try:
            self._update_native(q, l, u, P, A)
        except Exception as err:
            self._ready = False
            if isinstance(err, QPError):
                raise
            raise SolverError(
                f"{self.name}: native update failed ({err}); call setup() again"
            ) from err

    def solve_trusted(
        self,
        q: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> tuple[np.ndarray | None, Status, int]:
        """Hot path for a caller that guarantees valid data: push ``q``, ``l``, ``u``, solve.

        The caller guarantees float64 arrays of the setup shapes, a finite ``q`` and
        ``l <= u`` with no NaN (``admc.DMC`` does, by construction). Nothing is validated, and
        no :class:`~solvers.solution.QPSolution` is built (no objective, residual or extras):
        only ``(x, status, iterations)``, with ``x = None`` when there is no usable iterate, as
        in :meth:`solve`. The stored data (:meth:`current_qp`) is kept up to date.

        The default is :meth:`update` followed by :meth:`solve`; OSQP and DAQP override it.
        """
        self.update(q=q, l=l, u=u)
        sol = self.solve()
        return sol.x, sol.status, sol.iterations

    def _store_trusted(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:  # noqa: E741
        """Copy trusted data into the stored QP (clipped like :meth:`update` would).

        ``dst[...] = src`` rather than ``np.copyto``: the same copy for float64 arrays of one
        shape, without copyto's Python-level dispatch (~0.1 µs instead of ~0.5 here)."""
        self._q[...] = q
        if self._clip is None:
            self._l[...] = l
            self._u[...] = u
        else:
            _maximum(l, self._clip[0], out=self._l)
            _minimum(u, self._clip[1], out=self._u)

    @abc.abstractmethod
    def solve(self) -> QPSolution:
        """Solve the current QP; infeasibility and limits are statuses, never exceptions.

        Raises
        ------
        SolverError
            Called before :meth:`setup`, or the native solver raised.
        """

    # ------------------------------------------------------------------ backend hooks
    @abc.abstractmethod
    def _setup_native(self) -> None:
        """Build the native solver from ``self._P, _q, _A, _l, _u`` (already validated)."""

    @abc.abstractmethod
    def _update_native(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        """Push validated data (``None`` = unchanged; ``l`` and ``u`` always come together)."""

    # ------------------------------------------------------------------ helpers
    def _require_setup(self, what: str) -> None:
        if not self._ready:
            raise SolverError(f"{self.name}: {what}() called before setup(qp)")

    def _checked_shape(self, value: Any, shape: tuple[int, ...], field: str) -> Any:
        try:
            got = value.shape
        except AttributeError:
            value = _as_float(self.name, value, field)
            got = value.shape
        if got != shape:
            raise ProblemError(f"{self.name}: update: {field}: expected shape {shape}, got {got}")
        return value

    def _bounds_failure(self, l_src: Any, u_src: Any, where: str) -> None:
        check_bounds(
            _as_float(self.name, l_src, "l"),
            _as_float(self.name, u_src, "u"),
            self._m,
            prefix=f"{self.name}: {where}",
        )
        raise ProblemError(f"{self.name}: {where}bounds rejected{self._bounds_note}")

    def _feasibility_tolerance(self) -> float:
        """Primal residual an optimal answer may have, relative to ``1 + max |A x|``.

        Ten times the backend's comparison tolerance (:data:`solvers.tolerances.TOLERANCES`,
        read at setup); OSQP and DAQP override it to follow their own settings.
        """
        try:
            return 10.0 * tolerance(self.name)
        except QPError:
            return 1e-3

    def _solution(
        self,
        x: np.ndarray | None,
        status: Status,
        y: np.ndarray | None,
        iterations: int,
        solve_time: float,
        extras: dict[str, Any],
    ) -> QPSolution:
        """Wrap a native result, computing ``objective`` and ``primal_residual`` at ``x``.

        An optimal status without an ``x`` becomes ``error``. Whatever the backend said,
        ``x`` is withheld (``x = y = None``, the iterate kept in ``extras["rejected_x"]`` with
        the reason in ``extras["rejected"]``) when

        - the objective or the residual at ``x`` is not finite (any status), or
        - the status is optimal and the primal residual exceeds the feasibility tolerance
          (:meth:`_feasibility_tolerance` times ``1 + max |A x|``): the status becomes
          ``error``, or
        - the status is a limit (``max_iter``, ``time_limit``) and ``max |x|`` exceeds
          :data:`LIMIT_ITERATE_CAP` times ``1 + max |q| + max |finite bound|``: a solver
          drifting along a direction of unboundedness (the status stays).
        """
        obj = res = _NAN
        if x is None:
            if status.is_optimal:  # never an optimal status without an x
                status = Status.ERROR
        else:
            kx = self._kx
            self._K.dot(x, out=kx)
            obj = 0.5 * float(self._px.dot(x)) + float(self._q.dot(x))
            res = 0.0
            if self._m:
                ax, r = self._ax, self._r
                _sub(ax, self._u, out=self._r_hi)
                _sub(self._l, ax, out=self._r_lo)
                res = max(r.tolist())  # NaN only if x overflowed A x: caught just below
                if not res > 0.0:
                    res = 0.0 if res == res else _NAN
            reason = None
            finite = _isfinite(obj) and _isfinite(res)
            if finite and not _isfinite(kx.dot(kx)):  # may overflow for a finite P x, A x
                finite = bool(np.isfinite(kx).all())
            if not finite:
                reason = "objective or residual not finite"
            elif res > self._feas_tol and status.is_optimal:
                limit = self._feas_tol * (1.0 + float(np.abs(self._ax).max(initial=0.0)))
                if res > limit:
                    reason = f"primal residual {res:.3g} > feasibility tolerance {limit:.3g}"
            elif status in _LIMITS:
                cap = LIMIT_ITERATE_CAP * (1.0 + self._data_scale())
                if float(np.abs(x).max(initial=0.0)) > cap:
                    reason = f"max |x| above {cap:.3g}: not an iterate worth keeping"
            if reason is not None:
                extras = {**extras, "rejected": reason, "rejected_x": x}
                extras["rejected_residual"] = res
                x = y = None
                obj = res = _NAN
                if status.is_optimal:
                    status = Status.ERROR
        return QPSolution(
            x, status, self.name, y, iterations, obj, res, self._setup_time, solve_time, extras
        )

    def _data_scale(self) -> float:
        """``max |q|`` and the largest finite bound (for :data:`LIMIT_ITERATE_CAP`)."""
        scale = float(np.abs(self._q).max(initial=0.0))
        for b in (self._l, self._u):
            finite = b[np.isfinite(b) & (np.abs(b) < 1e29)]  # OSQP's ±1e30 means infinite
            scale = max(scale, float(np.abs(finite).max(initial=0.0)))
        return scale
