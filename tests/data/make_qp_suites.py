# ruff: noqa: NPY002 - the legacy global RNG is what reproduces osqp-python's seeded data
"""Regenerate ``qpsolvers_suite.npz`` and ``osqp_python_suite.npz`` (see README.md here).

Not run by the tests: the data files it writes are committed. Run from the repository root with
``python tests/data/make_qp_suites.py SOLUTIONS MM_DATA`` (``SOLUTIONS``: osqp-python's
``src/osqp/tests/solutions`` folder; ``MM_DATA``: maros_meszaros_qpbenchmark's ``data``
folder); it needs numpy, scipy, cvxpy with Clarabel and the
installed ``qpsolvers`` package (its ``qpsolvers.problems`` module).

For every solvable problem it also stores a reference ``(x_ref, y_ref)``: cvxpy + Clarabel's
answer refined by an exact KKT solve on its active set. The tests do not trust it: they check
its KKT residuals (below 1e-10) themselves before comparing anything with it.

Every problem is converted to the QP layer's form ``l <= A x <= u``: qpsolvers' ``G x <= h``,
``A x = b`` and ``lb <= x <= ub`` become the rows ``[G; A; I]`` with ``l = [-inf; b; lb]``,
``u = [h; b; ub]`` (absent blocks left out). OSQP's upper-triangular ``P`` is made full and
symmetric by ``P + P' - diag(P)``. Each case stores ``P, q, A, l, u``, an ``expect`` string
(``optimal``, ``primal_infeasible``, ``dual_infeasible``, ``rejected``) and, where the source
gives one, its known solution ``x`` (and ``obj``) with the number of digits it was given to.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

HERE = Path(__file__).parent
QPSOLVERS = "https://github.com/qpsolvers/qpsolvers/blob/69b15d2518a68bba9c60c25c85a628fadc96c912/"
OSQP = "https://github.com/osqp/osqp-python/blob/ff37893c9091519be914532a995fa2800e777154/"
MAROS = (
    "https://github.com/qpsolvers/maros_meszaros_qpbenchmark/blob/"
    "0cae37f473c2fd0a762e537a61bd4db5b31ff00c/data/"
)
#: Optimal objectives (constant ``r`` included) of the Maros-Meszaros report (I. Maros and
#: C. Meszaros, "A repository of convex quadratic programming problems", 1999), to the digits
#: it gives; the tests re-check each against a KKT-certified reference (``None``: not quoted).
MAROS_OBJECTIVES: dict[str, float | None] = {
    "HS21": -99.96,
    "HS35": 0.1111111111,
    "HS35MOD": 0.25,
    "HS51": 0.0,
    "HS52": 5.32664756,
    "HS53": 4.09302326,
    "HS76": -4.68181818,
    "HS118": 664.820450,
    "HS268": 5.7310705e-07,  # the optimum is 0: the report's value is its solver's accuracy
    "S268": 5.7310705e-07,
    "TAME": 0.0,
    "ZECEVIC2": -4.125,
    "GENHS28": 0.927173694,
    "QPTEST": 4.371875,
    "LOTSCHD": 2398.41589,
    "QAFIRO": -1.59078179,
    "DUALC1": 6155.25083,
    "DUALC2": 3551.30770,
    "DUALC5": 427.232327,
    "DUALC8": None,
    "CVXQP1_S": 11590.7181,
    "CVXQP2_S": 8120.94022,
    "CVXQP3_S": 11943.4318,
    "QPCBLEND": -0.00784254,
    "QSHARE2B": 11703.6920,
    "QADLITTL": 480318.859,
}
INF = np.inf


def dense(a: Any) -> np.ndarray:
    return np.asarray(a.toarray() if sp.issparse(a) else a, dtype=np.float64)


def osqp_form(
    P: Any,
    q: Any,
    G: Any = None,
    h: Any = None,
    A: Any = None,
    b: Any = None,
    lb: Any = None,
    ub: Any = None,
) -> dict[str, np.ndarray]:
    P = dense(P)
    P = P.reshape(1, 1) if P.ndim < 2 else P
    q = dense(q).ravel()
    n = q.size
    rows, lo, up = [], [], []
    if G is not None:
        G = dense(G).reshape(-1, n)
        rows.append(G)
        lo.append(np.full(G.shape[0], -INF))
        up.append(dense(h).ravel())
    if A is not None:
        A = dense(A).reshape(-1, n)
        rows.append(A)
        lo.append(dense(b).ravel())
        up.append(dense(b).ravel())
    if lb is not None or ub is not None:
        rows.append(np.eye(n))
        lo.append(np.full(n, -INF) if lb is None else dense(lb).ravel())
        up.append(np.full(n, INF) if ub is None else dense(ub).ravel())
    if rows:
        return {
            "P": P,
            "q": q,
            "A": np.vstack(rows),
            "l": np.concatenate(lo),
            "u": np.concatenate(up),
        }
    return {"P": P, "q": q, "A": np.zeros((0, n)), "l": np.zeros(0), "u": np.zeros(0)}


def qpsolvers_cases() -> list[dict[str, Any]]:
    """qpsolvers 4.13's ``qpsolvers/problems.py``, ``tests/problems.py``, ``tests/test_*.py``."""
    from qpsolvers import problems

    cases: list[dict[str, Any]] = []

    def add(name: str, source: str, data: dict, expect: str = "optimal", **ref: Any) -> None:
        cases.append({"name": name, "source": QPSOLVERS + source, "expect": expect, **data, **ref})

    for fn in ("qpsut01", "qpsut02", "qpsut03", "qpsut04", "qpsut05", "qptest"):
        prob, sol = getattr(problems, "get_" + fn)()
        # qpsut03's x is printed to 8 decimals but is the minimiser only to 4.3e-7 (P x + q
        # solved exactly: no bound is active); the others hold to their 8 decimals
        ref = {"x": np.asarray(sol.x, dtype=np.float64), "digits": 6 if fn == "qpsut03" else 8}
        add(fn, "qpsolvers/problems.py", osqp_form(*prob.unpack()), **ref)
    for fn in ("qpgurdu", "qpgurabs", "qpgureq"):  # no known x: the tests use an oracle
        prob, _sol = getattr(problems, "get_" + fn)()
        add(fn, "qpsolvers/problems.py", osqp_form(*prob.unpack()))
    R, s, G, h, A, b, lb, ub = problems.get_sparse_least_squares(20)
    RtR = dense(R).T @ dense(R)
    add(
        "sparse_least_squares_20",
        "qpsolvers/problems.py",
        osqp_form(RtR, -(dense(R).T @ s), G, h, A, b, lb, ub),
    )
    # qpsut01 with one infinite box row / one infinite inequality (tests/test_solve_problem.py)
    prob, _ = problems.get_qpsut01()
    P, q, G, h, A, b, lb, ub = (None if a is None else np.array(a) for a in prob.unpack())
    lb2, ub2 = lb.copy(), ub.copy()
    lb2[1], ub2[1] = -INF, INF
    add(
        "qpsut01_infinite_box", "tests/test_solve_problem.py", osqp_form(P, q, G, h, A, b, lb2, ub2)
    )
    h2 = h.copy()
    h2[0] = INF
    add(
        "qpsut01_infinite_linear",
        "tests/test_solve_problem.py",
        osqp_form(P, q, G, h2, A, b, lb, ub),
    )

    # tests/test_solve_qp.py: the dense problem and its variants, with their known solutions
    M = np.array([[1.0, 2.0, 0.0], [-8.0, 3.0, 2.0], [0.0, 1.0, 1.0]])
    P = M.T @ M
    q = np.array([3.0, 2.0, 3.0]) @ M
    G = np.array([[1.0, 2.0, 1.0], [2.0, 0.0, 1.0], [-1.0, 2.0, -1.0]])
    h = np.array([3.0, 2.0, -2.0])
    A = np.array([[1.0, 1.0, 1.0]])
    b = np.array([1.0])
    src = "tests/test_solve_qp.py"
    x_dense = np.array([0.30769231, -0.69230769, 1.38461538])
    add("dense", src, osqp_form(P, q, G, h, A, b), x=x_dense, digits=8)
    lbb, ubb = np.array([-1.0, -2.0, -0.5]), np.array([1.0, -0.2, 1.0])
    add(
        "dense_bounds",
        src,
        osqp_form(P, q, G, h, A, b, lbb, ubb),
        x=np.array([0.41463415, -0.41463415, 1.0]),
        digits=8,
    )
    add("dense_no_cons", src, osqp_form(P, q), x=np.array([-0.64705882, -1.17647059, -1.82352941]))
    cases[-1]["digits"] = 8
    add(
        "dense_no_eq",
        src,
        osqp_form(P, q, G, h),
        x=np.array([-0.49025721, -1.57755261, -0.66484801]),
        digits=8,
    )
    add(
        "dense_no_ineq",
        src,
        osqp_form(P, q, A=A, b=b),
        x=np.array([0.28026906, -1.55156951, 2.27130045]),
        digits=8,
    )
    add("dense_one_ineq", src, osqp_form(P, q, G[1], h[1:2], A, b), x=x_dense, digits=8)
    # all_shapes: 3 x 3 x 4 combinations (qpsolvers takes DAQP's answer as ground truth)
    A2 = np.array([[1.0, 0.0, 0.0], [0.0, 0.4, 0.5]])
    b2 = np.array([-0.5, -1.2])
    lb2, ub2 = np.array([-0.5, -2, -0.8]), np.array([1.0, 1.0, 1.0])
    ineq = {"noG": (None, None), "G": (G, h), "G0": (G[0], h[:1])}
    eq = {"noA": (None, None), "A": (A2, b2), "A0": (A2[0], b2[:1])}
    box = {"nobox": (None, None), "lb": (lb2, None), "ub": (None, ub2), "lbub": (lb2, ub2)}
    for gi, (Gc, hc) in ineq.items():
        for ai, (Ac, bc) in eq.items():
            for bi, (lc, uc) in box.items():
                add(f"all_shapes_{gi}_{ai}_{bi}", src, osqp_form(P, q, Gc, hc, Ac, bc, lc, uc))
    # the sparse problem (n = 150), its bounded and infeasible variants
    n = 150
    Ms = sp.lil_matrix(sp.eye(n))
    for i in range(1, n - 1):
        Ms[i, i + 1] = -1
        Ms[i, i - 1] = 1
    Ps = dense(Ms @ Ms.T)
    qs, Gs, hs = -np.ones(n), -np.eye(n), -2.0 * np.ones(n)
    add("sparse", src, osqp_form(Ps, qs, Gs, hs), x=np.array([2.0] * 149 + [3.0]), digits=12)
    add(
        "sparse_bounds",
        src,
        osqp_form(Ps, qs, Gs, hs, lb=2.2 * np.ones(n), ub=2.4 * np.ones(n)),
        x=np.array([2.2] * 149 + [2.4]),
        digits=12,
    )
    add(
        "sparse_unfeasible",
        src,
        osqp_form(Ps, qs, Gs, hs, lb=0.5 * np.ones(n), ub=1.5 * np.ones(n)),
        expect="primal_infeasible",
    )
    v = np.array([5.4, -1.2, -1e-2, 1e4])
    add(
        "unbounded_below",
        src,
        osqp_form(np.outer(v, v), np.array([-1.0, -2, 0, 3e-4])),
        expect="dual_infeasible",
    )
    # tests/problems.py
    src = "tests/problems.py"
    G3 = np.array([[1.0, 2.0, 1.0], [2.0, 0.0, 1.0], [-1.0, 2.0, -1.0]])
    add("sd3310", src, osqp_form(P, q, G3, np.array([3.0, 2.0, -2.0]), A, b))
    Gi = np.array([[4.0, 2.0, 0.0], [-1.0, 2.0, -1.0]])
    add(
        "infinite_inequality",
        src,
        osqp_form(P, q, Gi, np.array([INF, -2.0]), A, b, [-0.5, -0.4, -0.5], [1.0, 1.0, 1.0]),
        x=np.array([0.4, -0.4, 1.0]),
        digits=12,
    )
    lbm = np.array([1.0, 2.0, 3.0, 4.0] + [-5.0] * 16)
    ubm = np.array([1.0, 2.0, 3.0, 4.0] + [5.0] * 16)
    add(
        "qpmad_demo",
        src,
        osqp_form(
            np.eye(20),
            np.ones(20),
            np.vstack([np.ones(20), -np.ones(20)]),
            [1.5, 1.5],
            lb=lbm,
            ub=ubm,
        ),
        x=np.array([1.0, 2.0, 3.0, 4.0] + [-0.71875] * 16),
        digits=12,
    )
    # tests/test_unfeasible_problem.py
    Gu = np.array([[1.0, 1.0, 1.0], [2.0, 0.0, 1.0], [-1.0, 2.0, -1.0]])
    add(
        "unfeasible",
        "tests/test_unfeasible_problem.py",
        osqp_form(P, q, Gu, np.array([3.0, 2.0, -2.0]), A, np.array([42.0])),
        expect="primal_infeasible",
    )
    return cases


def osqp_cases(solutions: Path) -> list[dict[str, Any]]:
    """osqp-python's ``src/osqp/tests/*_test.py`` problems, with its high-accuracy solutions."""
    cases: list[dict[str, Any]] = []

    def sol(name: str) -> dict[str, Any]:
        z = np.load(solutions / f"{name}.npz")
        return {"x": z["x_val"], "obj": float(z["obj"]), "digits": 4}

    def add(name: str, source: str, data: dict, expect: str = "optimal", **ref: Any) -> None:
        cases.append(
            {"name": name, "source": OSQP + "src/osqp/tests/" + source, "expect": expect}
            | {k: dense(v) if k in "PAqlu" else v for k, v in data.items()}
            | ref
        )

    def full(P_triu: Any) -> np.ndarray:
        T = dense(P_triu)
        return T + T.T - np.diag(np.diag(T))

    # basic_test.py: setup, then one update each (each a fresh problem here)
    P = np.diag([11.0, 0.0])
    q = np.array([3.0, 4.0])
    A = np.array([[-1.0, 0], [0, -1], [-1, -3], [2, 5], [3, 4]])
    u = np.array([0.0, 0.0, -15, 100, 80])
    l = -1e6 * np.ones(5)  # noqa: E741
    base = {"P": P, "q": q, "A": A, "l": l, "u": u}
    add("basic_QP", "basic_test.py", base, **sol("test_basic_QP"))
    add("update_q", "basic_test.py", base | {"q": np.array([10.0, 20.0])}, **sol("test_update_q"))
    add("update_l", "basic_test.py", base | {"l": -50 * np.ones(5)}, **sol("test_update_l"))
    add("update_u", "basic_test.py", base | {"u": 1000 * np.ones(5)}, **sol("test_update_u"))
    add(
        "update_bounds",
        "basic_test.py",
        base | {"l": -100 * np.ones(5), "u": 1000 * np.ones(5)},
        **sol("test_update_bounds"),
    )
    # polishing_test.py
    add(
        "polish_simple",
        "polishing_test.py",
        base | {"l": -1e5 * np.ones(5)},
        **sol("test_polish_simple"),
    )
    np.random.seed(4)
    Pd = sp.diags(np.random.rand(30)) + 0.2 * sp.eye(30)
    qd = np.random.randn(30)
    empty = {"A": np.zeros((0, 30)), "l": np.zeros(0), "u": np.zeros(0)}
    add(
        "polish_unconstrained",
        "polishing_test.py",
        {"P": Pd, "q": qd} | empty,
        **sol("test_polish_unconstrained"),
    )
    np.random.seed(6)
    Pt = sp.random(30, 30)
    qr = np.random.randn(30)
    Ar = np.random.randn(50, 30)
    lr = -3 + np.random.randn(50)
    ur = 3 + np.random.randn(50)
    add(
        "polish_random",
        "polishing_test.py",
        {"P": Pt.T @ Pt, "q": qr, "A": Ar, "l": lr, "u": ur},
        **sol("test_polish_random"),
    )
    # unconstrained_test.py (the same data as polish_unconstrained, another tolerance there)
    add(
        "unconstrained",
        "unconstrained_test.py",
        {"P": Pd, "q": qd} | empty,
        **sol("test_unconstrained_problem"),
    )
    # feasibility_test.py: P = 0, q = 0, 30 random equality rows
    np.random.seed(4)
    Af = sp.random(30, 30, density=1.0, format="csc")
    uf = np.random.rand(30)
    add(
        "feasibility",
        "feasibility_test.py",
        {"P": np.zeros((30, 30)), "q": np.zeros(30), "A": Af, "l": uf, "u": uf},
        **sol("test_feasibility_problem"),
    )
    # update_matrices_test.py: the problem, then P and/or A replaced
    np.random.seed(1)
    n, m, p = 5, 8, 0.7
    Pt = sp.random(n, n, density=p)
    Pt_new = Pt.copy()
    Pt_new.data += 0.1 * np.random.randn(Pt.nnz)
    Pu = (Pt.T @ Pt + sp.eye(n)).tocsc()
    Pu_new = (Pt_new.T @ Pt_new + sp.eye(n)).tocsc()
    qu = np.random.randn(n)
    Au = sp.random(m, n, density=p, format="csc")
    Au_new = Au.copy()
    Au_new.data += np.random.randn(Au_new.nnz)
    lu, uu = np.zeros(m), 30 + np.random.randn(m)
    src = "update_matrices_test.py"
    um = {"P": Pu, "q": qu, "A": Au, "l": lu, "u": uu}
    add("update_matrices_solve", src, um, **sol("test_solve"))
    for name, change in (
        ("update_P", {"P": Pu_new}),
        ("update_P_allind", {"P": Pu_new}),
        ("update_A", {"A": Au_new}),
        ("update_A_allind", {"A": Au_new}),
        ("update_P_A_indP_indA", {"P": Pu_new, "A": Au_new}),
        ("update_P_A_indP", {"P": Pu_new, "A": Au_new}),
        ("update_P_A_indA", {"P": Pu_new, "A": Au_new}),
        ("update_P_A_allind", {"P": Pu_new, "A": Au_new}),
    ):
        add(name, src, um | change, **sol("test_" + name))
    # warm_start_test.py (no stored solution: an oracle in the tests; P given as its triangle)
    np.random.seed(2)
    Aw = sp.random(200, 100, density=0.9, format="csc")
    lw = -np.random.rand(200) * 2.0
    uw = np.random.rand(200) * 2.0
    Pw = sp.random(100, 100, density=0.9)
    add(
        "warm_start",
        "warm_start_test.py",
        {"P": full(sp.triu(Pw @ Pw.T)), "q": np.random.randn(100), "A": Aw, "l": lw, "u": uw},
    )
    # dual_infeasibility_test.py, primal_infeasibility_test.py
    src = "dual_infeasibility_test.py"
    add(
        "dual_infeasible_lp",
        src,
        {"P": np.zeros((2, 2)), "q": [2.0, -1.0], "A": np.eye(2), "l": [0.0, 0.0], "u": [INF, INF]},
        expect="dual_infeasible",
    )
    add(
        "dual_infeasible_qp",
        src,
        {
            "P": np.diag([4.0, 0.0]),
            "q": [0.0, 2.0],
            "A": [[1.0, 1.0], [-1.0, 1.0]],
            "l": [-INF, -INF],
            "u": [2.0, 3.0],
        },
        expect="dual_infeasible",
    )
    add(
        "primal_and_dual_infeasible",
        src,
        {
            "P": np.zeros((2, 2)),
            "q": [-1.0, -1.0],
            "A": [[1.0, -1.0], [-1.0, 1.0], [1.0, 0.0], [0.0, 1.0]],
            "l": [1.0, 1.0, 0.0, 0.0],
            "u": [INF] * 4,
        },
        expect="infeasible",  # primal or dual infeasible: both certificates are valid
    )
    np.random.seed(4)
    n, m = 50, 500
    Pt = np.random.rand(n, n)
    Pi = full(sp.triu(Pt.T @ Pt))
    qi = np.random.rand(n)
    Ai = sp.random(m, n).tolil()
    ui = 3 + np.random.randn(m)
    li = -3 + np.random.randn(m)
    Ai[n // 2, :] = Ai[n // 2 + 1, :]
    li[n // 2] = ui[n // 2 + 1] + 10 * np.random.rand()
    ui[n // 2] = li[n // 2] + 0.5
    add(
        "primal_infeasible",
        "primal_infeasibility_test.py",
        {"P": Pi, "q": qi, "A": Ai.tocsc(), "l": li, "u": ui},
        expect="primal_infeasible",
    )
    # non_convex_test.py: P = triu([[2, 5], [5, 1]]) is indefinite: rejected before any solve
    Pn = full(sp.triu([[2.0, 5.0], [5.0, 1.0]]))
    An = [[-1.0, 0.0], [0.0, -1.0], [-1.0, 3.0], [2.0, 5.0], [3.0, 4]]
    add(
        "non_convex",
        "non_convex_test.py",
        {"P": Pn, "q": [3.0, 4.0], "A": An, "l": [-INF] * 5, "u": [0.0, 0.0, -15, 100, 80]},
        expect="rejected",
    )
    return cases


def kkt_residual(case: dict[str, Any], x: np.ndarray, y: np.ndarray) -> float:
    """Largest scaled KKT residual of ``(x, y)`` (the tests recompute it independently)."""
    P, q, A, lo, up = (dense(case[k]) for k in "PqAlu")
    ax, aty, px = A @ x, A.T @ y, P @ x
    scale = 1.0 + max(np.abs(px).max(), np.abs(q).max(), np.abs(aty).max(initial=0.0))
    bound = 1.0 + max(np.abs(np.r_[lo, up][np.isfinite(np.r_[lo, up])]).max(initial=0.0), 0.0)
    yp, yn = np.maximum(y, 0.0), np.maximum(-y, 0.0)
    fu, fl = np.isfinite(up), np.isfinite(lo)
    ymax = 1.0 + np.abs(y).max(initial=0.0)
    return max(
        np.abs(px + q + aty).max() / scale,
        max(0.0, (lo - ax).max(initial=0.0), (ax - up).max(initial=0.0)) / bound,
        max(yp[~fu].max(initial=0.0), yn[~fl].max(initial=0.0)) / ymax,
        max(
            np.abs(yp[fu] * (up[fu] - ax[fu])).max(initial=0.0),
            np.abs(yn[fl] * (ax[fl] - lo[fl])).max(initial=0.0),
        )
        / (ymax * bound),
    )


def reference(case: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, bool]:
    """A KKT-certified ``(x, y)`` from cvxpy + Clarabel, refined by an exact KKT solve.

    Active sets are guessed from Clarabel's point (rows with a multiplier, or tight rows, at
    thresholds 1e-7 to 1e-3); the KKT system of each guess is solved by least squares; the
    first point whose scaled KKT residuals are below 1e-10 is returned, certified; else
    Clarabel's own point, not certified (its residuals are then checked at 1e-6).
    """
    import cvxpy as cp

    P, q, A, lo, up = (dense(case[k]) for k in "PqAlu")
    n, m = q.size, lo.size
    x = cp.Variable(n)
    eq = lo == up
    fl, fu = np.isfinite(lo) & ~eq, np.isfinite(up) & ~eq
    parts = [(eq, A[eq] @ x == lo[eq]), (fl, A[fl] @ x >= lo[fl]), (fu, A[fu] @ x <= up[fu])]
    cons = [c for mask, c in parts if mask.any()]
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(P)) + q @ x), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    x0, y0 = np.asarray(x.value), np.zeros(m)
    k = 0
    for sign, (mask, _c) in zip((1.0, -1.0, 1.0), parts, strict=True):
        if mask.any():
            y0[mask] += sign * np.asarray(cons[k].dual_value).ravel()
            k += 1
    ax = A @ x0
    for thr in (1e-7, 1e-5, 1e-4, 1e-3):
        tight = thr * (1.0 + np.abs(ax).max(initial=0.0))
        at_l, at_u = np.abs(ax - lo) <= tight, np.abs(ax - up) <= tight
        big = np.abs(y0) > thr * (1.0 + np.abs(y0).max(initial=0.0))
        for active in (eq | big, eq | at_l | at_u):
            rows = np.flatnonzero(active)
            upper = np.where(big[rows], y0[rows] > 0, at_u[rows] & ~at_l[rows])
            target = np.where(upper, up[rows], lo[rows])
            Aa = A[rows]
            K = np.block([[P, Aa.T], [Aa, np.zeros((rows.size, rows.size))]])
            sol = np.linalg.lstsq(K, np.concatenate((-q, target)), rcond=None)[0]
            xr, yr = sol[:n], np.zeros(m)
            yr[rows] = sol[n:]
            if kkt_residual(case, xr, yr) < 1e-10:
                return xr, yr, True
    return x0, y0, False


def maros_cases(data_dir: Path) -> list[dict[str, Any]]:
    """Small Maros-Meszaros problems (``.mat`` files of maros_meszaros_qpbenchmark).

    Bounds of magnitude 1e20 (the set's infinity) become ``±inf``; the constant ``r`` of the
    objective is kept beside the data (the QP layer has none).
    """
    import scipy.io as sio

    cases = []
    for name, obj in MAROS_OBJECTIVES.items():
        d = sio.loadmat(data_dir / f"{name}.mat")
        case: dict[str, Any] = {"name": name, "source": MAROS + f"{name}.mat", "expect": "optimal"}
        for key in "PqAlu":
            case[key] = dense(d[key]) if key in "PA" else np.asarray(d[key], float).ravel()
        for key in "lu":
            big = np.abs(case[key]) >= 1e20
            case[key][big] = np.sign(case[key][big]) * INF
        case["r"] = float(np.asarray(d["r"]).ravel()[0])
        if obj is not None:
            case["obj"] = obj
        cases.append(case)
    return cases


def save(path: Path, cases: list[dict[str, Any]]) -> None:
    arrays: dict[str, np.ndarray] = {}
    index = []
    for case in cases:
        name = case["name"]
        if case["expect"] == "optimal":
            case["x_ref"], case["y_ref"], case["certified"] = reference(case)
        for key in ("P", "q", "A", "l", "u", "x", "x_ref", "y_ref"):
            if key in case:
                arrays[f"{name}/{key}"] = np.asarray(dense(case[key]), dtype=np.float64)
        index.append(
            {
                k: case[k]
                for k in ("name", "source", "expect", "obj", "r", "digits", "certified")
                if k in case
            }
        )
    arrays["index"] = np.array(json.dumps(index))
    np.savez_compressed(path, **arrays)
    print(f"{path.name}: {len(cases)} cases, {path.stat().st_size // 1024} KiB")


if __name__ == "__main__":
    import sys

    if len(sys.argv) != 3:
        raise SystemExit(
            "usage: make_qp_suites.py OSQP_PYTHON/src/osqp/tests/solutions MAROS_MESZAROS/data"
        )
    save(HERE / "qpsolvers_suite.npz", qpsolvers_cases())
    save(HERE / "osqp_python_suite.npz", osqp_cases(Path(sys.argv[1])))
    save(HERE / "maros_meszaros_suite.npz", maros_cases(Path(sys.argv[2])))
