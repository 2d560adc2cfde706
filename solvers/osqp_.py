"""OSQP 1.x backend: one ``osqp.OSQP`` object set up once and updated in place.

Statuses are mapped by *name* through ``osqp.SolverStatus`` (the codes were renumbered between
0.6 and 1.x). ``x`` is dropped when it carries OSQP's 2.143289344e9 "no solution" value.

The sparsity patterns are built by hand from the dense data: the *whole* upper triangle of
``P`` and *every* entry of ``A`` are stored, explicit zeros included, so that any later
``update(P=..., A=...)`` keeps OSQP's non-zero count (scipy.sparse would drop the zeros and
OSQP would then reject the update while printing, not raising).

Fast path: ``osqp.OSQP.update`` and ``osqp.OSQP.solve`` add ~15 µs of Python per step around
~8 µs of C (building a ``SimpleNamespace`` of every info field, re-clipping bounds). With
``fast_path=True`` (default) the backend calls the same bound methods on the extension object
the wrapper itself uses (``OSQP._solver``: ``update_data_vec``, ``update_data_mat``,
``solve``), checks their return codes, and clips ``l``, ``u`` to ``±OSQP_INFTY`` itself (the
C layer does not treat ``inf`` as infinite: it runs to ``max_iter``). If that attribute is
missing (another osqp version) the public API is used, with ``raise_error=False``.

OSQP prints "Polishing not needed - no active set detected at optimal point" on every solve
with no active constraint, whatever ``verbose`` says (osqp#785). Its Python build prints
through ``sys.stdout``, so unless ``verbose=True`` the solve runs with ``sys.stdout`` swapped
for a null writer (two attribute assignments; output of other threads during those few
microseconds would be dropped too).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from time import perf_counter
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from ._settings import build_settings, require_bool, require_float, require_int
from ._status import KEEPS_X
from .base import Solver
from .exceptions import ProblemError, SolverError
from .native import NULL_WRITER, OSQP_NO_SOLUTION, without_sentinel
from .solution import QPSolution, Status

#: OSQP's infinity: bounds beyond it are infinite (the wrapper clips to it, so do we).
OSQP_INFTY = float(osqp.constant("OSQP_INFTY"))

_BY_NAME = {
    "OSQP_SOLVED": Status.OPTIMAL,
    "OSQP_SOLVED_INACCURATE": Status.OPTIMAL_INACCURATE,
    "OSQP_PRIMAL_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE": Status.PRIMAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE_INACCURATE": Status.DUAL_INFEASIBLE,
    "OSQP_MAX_ITER_REACHED": Status.MAX_ITER,
    "OSQP_TIME_LIMIT_REACHED": Status.TIME_LIMIT,
}
#: ``osqp.SolverStatus`` member -> :class:`Status`; members not named above (NON_CVX, SIGINT,
#: UNSOLVED, any future one) map to ``ERROR``.
STATUS_MAP: dict[Any, Status] = {
    member: _BY_NAME.get(name, Status.ERROR)
    for name, member in osqp.SolverStatus.__members__.items()
}
#: Hot-path table: status_val -> (status, whether x is an iterate worth returning).
_TABLE = {member: (status, status in KEEPS_X) for member, status in STATUS_MAP.items()}
_ERROR_ENTRY = (Status.ERROR, False)
_ERROR = Status.ERROR
_BAD_INPUT_ERRORS = frozenset(
    ("OSQP_DATA_VALIDATION_ERROR", "OSQP_SETTINGS_VALIDATION_ERROR", "OSQP_NONCVX_ERROR")
)


def map_status(status_val: int) -> Status:
    """The :class:`Status` of an OSQP ``info.status_val`` (looked up by member, not number)."""
    return STATUS_MAP.get(status_val, Status.ERROR)


def _error_name(err: BaseException) -> str:
    code = err.args[0] if err.args else None
    try:
        return osqp.SolverError(code).name
    except (ValueError, TypeError):
        return f"code {code!r}"


@dataclass(frozen=True)
class OSQPSettings:
    """Settings of :class:`OSQPSolver` (OSQP's own names, defaults chosen for DMC).

    Attributes
    ----------
    eps_abs, eps_rel
        Termination tolerances. OSQP's 1e-3 default violates box bounds by up to ~1.6e-3
        (PITFALLS); 1e-6 with polishing gives active sets that are exact when polishing
        succeeds.
    eps_prim_inf, eps_dual_inf
        Infeasibility detection tolerances (OSQP defaults).
    polishing
        Solve the KKT system of the guessed active set after ADMM (recovers exact bounds).
    warm_starting
        Start from the previous solution; with a small ``check_termination`` this is what
        makes a warm start stop early.
    check_termination
        Check the termination criteria every this many iterations (OSQP default 25).
    max_iter
        Iteration limit.
    time_limit
        Seconds, or ``None`` for no limit (OSQP 1.x rejects 0, which meant "none" in 0.6).
    adaptive_rho_interval
        Iterations between rho updates. 25 rather than OSQP's 50: with 50, one of 3000
        random 2-variable QPs here stalled at ``max_iter`` with rho collapsed to 1e-6
        (osqp#151 reports the same family of failures); 25 solved all 3000 and cut the mean
        iteration count from 58 to 52.
    rho, sigma, alpha, adaptive_rho, scaling, polish_refine_iter, delta
        ADMM parameters (OSQP defaults).
    verbose
        Let OSQP print.
    fast_path
        Call the extension object directly on the hot path (see the module docstring).
    """

    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    eps_prim_inf: float = 1e-4
    eps_dual_inf: float = 1e-4
    polishing: bool = True
    warm_starting: bool = True
    check_termination: int = 5
    max_iter: int = 10_000
    time_limit: float | None = None
    rho: float = 0.1
    sigma: float = 1e-6
    alpha: float = 1.6
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 25
    scaling: int = 10
    polish_refine_iter: int = 3
    delta: float = 1e-6
    verbose: bool = False
    fast_path: bool = True

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel", "eps_prim_inf", "eps_dual_inf"):
            require_float(name, getattr(self, name), 0.0, strict=False)
        if self.eps_abs == 0.0 and self.eps_rel == 0.0:
            raise ProblemError("settings 'eps_abs' and 'eps_rel': at least one must be > 0")
        for name in ("polishing", "warm_starting", "adaptive_rho", "verbose", "fast_path"):
            require_bool(name, getattr(self, name))
        require_int("check_termination", self.check_termination, 0)
        require_int("max_iter", self.max_iter, 1)
        require_int("scaling", self.scaling, 0)
        require_int("adaptive_rho_interval", self.adaptive_rho_interval, 0)
        require_int("polish_refine_iter", self.polish_refine_iter, 0)
        require_float("time_limit", self.time_limit, 0.0, optional=True)
        require_float("rho", self.rho, 0.0)
        require_float("sigma", self.sigma, 0.0)
        require_float("delta", self.delta, 0.0)
        require_float("alpha", self.alpha, 0.0, maximum=2.0)
        if self.alpha == 2.0:
            raise ProblemError("setting 'alpha': expected a finite number > 0 and < 2, got 2.0")

    def native(self) -> dict[str, Any]:
        """The keyword arguments for ``osqp.OSQP.setup``."""
        out: dict[str, Any] = {
            k: getattr(self, k)
            for k in (
                "eps_abs",
                "eps_rel",
                "eps_prim_inf",
                "eps_dual_inf",
                "polishing",
                "warm_starting",
                "check_termination",
                "max_iter",
                "rho",
                "sigma",
                "alpha",
                "adaptive_rho",
                "adaptive_rho_interval",
                "scaling",
                "polish_refine_iter",
                "delta",
                "verbose",
            )
        }
        for k in (
            "eps_abs",
            "eps_rel",
            "eps_prim_inf",
            "eps_dual_inf",
            "rho",
            "sigma",
            "alpha",
            "delta",
        ):
            out[k] = float(out[k])
        if self.time_limit is not None:
            out["time_limit"] = float(self.time_limit)
        return out


class OSQPSolver(Solver):
    """OSQP 1.x, set up once and updated in place (``get_solver("osqp", **settings)``).

    Parameters
    ----------
    name
        Registry name (``"osqp"``).
    **settings
        See :class:`OSQPSettings`.
    """

    _bounds_note = f" by OSQP: finite bounds beyond ±{OSQP_INFTY:g} count as infinite"
    _clip_at = OSQP_INFTY

    def __init__(self, name: str = "osqp", **settings: Any) -> None:
        super().__init__(name)
        self.settings = build_settings(OSQPSettings, settings, name)
        self._osqp: Any = None
        self._fast: Any = None

    def _feasibility_tolerance(self) -> float:
        """Ten times the larger of ``eps_abs``, ``eps_rel`` and the registry tolerance."""
        st = self.settings
        return max(super()._feasibility_tolerance(), 10.0 * max(st.eps_abs, st.eps_rel))

    def _setup_native(self) -> None:
        n, m = self._n, self._m
        counts = np.arange(1, n + 1)
        rows = np.concatenate([np.arange(j + 1) for j in range(n)])
        cols = np.repeat(np.arange(n), counts)
        self._triu = (rows, cols)
        P = sp.csc_matrix(
            (self._P[rows, cols], rows, np.concatenate(([0], np.cumsum(counts)))), shape=(n, n)
        )
        A = sp.csc_matrix(
            (self._A.ravel(order="F"), np.tile(np.arange(m), n), m * np.arange(n + 1)),
            shape=(m, n),
        )
        solver = osqp.OSQP()
        try:
            solver.setup(P, self._q, A, self._l, self._u, **self.settings.native())
        except (osqp.OSQPException, ValueError) as err:
            name = _error_name(err)
            kind = ProblemError if name in _BAD_INPUT_ERRORS else SolverError
            raise kind(f"{self.name}: osqp setup failed: {name}") from err
        self._osqp = solver
        self._fast = None
        native = getattr(solver, "_solver", None)
        if self.settings.fast_path and all(
            hasattr(native, a) for a in ("update_data_vec", "update_data_mat", "solve")
        ):
            self._fast = native

    def _update_native(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        Px = None if P is None else P[self._triu]
        Ax = None if A is None else A.ravel(order="F")
        fast = self._fast
        if fast is None:
            kwargs: dict[str, Any] = {
                k: v
                for k, v in (("q", q), ("l", l), ("u", u), ("Px", Px), ("Ax", Ax))
                if v is not None
            }
            try:
                self._osqp.update(**kwargs)
            except (osqp.OSQPException, ValueError) as err:
                raise SolverError(f"{self.name}: osqp update failed: {_error_name(err)}") from err
            return
        if (q is not None or l is not None) and fast.update_data_vec(q, l, u):
            raise SolverError(f"{self.name}: osqp rejected the new q, l, u")
        if (Px is not None or Ax is not None) and fast.update_data_mat(Px, None, Ax, None):
            raise SolverError(f"{self.name}: osqp rejected the new P, A values")

    def warm_start(self, x: np.ndarray | None = None, y: np.ndarray | None = None) -> None:
        """Set OSQP's starting primal ``x`` (shape ``(n,)``) and/or dual ``y`` (``(m,)``)."""
        self._require_setup("warm_start")
        args: dict[str, np.ndarray | None] = {"x": None, "y": None}
        for field, value, size in (("x", x, self._n), ("y", y, self._m)):
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (size,) or not np.isfinite(arr).all():
                raise ProblemError(
                    f"{self.name}: warm_start: {field}: expected {size} finite values, "
                    f"got shape {arr.shape}"
                )
            args[field] = arr
        try:
            self._osqp.warm_start(**args)
        except (osqp.OSQPException, ValueError) as err:
            raise SolverError(f"{self.name}: osqp warm_start failed: {_error_name(err)}") from err

    def solve_trusted(
        self,
        q: np.ndarray,
        l: np.ndarray,  # noqa: E741
        u: np.ndarray,
    ) -> tuple[np.ndarray | None, Status, int]:
        """See :meth:`solvers.base.Solver.solve_trusted`: one native vector update and solve."""
        fast = self._fast
        if not self._ready or fast is None:
            return super().solve_trusted(q, l, u)
        self._store_trusted(q, l, u)  # bounds clipped to ±OSQP_INFTY: raw inf stalls OSQP
        if fast.update_data_vec(self._q, self._l, self._u):
            raise SolverError(f"{self.name}: osqp rejected the new q, l, u")
        mute = not self.settings.verbose
        if mute:  # OSQP prints "Polishing not needed ..." whatever `verbose` says (osqp#785)
            stdout, sys.stdout = sys.stdout, NULL_WRITER
        try:
            code = fast.solve()
            info = fast.info
            x = fast.solution.x
        except (osqp.OSQPException, ValueError, RuntimeError) as err:
            raise SolverError(f"{self.name}: osqp solve failed: {_error_name(err)}") from err
        finally:
            if mute:
                sys.stdout = stdout
        if code:
            raise SolverError(f"{self.name}: osqp solve returned error code {code}")
        status, keeps_x = _TABLE.get(info.status_val, _ERROR_ENTRY)
        if not keeps_x:
            return None, status, info.iter
        x = without_sentinel(x)
        if x is None:
            return None, _ERROR, info.iter
        return x, status, info.iter

    def solve(self) -> QPSolution:
        """Solve with OSQP; see :class:`~solvers.base.Solver`."""
        if not self._ready:
            raise SolverError(f"{self.name}: solve() called before setup(qp)")
        fast = self._fast
        mute = not self.settings.verbose
        if mute:  # OSQP prints "Polishing not needed ..." whatever `verbose` says (osqp#785)
            stdout, sys.stdout = sys.stdout, NULL_WRITER
        t0 = perf_counter()
        try:
            if fast is not None:
                code = fast.solve()
                info = fast.info
                sol = fast.solution
                x, y = sol.x, sol.y
            else:
                res = self._osqp.solve(raise_error=False)
                code, info, x, y = 0, res.info, res.x, res.y
        except (osqp.OSQPException, ValueError, RuntimeError) as err:
            raise SolverError(f"{self.name}: osqp solve failed: {_error_name(err)}") from err
        finally:
            if mute:
                sys.stdout = stdout
        elapsed = perf_counter() - t0
        if code:
            raise SolverError(f"{self.name}: osqp solve returned error code {code}")
        status, keeps_x = _TABLE.get(info.status_val, _ERROR_ENTRY)
        if keeps_x:
            x = without_sentinel(x)
            if x is None:  # "solved" (or a limit) without a usable iterate: not a solution
                status, y = _ERROR, None
            elif y.size and y[0] == OSQP_NO_SOLUTION:
                y = None
        else:
            x = y = None
        extras = {
            "status": info.status,
            "status_polish": info.status_polish,
            "rho_estimate": info.rho_estimate,
            "run_time": info.run_time,
        }
        return self._solution(x, status, y, info.iter, elapsed, extras)
