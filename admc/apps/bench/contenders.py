"""The contenders of ``admc bench peers`` other than admc's own DMC: each solves the DMC QP of
eqs 15, 18-20 another way (a hand-written loop on raw DAQP/OSQP, cvxpy, CVXPYgen's generated
C, qpsolvers, do-mpc, python-control). :mod:`.peers` times them; its docstring describes each.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from solvers.native import NULL_WRITER, quiet

from ...dmc.problem import dynamic_matrix
from .common import CONSTRAINTS

OSQP_SETTINGS: dict[str, Any] = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "polishing": True,
    "verbose": False,
}


@dataclass
class _Instant:
    """One step's data, as every contender receives it."""

    y: float
    f: np.ndarray  # free response f(k+1..k+p), eq. (19)
    sp: float
    u_prev: float


class _Condensed:
    """The condensed QP's constant parts (G, P, the cumulative-sum rows)."""

    def __init__(self, s: np.ndarray, p: int, c: int, r: float) -> None:
        self.p, self.c, self.r = p, c, r
        self.G = dynamic_matrix(s, p, c)
        self.Gt = np.ascontiguousarray(self.G.T)
        self.P = self.Gt @ self.G + r * np.eye(c)
        self.L = np.tril(np.ones((c, c)))
        self.H = np.linalg.solve(self.P, self.Gt)


class _HandDMC:
    """A minimal hand-written DMC controller: its own free response (eq. 19), the unconstrained
    moves of eq. (20), a feasibility test, and the raw solver for the constrained steps — the
    floor a wrapper can approach (no validation, no statuses, no fallbacks)."""

    def __init__(self, cq: _Condensed, s: np.ndarray, solver: str) -> None:
        self.cq, self.solver = cq, solver
        m = max(s.size, cq.p + 1)
        self.s_ext = np.r_[s, np.full(m - s.size, s[-1])]
        self.y0 = np.zeros(m)
        self.started = False
        self.u_prev = 0.0
        c = cq.c
        cons = CONSTRAINTS
        self.du_lo, self.du_hi = cons.du_min, cons.du_max
        self.u_lo, self.u_hi = cons.u_min, cons.u_max
        if solver == "daqp":
            import daqp

            self.bu = np.r_[np.full(c, cons.du_max), np.full(c, cons.u_max)]
            self.bl = np.r_[np.full(c, cons.du_min), np.full(c, cons.u_min)]
            self.model = daqp.Model()
            self.model.setup(
                cq.P.copy(),
                np.zeros(c),
                cq.L.copy(),
                self.bu.copy(),
                self.bl.copy(),
                np.zeros(2 * c, dtype=np.intc),
            )
        else:
            import osqp
            import scipy.sparse as sp

            A = sp.csc_matrix(np.vstack([np.eye(c), cq.L]))
            self.bl = np.r_[np.full(c, cons.du_min), np.full(c, cons.u_min)]
            self.bu = np.r_[np.full(c, cons.du_max), np.full(c, cons.u_max)]
            self.osqp = osqp.OSQP()
            self.osqp.setup(
                sp.triu(sp.csc_matrix(cq.P), format="csc"),
                np.zeros(c),
                A,
                self.bl,
                self.bu,
                **OSQP_SETTINGS,
            )

    def step(self, y: float, sp: float) -> float:
        cq, c, y0 = self.cq, self.cq.c, self.y0
        if not self.started:
            y0[:] = y
            self.started = True
        e = (sp - (y - y0[0])) - y0[1 : cq.p + 1]
        du = cq.H @ e
        u = self.u_prev + np.cumsum(du)
        if not (
            du.min() >= self.du_lo
            and du.max() <= self.du_hi
            and u.min() >= self.u_lo
            and u.max() <= self.u_hi
        ):
            self.bu[c:] = self.u_hi - self.u_prev
            self.bl[c:] = self.u_lo - self.u_prev
            if self.solver == "daqp":
                self.model.update(f=-(cq.Gt @ e), bupper=self.bu, blower=self.bl)
                du = self.model.solve()[0]
            else:
                self.osqp.update(q=-(cq.Gt @ e), l=self.bl, u=self.bu)
                out, sys.stdout = sys.stdout, NULL_WRITER  # "Polishing not needed" (osqp#785)
                try:
                    du = self.osqp.solve(raise_error=False).x
                finally:
                    sys.stdout = out
        move = min(
            max(float(du[0]), self.du_lo, self.u_lo - self.u_prev),
            self.du_hi,
            self.u_hi - self.u_prev,
        )
        y0[:-1] = y0[1:]
        y0 += self.s_ext * move
        self.u_prev += move
        return self.u_prev


class _Cvxpy:
    def __init__(self, cq: _Condensed) -> None:
        import cvxpy as cp

        c = cq.c
        cons = CONSTRAINTS
        self.du = cp.Variable(c, name="du")  # named for CVXPYgen's generated module
        self.e = cp.Parameter(cq.p, name="e")
        self.u_prev = cp.Parameter(name="u_prev")
        u = self.u_prev + cq.L @ self.du
        objective = cp.sum_squares(cq.G @ self.du - self.e) + cq.r * cp.sum_squares(self.du)
        constraints = [
            self.du >= cons.du_min,
            self.du <= cons.du_max,
            u >= cons.u_min,
            u <= cons.u_max,
        ]
        self.prob = cp.Problem(cp.Minimize(objective), constraints)
        self.cp = cp

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        self.e.value = e
        self.u_prev.value = u_prev
        with quiet():
            self.prob.solve(
                solver=self.cp.OSQP, warm_start=True, eps_abs=1e-6, eps_rel=1e-6, polishing=True
            )
        value = self.du.value
        return float(value[0]) if value is not None else float("nan")


#: CVXPYgen's solvers a ``cvxpygen:<name>`` contender can generate (name -> CVXPYgen's name).
CVXPYGEN_SOLVERS = {"osqp": "OSQP", "qocogen": "QOCOGEN"}
#: Their settings, set once after loading: OSQP as ``cvxpy:osqp`` but without polishing, which
#: CVXPYgen's embedded OSQP does not have; QOCO at 1e-8 (its default 1e-7 left first moves
#: 6.8e-4 off; at 1e-9 it stops with a numerical error where u(k-1) sits on a thrust bound).
CVXPYGEN_SETTINGS: dict[str, dict[str, float]] = {
    "osqp": {"eps_abs": 1e-6, "eps_rel": 1e-6},
    "qocogen": {"abstol": 1e-8, "reltol": 1e-8},
}


class CvxpygenBuildError(RuntimeError):
    """CVXPYgen's generation or compilation failed (the contender is listed as not built)."""


@contextlib.contextmanager
def _cwd(path: Path) -> Iterator[None]:
    saved = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(saved)


def _cvxpygen_key(cq: _Condensed, solver: str) -> str:
    """A name for the generated module: it hashes the QP's data, the solver and the versions of
    CVXPYgen, cvxpy and the solver, and Python's (a change of any builds a new module; the
    solver's settings are set at run time)."""
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256(b"prefixed")  # the generation's own scheme: structs named per module
    cons = CONSTRAINTS
    h.update(np.ascontiguousarray(cq.G).tobytes())
    h.update(
        np.array([cq.p, cq.c, cq.r, cons.u_min, cons.u_max, cons.du_min, cons.du_max]).tobytes()
    )
    for package in ("cvxpygen", "cvxpy", solver):
        with contextlib.suppress(PackageNotFoundError):
            h.update(f"{package}={version(package)};".encode())
    h.update(sys.version.encode())
    return f"{solver}_{h.hexdigest()[:16]}"


def cvxpygen_module(cq: _Condensed, solver: str = "osqp") -> ModuleType:
    """CVXPYgen's compiled module for the ``cvxpy:osqp`` contender's parametrised problem,
    generated once (C code, then a pybind11 extension: cmake and a C compiler) into
    ``<admc cache dir>/cvxpygen/<name>`` and imported from there.

    The code is generated in a temporary folder beside it and renamed into place when the
    extension is built, so a concurrent process never imports a half-built module; the
    generator's and the build's output is silenced. :class:`ImportError` without CVXPYgen,
    :class:`CvxpygenBuildError` when generating or compiling fails.
    """
    from cvxpygen.compiler import PythonModuleCompiler
    from cvxpygen.generator import Generator

    from ...codegen.build import cache_dir

    prefix = _cvxpygen_key(cq, solver)  # the C/C++ names' prefix: see below
    name = f"cpg_{prefix}"
    root = cache_dir() / "cvxpygen"
    target = root / name
    if not any(target.glob("cpg_module*.so")):
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=root))
        try:
            problem = _Cvxpy(cq).prob
            print(
                f"cvxpygen:{solver}: generating and compiling CVXPYgen's solver once "
                f"(about 30 s) into {target}",
                file=sys.stderr,
                flush=True,
            )
            try:
                with _cwd(tmp), quiet():
                    # the prefix makes the module's C++ types its own: pybind11 registers types
                    # process-wide, and a second unprefixed module fails to load
                    # ('type "cpg_params" is already registered')
                    Generator(solver=CVXPYGEN_SOLVERS[solver], prefix=prefix).generate(
                        problem, code_dir=name, wrapper=False
                    )
                    PythonModuleCompiler(problem, name).compile()
            except Exception as err:  # CVXPYgen's own errors: reported, not a traceback
                raise CvxpygenBuildError(
                    f"generating failed ({type(err).__name__}: {err})"
                ) from err
            if not any((tmp / name).glob("cpg_module*.so")):
                raise CvxpygenBuildError(
                    "compiling failed (no extension built; cmake and a C compiler are needed)"
                )
            with contextlib.suppress(OSError):  # a concurrent build may have won: keep it
                os.rename(tmp / name, target)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    sys.path.insert(0, str(root))
    try:
        return importlib.import_module(f"{name}.cpg_module")
    except ImportError as err:  # a built module that does not load: not "not installed"
        raise CvxpygenBuildError(f"{target} does not load ({err})") from err
    finally:
        sys.path.remove(str(root))


class _Cvxpygen:
    """CVXPYgen's generated C for ``cvxpy:osqp``'s problem, through its pybind11 module: the
    parameters set and ``solve`` called directly (what ``problem.solve(method="CPG")`` does,
    without cvxpy's solution bookkeeping). ``own_us`` collects CVXPYgen's own solve time
    (``cpg_info.time``: C++'s clock around ``cpg_solve``, parameter updates included)."""

    def __init__(self, cq: _Condensed, solver: str) -> None:
        import cvxpygen  # noqa: F401 - ImportError: the contender is listed as not installed

        mod = cvxpygen_module(cq, solver)
        prefix = mod.__name__.split(".")[0].removeprefix("cpg_") + "_"
        mod.set_solver_default_settings()
        for key, value in CVXPYGEN_SETTINGS[solver].items():
            getattr(mod, f"set_solver_{key}")(value)
        self.solve = mod.solve
        self.par = getattr(mod, f"{prefix}cpg_params")()
        self.upd = getattr(mod, f"{prefix}cpg_updated")()
        self.upd.e = self.upd.u_prev = True
        self.osqp = solver == "osqp"
        self.own_us: list[float] = []

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        par = self.par
        par.e = e.tolist()
        par.u_prev = u_prev
        res = self.solve(self.upd, par)
        info = res.cpg_info
        self.own_us.append(info.time * 1e6)
        if not (
            info.status == "solved" if self.osqp else info.status in (1, 2)
        ):  # QOCO: solved (inaccurately)
            return float("nan")
        return float(res.cpg_prim.du[0])


class _Qpsolvers:
    def __init__(self, cq: _Condensed, solver: str) -> None:
        import qpsolvers

        self.solve_qp = qpsolvers.solve_qp
        self.cq, self.solver = cq, solver
        self.G_in = np.vstack([cq.L, -cq.L])
        self.kwargs: dict[str, Any] = dict(OSQP_SETTINGS) if solver == "osqp" else {}

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        cq, cons = self.cq, CONSTRAINTS
        h = np.r_[np.full(cq.c, cons.u_max - u_prev), np.full(cq.c, u_prev - cons.u_min)]
        with quiet():
            x = self.solve_qp(
                cq.P,
                -(cq.Gt @ e),
                self.G_in,
                h,
                lb=np.full(cq.c, cons.du_min),
                ub=np.full(cq.c, cons.du_max),
                solver=self.solver,
                **self.kwargs,
            )
        return float(x[0]) if x is not None else float("nan")


def _shift_register(s: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """State-space form of the step-response prediction for ``p = c``.

    State :math:`x = [\\Delta u(k-1), \\dots, \\Delta u(k-p), u(k-1)]`, input :math:`\\Delta u`;
    the output one step ahead minus the free response is :math:`w^\\top x + s(1)\\Delta u` with
    :math:`w_j = s(j+1)`, so with :math:`x(k) = [0, \\dots, 0, u(k-1)]` (the past is in
    :math:`\\mathbf f`) the stage costs :math:`(w^\\top x_i + s(1)\\Delta u_i - t_{i+1})^2 +
    r\\Delta u_i^2`, :math:`t = \\mathbf y^{ref} - \\mathbf f`, sum to eq. (15).
    """
    n = p + 1
    A = np.zeros((n, n))
    A[1:p, : p - 1] = np.eye(p - 1)
    A[p, p] = 1.0
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    B[p, 0] = 1.0
    w = np.zeros(n)
    w[: p - 1] = s[1:p]
    return A, B, w, float(s[0])


class _DoMPC:
    def __init__(self, cq: _Condensed, s: np.ndarray) -> None:
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import do_mpc
        import casadi as ca

        p = cq.p
        A, B, w, s1 = _shift_register(s, p)
        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", shape=(p + 1, 1))
        du = model.set_variable("_u", "du")
        target = model.set_variable("_tvp", "t")  # t(k+i+1) at stage i
        model.set_rhs("x", ca.DM(A) @ x + ca.DM(B) @ du)
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = p
        mpc.settings.t_step = 1.0
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-9,
        }
        pred = ca.dot(ca.DM(w), x) + s1 * du
        mpc.set_objective(lterm=(pred - target) ** 2 + cq.r * du**2, mterm=ca.DM(0.0))
        mpc.set_rterm(du=0.0)
        cons = CONSTRAINTS
        mpc.bounds["lower", "_u", "du"] = cons.du_min
        mpc.bounds["upper", "_u", "du"] = cons.du_max
        lower = np.full((p + 1, 1), -np.inf)
        upper = np.full((p + 1, 1), np.inf)
        lower[p], upper[p] = cons.u_min, cons.u_max
        mpc.bounds["lower", "_x", "x"] = lower
        mpc.bounds["upper", "_x", "x"] = upper
        self.targets = np.zeros(p)
        template = mpc.get_tvp_template()

        def tvp_fun(_t: float) -> Any:
            for i in range(p):
                template["_tvp", i, "t"] = self.targets[i]
            template["_tvp", p, "t"] = self.targets[-1]
            return template

        mpc.set_tvp_fun(tvp_fun)
        mpc.setup()
        self.mpc, self.p = mpc, p

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        self.targets[:] = e
        x0 = np.zeros((self.p + 1, 1))
        x0[self.p] = u_prev
        self.mpc.t0 = 0.0
        self.mpc.x0 = x0
        self.mpc.set_initial_guess()
        return float(np.asarray(self.mpc.make_step(x0)).ravel()[0])


class _ControlOCP:
    def __init__(self, cq: _Condensed, s: np.ndarray) -> None:
        import control as ct
        import control.optimal as opt
        from scipy.optimize import LinearConstraint

        p = cq.p
        A, B, w, s1 = _shift_register(s, p)
        n = p + 1
        # augment with the targets, shifted each stage: T+ = [T_2 .. T_p, T_p]
        Aa = np.zeros((n + p, n + p))
        Aa[:n, :n] = A
        Aa[n : n + p - 1, n + 1 : n + p] = np.eye(p - 1)
        Aa[n + p - 1, n + p - 1] = 1.0
        Ba = np.vstack([B, np.zeros((p, 1))])
        sys = ct.ss(Aa, Ba, np.eye(n + p), np.zeros((n + p, 1)), dt=1)
        r = cq.r

        def cost(x: np.ndarray, u: np.ndarray) -> float:
            err = float(w @ x[:n] + s1 * u[0] - x[n])
            return err * err + r * float(u[0]) ** 2

        cons = CONSTRAINTS
        lo = np.full(n + p, -np.inf)
        hi = np.full(n + p, np.inf)
        lo[p], hi[p] = cons.u_min, cons.u_max
        constraints = [
            opt.input_range_constraint(sys, [cons.du_min], [cons.du_max]),
            (LinearConstraint, np.hstack([np.eye(n + p), np.zeros((n + p, 1))]), lo, hi),
        ]
        self.ocp = opt.OptimalControlProblem(
            sys,
            np.arange(p + 1),
            cost,
            trajectory_constraints=constraints,
            minimize_method="SLSQP",
            minimize_options={"ftol": 1e-12, "maxiter": 500},
        )
        self.p, self.n = p, n

    def first_move(self, e: np.ndarray, u_prev: float) -> float:
        x0 = np.zeros(self.n + self.p)
        x0[self.p] = u_prev
        x0[self.n :] = e
        res = self.ocp.compute_trajectory(x0, print_summary=False)
        return float(np.asarray(res.inputs).ravel()[0])


def _make(name: str, cq: _Condensed, s: np.ndarray) -> Callable[[np.ndarray, float], float]:
    if name == "cvxpy:osqp":
        return _Cvxpy(cq).first_move
    if name.startswith("cvxpygen:"):
        return _Cvxpygen(cq, name.split(":")[1]).first_move
    if name.startswith("qpsolvers:"):
        return _Qpsolvers(cq, name.split(":")[1]).first_move
    if name == "do-mpc:ipopt":
        return _DoMPC(cq, s).first_move
    if name == "control:slsqp":
        return _ControlOCP(cq, s).first_move
    raise KeyError(name)
