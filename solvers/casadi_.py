"""CasADi conic backends: ``"casadi:<plugin>"`` for QP plugins that load and solve here.

``casadi.conic("qp", plugin, {"h": dense, "a": dense}, options)`` is built once at setup and
never again: the values of ``P`` and ``A`` are call arguments, kept as ``DM`` (``h``, ``a``) and
passed on every call with ``g, lba, uba`` (``lbx, ubx`` are infinite), so an update of ``P`` or
``A`` only replaces those ``DM``.
Statuses come from ``stats()``: ``success``, then ``return_status`` read by its words
(:func:`solvers._status.classify`; DAQP's integer exit flag by its table), then
``unified_return_status``. ``error_on_fail`` is forced off: infeasible is a status here.

Plugins print: qpOASES prints its copyright banner when the conic is constructed, whatever
``printLevel`` says, and OSQP prints "Polishing not needed ..." on every solve with no active
constraint, whatever ``verbose`` says (osqp#785). So construction, and with ``quiet=True``
(default, ~10 µs) every call, runs with ``sys.stdout`` and file descriptors 1 and 2 silenced;
the plugins are also quietened by their own options (:data:`DEFAULT_OPTIONS`).

:data:`EXPERIMENTAL` plugins are offered only on request (``available(experimental=True)``):
``proxqp`` (PITFALLS: false infeasibility when warm-started, multi-second solves; here its
"solved" answers are off by up to 2e-4 at ``eps_abs=1e-8``) and ``qrqp`` (here it reported
"success" with ``x`` off by 0.3-0.5 on 2 of 300 random feasible QPs, and failed to compute a
search direction on redundant equality rows) and ``highs`` (here it returned NaN in ``x``
with "Optimal" on 1 of 1000 random QPs that ``qpsolvers:highs`` solves).

``casadi:daqp`` needs a positive definite ``P``: CasADi's DAQP has no automatic proximal
regularisation, so a PSD-singular ``P`` gives status ``error`` (exit flag 0) and ``x = None``.
Forcing it (``daqp={"eps_prox": 1e-6}``) solves such problems but loosens every solution to
~1e-6, so it is not the default; the direct ``"daqp"`` backend handles singular ``P``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from time import perf_counter
from typing import Any

import casadi
import numpy as np

from ._settings import check_options, loosest_feasibility_option
from ._status import KEEPS_X, classify, daqp_status
from .base import Solver
from .exceptions import ProblemError, SolverError
from .native import quiet, without_sentinel
from .solution import QPSolution, Status

PREFIX = "casadi:"

#: Plugins tried, in order. ``nlpsol`` (an NLP solver in disguise), ``fatrop`` (needs OCP
#: structure), ``clp``/``cbc`` (LP only) and the commercial ones are left out; ``ipqp`` and
#: ``hpipm`` are tried but fail the smoke test here (NaN, structure assertion).
CANDIDATES = (
    "qpoases",
    "osqp",
    "highs",
    "qrqp",
    "daqp",
    "piqp",
    "superscs",
    "ipqp",
    "hpipm",
    "proxqp",
)
EXPERIMENTAL = frozenset(("proxqp", "qrqp", "highs"))

#: Options applied under the user's (nested dicts are merged one level deep).
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    "qpoases": {"printLevel": "none"},
    "osqp": {
        "osqp": {
            "verbose": False,
            "eps_abs": 1e-6,
            "eps_rel": 1e-6,
            "polishing": True,
            "max_iter": 10_000,
            "adaptive_rho_interval": 25,
        }
    },
    "highs": {"highs": {"output_flag": False}},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "ipqp": {"print_iter": False, "print_header": False, "print_info": False},
    "daqp": {"daqp": {"primal_tol": 1e-9}},  # P must be definite: see the module docstring
    "piqp": {
        "piqp": {
            "verbose": False,
            "eps_abs": 1e-10,
            "eps_rel": 1e-10,
            "eps_duality_gap_abs": 1e-10,
            "eps_duality_gap_rel": 1e-10,
        }
    },
    "superscs": {"superscs": {"verbose": 0, "eps": 1e-9}},
    "proxqp": {"proxqp": {"verbose": False, "eps_abs": 1e-8}},
    "hpipm": {"hpipm": {"iter_max": 1000}},
}
#: Generic conic options accepted besides the plugin's own (``error_on_fail`` is not).
GENERIC_OPTIONS = {
    "print_time": "bool",
    "print_problem": "bool",
    "verbose": "bool",
    "quiet": "bool",
}
_KIND = {
    "OT_BOOL": "bool",
    "OT_INT": "int",
    "OT_DOUBLE": "float",
    "OT_STRING": "str",
    "OT_DICT": "dict",
    "OT_INTVECTOR": "list",
    "OT_DOUBLEVECTOR": "list",
    "OT_STRINGVECTOR": "list",
    "OT_BOOLVECTOR": "list",
}


def names(experimental: bool = False) -> list[str]:
    """``"casadi:<plugin>"`` for candidates whose plugin loads (not yet smoke-tested)."""
    out = []
    for plugin in CANDIDATES:
        if plugin in EXPERIMENTAL and not experimental:
            continue
        try:
            with quiet():
                ok = casadi.has_conic(plugin)
        except Exception:  # a plugin that fails to load is simply absent
            ok = False
        if ok:
            out.append(PREFIX + plugin)
    return out


def option_spec(plugin: str) -> dict[str, str]:
    """``{option: kind}`` of a plugin, from ``casadi.conic_options`` and ``conic_option_type``."""
    spec = dict(GENERIC_OPTIONS)
    for opt in casadi.conic_options(plugin):
        spec[opt] = _KIND.get(casadi.conic_option_type(plugin, opt), "any")
    return spec


def map_stats(plugin: str, stats: Mapping[str, Any]) -> Status:
    """Map a conic's ``stats()`` onto :class:`Status` (by strings; DAQP by its exit flag)."""
    native = stats.get("return_status")
    if plugin == "daqp" and isinstance(native, int) and not isinstance(native, bool):
        return daqp_status(native)[0]
    status = classify(native)
    if stats.get("success"):
        return Status.OPTIMAL_INACCURATE if status is Status.OPTIMAL_INACCURATE else Status.OPTIMAL
    if status is not None and status is not Status.OPTIMAL:
        return status
    unified = stats.get("unified_return_status")
    if unified == "SOLVER_RET_INFEASIBLE":
        return Status.PRIMAL_INFEASIBLE
    if unified == "SOLVER_RET_LIMITED":
        return Status.MAX_ITER
    return Status.ERROR


def _merge(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in extra.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


class CasadiSolver(Solver):
    """A CasADi conic plugin built once per setup (``get_solver("casadi:<plugin>")``).

    Parameters
    ----------
    name
        ``"casadi:<plugin>"``.
    **settings
        Options of the plugin (names and kinds checked against ``casadi.conic_options``),
        applied over :data:`DEFAULT_OPTIONS`.
    """

    def __init__(self, name: str, **settings: Any) -> None:
        super().__init__(name)
        plugin = name[len(PREFIX) :] if name.startswith(PREFIX) else ""
        if plugin not in CANDIDATES:
            raise ProblemError(f"{name}: not a CasADi conic backend ({list(CANDIDATES)})")
        self._plugin = plugin
        given = check_options(name, settings, option_spec(plugin))
        self._given = {k: v for k, v in given.items() if k != "quiet"}
        self.settings = _merge(DEFAULT_OPTIONS.get(plugin, {}), given)
        self._quiet = bool(self.settings.pop("quiet", True))
        self._function: Any = None

    def _build(self) -> None:
        n, m = self._n, self._m
        options = {**self.settings, "error_on_fail": False}
        sparsity = {"h": casadi.Sparsity.dense(n, n), "a": casadi.Sparsity.dense(m, n)}
        try:
            with quiet():
                self._function = casadi.conic("qp", self._plugin, sparsity, options)
        except RuntimeError as err:
            text = str(err)
            bad = "option" in text.lower() or "recogni" in text
            if bad or self._given:  # validated data: a failed construction is the options'
                note = "" if bad else f" (options given: {sorted(self._given)})"
                raise ProblemError(
                    f"{self.name}: casadi.conic rejected the options{note}: {text.splitlines()[-1]}"
                ) from err
            raise SolverError(f"{self.name}: casadi.conic failed: {text.splitlines()[-1]}") from err

    def _feasibility_tolerance(self) -> float:
        """The registry's, or ten times the loosest feasibility option the user gave."""
        given = 10.0 * loosest_feasibility_option(self._given)
        return max(super()._feasibility_tolerance(), given)

    def _setup_native(self) -> None:
        self._build()
        self._h = casadi.DM(self._P)
        self._a = casadi.DM(self._A) if self._m else casadi.DM(0, self._n)
        self._lbx = np.full(self._n, -np.inf)
        self._ubx = np.full(self._n, np.inf)

    def _update_native(
        self,
        q: np.ndarray | None,
        l: np.ndarray | None,  # noqa: E741
        u: np.ndarray | None,
        P: np.ndarray | None,
        A: np.ndarray | None,
    ) -> None:
        if P is not None:
            self._h = casadi.DM(P)
        if A is not None and self._m:
            self._a = casadi.DM(A)

    def solve(self) -> QPSolution:
        """Call the conic on the current data; see :class:`~solvers.base.Solver`."""
        if not self._ready:
            raise SolverError(f"{self.name}: solve() called before setup(qp)")
        args = {
            "h": self._h,
            "a": self._a,
            "g": self._q,
            "lba": self._l,
            "uba": self._u,
            "lbx": self._lbx,
            "ubx": self._ubx,
        }
        t0 = perf_counter()
        try:
            if self._quiet:
                with quiet():
                    res = self._function.call(args)
            else:
                res = self._function.call(args)
            stats = self._function.stats()
        except RuntimeError as err:
            raise SolverError(f"{self.name}: {str(err).splitlines()[-1]}") from err
        elapsed = perf_counter() - t0
        status = map_stats(self._plugin, stats)
        x = y = None
        if status in KEEPS_X:
            x = without_sentinel(np.array(res["x"], dtype=np.float64).ravel())
            if x is None:
                status = Status.ERROR if status.is_optimal else status
            elif status.is_optimal:
                y = without_sentinel(np.array(res["lam_a"], dtype=np.float64).ravel())
        extras = {k: stats.get(k) for k in ("return_status", "success", "unified_return_status")}
        iterations = stats.get("iter_count", 0)
        return self._solution(x, status, y, max(int(iterations or 0), 0), elapsed, extras)
