"""DAQP backend: a dense dual active-set solver, exact, through one reused ``daqp.Model``.

``daqp.Model`` keeps its workspace and its working set between solves, so every solve after
the first is warm-started from the previous active set at no cost (measured here at n = 5,
m = 10: 2.7 µs for ``update`` + ``solve`` against 3.8 µs for ``daqp.solve``, and 1 iteration
instead of 4 for a slowly moving ``q``). The Python ``Model.update`` does not check lengths,
which is one more reason the base class validates everything first.

Simple bounds: DAQP reads the first ``n`` entries of ``bupper``/``blower`` as bounds on ``x``
when they are longer than ``A`` has rows. With ``simple_bounds="auto"`` this is used when the
first ``n`` rows of ``A`` are exactly the identity (free: the bounds go through unchanged);
with ``simple_bounds=True`` unit rows anywhere are gathered into that block (two ``np.take``
per bound update, which at n = 5 costs more than DAQP saves).

Exit flags (``daqp.h``, ``DAQP_EXIT_*``) are the documented C constants; the Python module
exposes no names for them.

Two traps of DAQP 0.11 (PITFALLS), handled here off the hot path: ``setup`` or ``update``
returning -1 (infeasible, e.g. a zero row of ``A`` whose bounds exclude 0) is the status
``primal_infeasible`` and -6 (OVERDETERMINED_INITIAL: more rows with ``l == u`` than
variables, e.g. a zero-width thrust and slew box) the status ``error``; the model is dropped
and the next update sets it up again (after a
refused update DAQP would answer for the old data); and an update making an *active* bound
infinite gives x = NaN with flag OPTIMAL, answered by one fresh setup and solve.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import isfinite as _isfinite
from time import perf_counter
from typing import Any

import daqp
import numpy as np

from ._settings import build_settings, require_choice, require_float, require_int
from ._status import DAQP_EXITFLAGS, KEEPS_X, daqp_status
from .base import Solver
from .exceptions import ProblemError, SolverError
from .native import usable
from .solution import QPSolution, Status

#: DAQP exit flag -> (name in ``daqp.h`` without the ``DAQP_EXIT_`` prefix, :class:`Status`).
EXITFLAGS = DAQP_EXITFLAGS
#: Hot-path table: exit flag -> (status, keep x, name).
_TABLE = {flag: (st, st in KEEPS_X, nm) for flag, (nm, st) in EXITFLAGS.items()}
_UNKNOWN = (Status.ERROR, False, "UNKNOWN")
_INFEASIBLE = -1
_OPTIMAL = 1
#: DAQP's setup or update refuses to start from rows with ``l == u`` (equalities) that outnumber
#: the variables: ``Constraints(0, 0, 0, 0)`` makes every row one. Valid data, no answer from
#: DAQP: the status ``error`` (a running DMC falls back, as it does when OSQP gives none).
_OVERDETERMINED = -6
#: Exit flags of setup/update after which no model is kept: (status of every solve, name).
_NO_MODEL = {
    _INFEASIBLE: (Status.PRIMAL_INFEASIBLE, "INFEASIBLE"),
    _OVERDETERMINED: (Status.ERROR, "OVERDETERMINED_INITIAL"),
}


def map_exitflag(exitflag: int) -> Status:
    """The :class:`Status` of a DAQP exit flag (unknown flags are ``ERROR``)."""
    return daqp_status(exitflag)[0]


@dataclass(frozen=True)
class DAQPSettings:
    """Settings of :class:`DAQPSolver` (DAQP's own names and defaults unless stated).

    Attributes
    ----------
    primal_tol
        Constraint violation accepted at the solution. DAQP's default is 1e-6; 1e-9 is used
        so that the "exact" solver is exact to the accuracy the tests expect (an inactive
        constraint may otherwise be violated by up to ``primal_tol``).
    dual_tol, zero_tol, pivot_tol, progress_tol, cycle_tol
        Active-set tolerances.
    iter_limit
        Iteration limit.
    eps_prox
        Proximal regularisation: negative = automatic (handles a PSD-singular ``P``),
        0 = off (``P`` must then be positive definite), positive = forced.
    eta_prox
        Proximal outer-iteration tolerance (negative = automatic).
    time_limit
        Seconds, or ``None`` for no limit.
    simple_bounds
        ``"auto"``, ``True`` or ``False``: see the module docstring.
    """

    primal_tol: float = 1e-9
    dual_tol: float = 1e-12
    zero_tol: float = 1e-11
    pivot_tol: float = 1e-8
    progress_tol: float = 1e-14
    cycle_tol: int = 10
    iter_limit: int = 10_000
    eps_prox: float = -1e-6
    eta_prox: float = -1.0
    time_limit: float | None = None
    simple_bounds: bool | str = "auto"

    def __post_init__(self) -> None:
        for name in ("primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol"):
            require_float(name, getattr(self, name), 0.0)
        require_int("cycle_tol", self.cycle_tol, 0)
        require_int("iter_limit", self.iter_limit, 1)
        require_float("eps_prox", self.eps_prox)
        require_float("eta_prox", self.eta_prox)
        require_float("time_limit", self.time_limit, 0.0, optional=True)
        require_choice("simple_bounds", self.simple_bounds, ("auto", True, False))

    def native(self) -> dict[str, Any]:
        """The dict assigned to ``daqp.Model.settings``."""
        out: dict[str, Any] = {
            k: float(getattr(self, k))
            for k in (
                "primal_tol",
                "dual_tol",
                "zero_tol",
                "pivot_tol",
                "progress_tol",
                "eps_prox",
                "eta_prox",
            )
        }
        out["cycle_tol"] = int(self.cycle_tol)
        out["iter_limit"] = int(self.iter_limit)
        out["time_limit"] = 0.0 if self.time_limit is None else float(self.time_limit)
        return out


def _layout(A: np.ndarray, mode: bool | str) -> tuple[str, np.ndarray | None, np.ndarray | None]:
    """How the rows of ``A`` map onto DAQP's ``[simple bounds; general rows]`` layout.

    Returns ``(kind, src, inv)``: ``kind`` is ``"plain"`` (A as is), ``"prefix"`` (the first
    ``n`` rows are the identity: bounds pass unchanged) or ``"gather"``; for ``"gather"``,
    ``src[k]`` is the row of the (m+1)-long extended bound vector feeding DAQP's entry ``k``
    (row ``m`` holds ±inf) and ``inv[i]`` is DAQP's entry for original row ``i``.
    """
    m, n = A.shape
    if mode is False or m == 0:
        return "plain", None, None
    if m >= n and np.array_equal(A[:n], np.eye(n)):
        return "prefix", None, None
    if mode == "auto":
        return "plain", None, None
    unit = (np.count_nonzero(A, axis=1) == 1) & (A.max(axis=1) == 1.0)
    owner = np.full(n, m)
    general = []
    for i in range(m):
        j = int(np.argmax(A[i])) if unit[i] else -1
        if j >= 0 and owner[j] == m:
            owner[j] = i
        else:
            general.append(i)
    if len(general) == m:
        return "plain", None, None
    src = np.concatenate((owner, np.asarray(general, dtype=owner.dtype)))
    inv = np.empty(m, dtype=np.intp)
    for k, i in enumerate(src):
        if i < m:
            inv[i] = k
    return "gather", src, inv


class DAQPSolver(Solver):
    """DAQP through one reused ``daqp.Model`` (``get_solver("daqp", **settings)``).

    Parameters
    ----------
    name
        Registry name (``"daqp"``).
    **settings
        See :class:`DAQPSettings`.
    """

    def __init__(self, name: str = "daqp", **settings: Any) -> None:
        super().__init__(name)
        self.settings = build_settings(DAQPSettings, settings, name)
        self._model: Any = None
        self._refused = _INFEASIBLE  # the flag that dropped the model (when it is None)

    # ------------------------------------------------------------------ native data
    def _general(self, A: np.ndarray) -> np.ndarray:
        if self._kind == "prefix":
            return np.ascontiguousarray(A[self._n :])
        if self._kind == "gather":
            assert self._src is not None
            return np.ascontiguousarray(A[self._src[self._n :]])
        return A

    def _bounds(self, l: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # noqa: E741
        if self._kind != "gather":
            return l, u
        lx, ux, src = self._lx, self._ux, self._src
        assert src is not None  # gather layout
        lx[:-1] = l
        ux[:-1] = u
        np.take(lx, src, out=self._bl)
        np.take(ux, src, out=self._bu)
        return self._bl, self._bu

    def _feasibility_tolerance(self) -> float:
        """Ten times the larger of ``primal_tol`` and the registry tolerance."""
        return max(super()._feasibility_tolerance(), 10.0 * self.settings.primal_tol)

    def _setup_native(self) -> None:
        kind, src, inv = _layout(self._A, self.settings.simple_bounds)
        self._kind, self._src, self._inv = kind, src, inv
        if kind == "gather":
            assert src is not None
            m = self._m
            self._lx, self._ux = np.full(m + 1, -np.inf), np.full(m + 1, np.inf)
            self._bl, self._bu = np.empty(src.size), np.empty(src.size)
        bl, bu = self._bounds(self._l, self._u)
        model = daqp.Model()
        try:
            model.settings = self.settings.native()
            flag, _ = model.setup(
                self._P,
                self._q,
                self._general(self._A),
                bu,
                bl,
                np.zeros(bu.size, dtype=np.intc),
            )
        except (ValueError, TypeError, IndexError, RuntimeError) as err:
            raise SolverError(f"{self.name}: daqp setup failed: {err}") from err
        if flag in _NO_MODEL:
            # DAQP's setup itself detects some infeasibility (a zero row of A whose bounds
            # exclude 0), or cannot start from more equalities than variables: a status, not
            # an error. No model is kept; the next update rebuilds.
            self._model = None
            self._refused = int(flag)
            return
        if flag < 0:
            name, _status = EXITFLAGS.get(int(flag), ("UNKNOWN", Status.ERROR))
            kind_ = ProblemError if name == "NONCONVEX" else SolverError
            raise kind_(f"{self.name}: daqp setup failed with exit flag {flag} ({name})")
        self._model = model

    def _rebuild(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        """Set the native model up again on the current data overlaid with the new (rare)."""
        if P is not None:
            self._P = P
        if A is not None:
            self._A = A
        if q is not None:
            self._q = q.copy()
        if l is not None and u is not None:
            self._l, self._u = l.copy(), u.copy()
        self._setup_native()

    def _update_native(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        model = self._model
        if model is None:  # infeasible at setup or at the last update: build from scratch
            self._rebuild(q, l, u, P, A)
            return
        if self._m == 0:  # daqp.Model.update indexes into empty bound vectors
            l = u = A = None  # noqa: E741
        if P is None and A is None and self._kind != "gather":  # the per-step path
            try:
                flag = model.update(f=q, bupper=u, blower=l)
            except (ValueError, TypeError, IndexError, RuntimeError) as err:
                raise SolverError(f"{self.name}: daqp update failed: {err}") from err
            if flag is not None and flag < 0:
                self._update_failed(flag)
            return
        if A is not None and _layout(A, self.settings.simple_bounds)[0] != self._kind:
            self._rebuild(q, l, u, P, A)  # the simple-bound layout changed
            return
        kwargs: dict[str, Any] = {}
        if q is not None:
            kwargs["f"] = q
        if l is not None and u is not None:
            kwargs["blower"], kwargs["bupper"] = self._bounds(l, u)
        if P is not None:
            kwargs["H"] = P
        if A is not None:
            general = self._general(A)
            if general.shape[0]:  # daqp.Model.update indexes into an empty A too
                kwargs["A"] = general
        try:
            flag = model.update(**kwargs)
        except (ValueError, TypeError, IndexError, RuntimeError) as err:
            raise SolverError(f"{self.name}: daqp update failed: {err}") from err
        if flag is not None and flag < 0:
            self._update_failed(flag)

    def _update_failed(self, flag: int) -> None:
        """``daqp.Model.update`` refused the data: infeasible is a status, the rest errors.

        After a refused update DAQP's ``solve`` answers for the *previous* data (measured:
        "optimal" with the old x), so the model is dropped and the next update rebuilds it.
        """
        self._model = None
        if flag not in _NO_MODEL:
            raise SolverError(f"{self.name}: daqp update failed with exit flag {flag}")
        self._refused = int(flag)

    def solve_trusted(
        self,
        q: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> tuple[np.ndarray | None, Status, int]:
        """See :meth:`solvers.base.Solver.solve_trusted`: ``daqp.Model.update`` then ``solve``."""
        model = self._model
        if not self._ready or self._kind == "gather" or not self._m or model is None:
            return super().solve_trusted(q, l, u)
        self._store_trusted(q, l, u)
        try:
            flag = model.update(f=self._q, bupper=self._u, blower=self._l)
            if flag is not None and flag < 0:  # refused: solve() would answer for the old data
                self._update_failed(flag)
                return None, _NO_MODEL[self._refused][0], 0
            x, _fval, flag, info = model.solve()
        except (ValueError, TypeError, IndexError, RuntimeError) as err:
            raise SolverError(f"{self.name}: daqp solve failed: {err}") from err
        status, keeps_x, _name = _TABLE.get(flag, _UNKNOWN)
        if not keeps_x:
            return None, status, info["iterations"]
        if not _isfinite(x.dot(x)):
            x = usable(x)
            if x is None:  # "optimal" with NaN in x (PITFALLS): a fresh setup is correct
                x, status, iterations = self._fresh_solve()
                return x, status, iterations
        return x, status, info["iterations"]

    def _fresh_solve(self) -> tuple[np.ndarray | None, Status, int]:
        """:meth:`_fresh_native` reduced to ``(x, status, iterations)``."""
        x, status, _fval, _flag, info = self._fresh_native()
        return x, status, info["iterations"]

    def _fresh_native(self) -> tuple[np.ndarray | None, Status, float, int, dict[str, Any]]:
        """Set up again on the current data and solve once (rare: after a non-finite x).

        DAQP 0.11's ``Model.update`` that makes an *active* bound infinite returns x = NaN
        with exit flag 1 (OPTIMAL); a fresh setup on the same data is correct (PITFALLS).
        Returns ``(x, status, fval, flag, info)``; ``x`` is ``None`` (status ``error`` for an
        optimal flag) if the answer is still not finite.
        """
        self._setup_native()
        if self._model is None:
            info: dict[str, Any] = {"iterations": 0, "nodes": 0, "lam": None}
            return None, _NO_MODEL[self._refused][0], np.nan, self._refused, info
        try:
            x, fval, flag, info = self._model.solve()
        except (ValueError, TypeError, IndexError, RuntimeError) as err:
            raise SolverError(f"{self.name}: daqp solve failed: {err}") from err
        status, keeps_x, _name = _TABLE.get(flag, _UNKNOWN)
        x = usable(x) if keeps_x else None
        if x is None and status.is_optimal:
            status = Status.ERROR
        return x, status, fval, flag, info

    def solve(self) -> QPSolution:
        """Solve with DAQP; see :class:`~solvers.base.Solver`."""
        if not self._ready:
            raise SolverError(f"{self.name}: solve() called before setup(qp)")
        if self._model is None:  # DAQP refused the data at setup or update (_NO_MODEL)
            status, name = _NO_MODEL[self._refused]
            extras = {"exitflag": self._refused, "exitflag_name": name, "fval": np.nan}
            extras |= {"nodes": 0, "simple_bounds": self._kind}
            return self._solution(None, status, None, 0, 0.0, extras)
        t0 = perf_counter()
        try:
            x, fval, flag, info = self._model.solve()
        except (ValueError, TypeError, IndexError, RuntimeError) as err:
            raise SolverError(f"{self.name}: daqp solve failed: {err}") from err
        elapsed = perf_counter() - t0
        status, keeps_x, name = _TABLE.get(flag, _UNKNOWN)
        y = None
        fresh = False
        if keeps_x:
            if not _isfinite(x.dot(x)):  # x·x finite proves x finite; recheck if it overflowed
                x = usable(x)
                if x is None:  # NaN with exit flag OPTIMAL after an update: set up afresh
                    fresh = True
                    x, status, fval, flag, info = self._fresh_native()
                    name = _TABLE.get(flag, _UNKNOWN)[2]
                    elapsed = perf_counter() - t0
            if x is not None and flag > 0:
                lam = info["lam"]
                y = lam if self._inv is None else lam[self._inv]
        else:
            x = None
        extras = {
            "exitflag": flag,
            "exitflag_name": name,
            "fval": fval,
            "nodes": info["nodes"],
            "simple_bounds": self._kind,
            "fresh_setup": fresh,
        }
        return self._solution(x, status, y, info["iterations"], elapsed, extras)
