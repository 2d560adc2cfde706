"""qpsolvers backends: ``"qpsolvers:<name>"`` for every solver in ``qpsolvers.available_solvers``.

``l <= A x <= u`` becomes ``G x <= h`` (a row for each finite side) and ``A_eq x = b`` (rows with
``l == u``); rows infinite on both sides are dropped (if none is left, a placeholder
``0 <= 1`` row is passed: qpsolvers would otherwise hand some solvers' constraint-free
problems to scipy's LSQR, which reported "unbounded below" for a definite ``P`` here). Every
``solve`` builds a ``qpsolvers.Problem`` and calls ``qpsolvers.solve_problem``, which sets the
native solver up again (that is how qpsolvers works: ~10 µs for DAQP, ~300-600 µs for OSQP):
fine for studies, not for a control loop.

``solve_problem`` keeps the raw iterate in ``Solution.x`` whatever happened (OSQP's 2.14e9
"no solution" value included), so ``x`` is returned only when ``Solution.found``, or as
``optimal_inaccurate`` when the native status says "almost solved" (and the residual check
passes: never an optimal status without an ``x``); the status
of a failure is read from the native status the backend leaves in ``Solution.extras``
(OSQP, Clarabel, SCS) and is ``error`` where qpsolvers keeps none (DAQP, HiGHS).
Warnings are silenced, and C-level output (HiGHS prints a banner per solve) too unless
``verbose=True``.
"""

from __future__ import annotations

import functools
import inspect
import warnings
from time import perf_counter
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from ._settings import check_options, kind_of, loosest_feasibility_option
from ._status import classify
from .base import Solver
from .exceptions import ProblemError, QPError, SolverError
from .native import quiet, without_sentinel
from .solution import QPSolution, Status

PREFIX = "qpsolvers:"
#: Offered only on request: HiGHS 1.16's QP solver answered "Unbounded" for the strictly convex
#: ``min ½·1.0039x² - 0.0625x  s.t.  x <= 0.0625`` (HiGHS#1363 and #2489 report the same
#: family of failures), and through CasADi it returned NaN or wrong "Optimal" answers.
#: ECOS 2.0.14 (installed with the ``bench`` extra) is a conic solver qpsolvers feeds through
#: a Cholesky factor of P: a PSD-singular P cannot be posed (the status ``error``), the suite's
#: sparse problem came back 1.2e-3 from the reference (tolerance 3e-4), and its infeasible
#: and unbounded problems as ``error`` rather than a certificate (measured 2026-12-21).
EXPERIMENTAL = frozenset(("highs", "ecos"))

#: Defaults applied before the user's settings: tolerances chosen, not inherited (OSQP's
#: 1e-3 violates bounds by ~1e-3; SCS's 1e-4 is as loose).
DEFAULTS: dict[str, dict[str, Any]] = {
    "osqp": {
        "eps_abs": 1e-6,
        "eps_rel": 1e-6,
        "polishing": True,
        "max_iter": 10_000,
        "adaptive_rho_interval": 25,
    },
    "clarabel": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9},
    "scs": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 100_000},
    "daqp": {"primal_tol": 1e-9},
}

_OSQP_BOOLS = frozenset(
    (
        "verbose",
        "warm_starting",
        "polishing",
        "adaptive_rho",
        "rho_is_vec",
        "scaled_termination",
        "check_dualgap",
    )
)
_SCS_OPTIONS = {
    "max_iters": "int",
    "eps_abs": "float",
    "eps_rel": "float",
    "eps_infeas": "float",
    "alpha": "float",
    "rho_x": "float",
    "scale": "float",
    "adaptive_scale": "bool",
    "normalize": "bool",
    "time_limit_secs": "float",
    "acceleration_lookback": "int",
    "acceleration_interval": "int",
    "warm_start": "bool",
    "write_data_filename": "str",
    "log_csv_filename": "str",
}


def names(experimental: bool = False) -> list[str]:
    """``"qpsolvers:<name>"`` for every solver qpsolvers finds here (not yet smoke-tested)."""
    return [
        PREFIX + s
        for s in sorted(qpsolvers.available_solvers)
        if experimental or s not in EXPERIMENTAL
    ]


@functools.cache
def option_spec(solver: str) -> dict[str, str] | None:
    """``{option: kind}`` of a native solver, by introspection; ``None`` if unknown here."""
    spec: dict[str, str] | None = None
    if solver == "osqp":
        import osqp

        ext = osqp.OSQP().ext
        settings = ext.OSQPSettings()
        ext.osqp_set_default_settings(settings)
        spec = {
            k: "bool" if k in _OSQP_BOOLS else kind_of(getattr(settings, k))
            for k in ext.OSQPSettings.__dict__
            if not k.startswith("_")
        }
    elif solver == "clarabel":
        import clarabel

        defaults = clarabel.DefaultSettings()
        spec = {
            k: kind_of(getattr(defaults, k))
            for k in dir(defaults)
            if not k.startswith("_") and not callable(getattr(defaults, k))
        }
    elif solver == "daqp":
        import daqp

        skip = {
            "H",
            "f",
            "A",
            "bupper",
            "blower",
            "sense",
            "break_points",
            "is_avi",
            "primal_start",
            "dual_start",
        }
        spec = {
            p.name: kind_of(p.default)
            for p in inspect.signature(daqp.solve).parameters.values()
            if p.name not in skip
        }
    elif solver == "highs":
        import highspy

        options = highspy.HighsOptions()
        spec = {
            k: kind_of(getattr(options, k))
            for k in dir(options)
            if not k.startswith("_") and not callable(getattr(options, k))
        }
    elif solver == "scs":
        spec = dict(_SCS_OPTIONS)
    if spec is not None:
        spec.pop("raise_error", None)  # set by this layer
        spec["verbose"] = "bool"
    return spec


def _native_status(solver: str, extras: dict[str, Any]) -> tuple[Status, object, int]:
    """``(status, native status, iterations)`` read from ``Solution.extras``."""
    if solver == "osqp" and "info" in extras:
        from .osqp_ import map_status

        info = extras["info"]
        return map_status(info.status_val), info.status, int(info.iter)
    if solver == "clarabel" and "status" in extras:
        native = str(extras["status"])
        return classify(native) or Status.ERROR, native, 0
    if solver == "scs" and "status" in extras:
        native = extras["status"]
        return classify(native) or Status.ERROR, native, int(extras.get("iter", 0))
    return Status.ERROR, None, 0


class QPSolversSolver(Solver):
    """One qpsolvers solver, re-set up on every solve (``get_solver("qpsolvers:<name>")``).

    Parameters
    ----------
    name
        ``"qpsolvers:<solver>"`` with ``<solver>`` in ``qpsolvers.available_solvers``.
    **settings
        The native solver's options (validated by name and kind where this layer can
        introspect them: osqp, clarabel, daqp, highs, scs), applied over :data:`DEFAULTS`,
        plus ``verbose``.
    """

    def __init__(self, name: str, **settings: Any) -> None:
        super().__init__(name)
        if not name.startswith(PREFIX) or name[len(PREFIX) :] not in qpsolvers.available_solvers:
            raise ProblemError(f"{name}: not a qpsolvers backend here ({names()})")
        self._solver = name[len(PREFIX) :]
        given = check_options(name, settings, option_spec(self._solver))
        self._given = {k: v for k, v in given.items() if k != "verbose"}
        self.settings = {**DEFAULTS.get(self._solver, {}), **given}
        self._verbose = bool(self.settings.pop("verbose", False))
        self._sparse = self._solver in qpsolvers.sparse_solvers

    def _translate(self, err: Exception) -> QPError:
        """A native exception as the layer's own: bad input is a :class:`ProblemError`.

        The data reached the native solver validated, so a native complaint about input is
        about the settings: OSQP's ``OSQPException`` is read by its code's name, as the
        ``osqp`` backend does (data or settings validation, non-convexity -> ProblemError);
        a ``ValueError``, ``TypeError`` or ``OverflowError`` while settings were given names
        them. Anything else is a :class:`SolverError`.
        """
        text = f"{type(err).__name__}: {err}"
        if type(err).__name__ == "OSQPException":
            from .osqp_ import _BAD_INPUT_ERRORS, _error_name

            name = _error_name(err)
            if name in _BAD_INPUT_ERRORS:
                return ProblemError(f"{self.name}: osqp rejected the input: {name}")
            return SolverError(f"{self.name}: osqp failed: {name}")
        if self._given and isinstance(err, ValueError | TypeError | OverflowError):
            return ProblemError(
                f"{self.name}: a setting was rejected ({sorted(self._given)}): {text}"
            )
        return SolverError(f"{self.name}: {text}")

    def _feasibility_tolerance(self) -> float:
        """The registry's, or ten times the loosest feasibility option the user gave."""
        given = 10.0 * loosest_feasibility_option(self._given)
        return max(super()._feasibility_tolerance(), given)

    def _setup_native(self) -> None:
        pass  # qpsolvers sets the native solver up inside every solve

    def _update_native(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        pass

    def _problem(self) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray]:
        A, lo, up = self._A, self._l, self._u
        eq = np.flatnonzero(lo == up)
        upper = np.flatnonzero(np.isfinite(up) & (lo != up))
        lower = np.flatnonzero(np.isfinite(lo) & (lo != up))
        mat = sp.csc_matrix if self._sparse else np.asarray
        G = h = Aeq = b = None
        if upper.size or lower.size:
            G = mat(np.vstack((A[upper], -A[lower])))
            h = np.concatenate((up[upper], -lo[lower]))
        if eq.size:
            Aeq, b = mat(A[eq]), lo[eq].copy()
        if G is None and Aeq is None:
            # qpsolvers sends constraint-free problems to scipy's LSQR for some solvers, which
            # can report "unbounded below" for a definite P: keep the native solver with 0 <= 1
            G, h = mat(np.zeros((1, self._n))), np.ones(1)
        problem = qpsolvers.Problem(mat(self._P), self._q.copy(), G, h, Aeq, b)
        return problem, upper, lower, eq

    def _dual(self, sol: Any, upper: np.ndarray, lower: np.ndarray, eq: np.ndarray) -> Any:
        """OSQP-convention multipliers of ``l <= A x <= u`` from qpsolvers' ``z`` and ``y``."""
        y = np.zeros(self._m)
        nu, nl = upper.size, lower.size
        z = np.zeros(0) if sol.z is None else np.asarray(sol.z, dtype=np.float64).ravel()
        ye = np.zeros(0) if sol.y is None else np.asarray(sol.y, dtype=np.float64).ravel()
        if nu + nl + eq.size == 0:
            return y  # only the placeholder row 0 <= 1 was passed
        if z.size != nu + nl or ye.size != eq.size:
            return None
        y[upper] += z[:nu]
        y[lower] -= z[nu:]
        y[eq] = ye
        return without_sentinel(y)

    def solve(self) -> QPSolution:
        """Build the qpsolvers problem and solve it; see :class:`~solvers.base.Solver`."""
        if not self._ready:
            raise SolverError(f"{self.name}: solve() called before setup(qp)")
        problem, upper, lower, eq = self._problem()
        kwargs = dict(self.settings)
        if self._solver == "osqp":
            kwargs["raise_error"] = False
        t0 = perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if self._verbose:
                    sol = qpsolvers.solve_problem(
                        problem, solver=self._solver, verbose=True, **kwargs
                    )
                else:
                    with quiet():
                        sol = qpsolvers.solve_problem(problem, solver=self._solver, **kwargs)
        except qpsolvers.ParamError as err:
            raise ProblemError(f"{self.name}: rejected a setting: {err}") from err
        except qpsolvers.ProblemError as err:
            if "positive definite" not in str(err):
                raise self._translate(err) from err
            # ECOS's SOCP form needs a Cholesky factor of P: a PSD-singular P (valid, checked
            # on construction) is this backend's limit, not bad input — an error status, as
            # casadi:daqp gives, never a raise from a valid problem
            elapsed = perf_counter() - t0
            extras = {"native_status": f"ProblemError: {err}", "found": False}
            return self._solution(None, Status.ERROR, None, 0, elapsed, extras)
        except Exception as err:  # native errors of any backend: never leak them
            raise self._translate(err) from err
        elapsed = perf_counter() - t0
        extras = dict(sol.extras or {})
        status, native, iterations = _native_status(self._solver, extras)
        x = y = None
        raw = None if sol.x is None else np.asarray(sol.x, dtype=np.float64)
        if sol.found:
            x = without_sentinel(raw)
            status = Status.OPTIMAL if x is not None else Status.ERROR
            if x is not None:
                y = self._dual(sol, upper, lower, eq)
        elif status.is_optimal:
            # the native solver says "almost solved" (Clarabel, SCS) and qpsolvers does not
            # accept it: never an optimal status without an x. Its iterate is returned as
            # optimal_inaccurate, and the residual check of every solution judges it.
            x = without_sentinel(raw)
            status = Status.OPTIMAL_INACCURATE if x is not None else Status.ERROR
        extras.update(
            native_status=native,
            found=bool(sol.found),
            build_time=sol.build_time,
            native_solve_time=sol.solve_time,
        )
        return self._solution(x, status, y, iterations, elapsed, extras)
