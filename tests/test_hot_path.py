"""The lean hot path keeps the answers: each fast piece against an independent reference."""

from __future__ import annotations

import collections

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import solvers
from admc import DMC, AdaptiveDMC, ARXModel, Constraints, ProblemError
from admc.adaptive import MEASURED_RULE
from admc.dmc.controller import PreparedModel
from admc.dmc.history import History
from admc.dmc.solve import resolve_solver
from admc.estimation.rls import _bierman

CONS = Constraints(u_min=-1.2, u_max=1.2, du_min=-0.1, du_max=0.1)


# -- History: a ring buffer against collections.deque --------------------------------------
@settings(max_examples=60, deadline=None)
@given(length=st.integers(1, 12), n=st.integers(0, 40))
def test_history_holds_the_last_length_samples_in_order(length: int, n: int) -> None:
    h = History(length, {"k": np.int64, "v": np.float64})
    ref: collections.deque[tuple[int, list[float]]] = collections.deque(maxlen=length)
    for k in range(n):
        row = (k, [float(k), -float(k)])
        h.record(row)
        ref.append(row)
    assert len(h) == len(ref) and h.n_total == n
    np.testing.assert_array_equal(h["k"], [r[0] for r in ref])
    if n:
        assert h.last("k") == n - 1
        np.testing.assert_array_equal(h["v"], np.array([r[1] for r in ref]))
        df = h.to_pandas()
        assert list(df.columns) == ["k", "v[0]", "v[1]"]
        assert list(df.index) == list(range(n - len(ref), n))
    else:
        with pytest.raises(IndexError):
            h.last("k")


def test_history_length_is_validated() -> None:
    for bad in (0, -1, 1.5, True, "10"):
        with pytest.raises(ProblemError, match="history_length"):
            History(bad, {"x": float})  # type: ignore[arg-type]


# -- the model refresh ---------------------------------------------------------------------
def _stable_step(rng: np.random.Generator, n: int) -> np.ndarray:
    a1, a2 = -1.5 - 0.3 * rng.random(), 0.6 + 0.1 * rng.random()
    b = 0.01 + 0.05 * rng.random()
    return np.asarray(
        scipy.signal.lfilter([0.0, b], [1.0, a1, a2], np.ones(n + 1))[1:], dtype=np.float64
    )


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(("p", "c", "r"), [(5, 5, 0.01), (20, 5, 1.0), (30, 10, 1e-4)])
def test_prepared_model_matches_least_squares(seed: int, p: int, c: int, r: float) -> None:
    """G is scipy's Toeplitz of s, and H e is the regularised least-squares solution of eq.
    (15) unconstrained (numpy's lstsq, by SVD, on [G; √r I] du = [e; 0]), to the accuracy the
    normal equations allow."""
    rng = np.random.default_rng(seed)
    s = _stable_step(rng, 80)
    dmc = DMC(s, p, c, r, constraints=CONS, solver="daqp")
    model = dmc.prepare_step_response(_stable_step(rng, 80))
    G = scipy.linalg.toeplitz(model.s[:p], np.zeros(c))
    np.testing.assert_array_equal(model.G, G)
    np.testing.assert_allclose(model.P, G.T @ G + r * np.eye(c), rtol=1e-13, atol=0)
    for _ in range(3):
        e = rng.normal(size=p)
        stacked = np.vstack([G, np.sqrt(r) * np.eye(c)])
        ref = np.linalg.lstsq(stacked, np.r_[e, np.zeros(c)], rcond=None)[0]
        # normal equations (Cholesky) lose accuracy as cond(P) = cond(G)²: bound accordingly
        bound = 1e-14 * np.linalg.cond(model.P) * np.linalg.norm(ref) + 1e-12
        assert np.linalg.norm(model.H @ e - ref) <= bound
    assert model.s_ext.size >= p + 1 and model.s_ext[-1] == model.s[-1]


def test_prepare_rejects_what_cannot_be_a_model() -> None:
    s = _stable_step(np.random.default_rng(0), 40)
    dmc = DMC(s, 10, 3, 0.0, constraints=CONS, solver="daqp")
    for bad in (np.full(40, np.nan), np.full(40, 1e200), np.zeros(40), s[:5]):
        with pytest.raises(ProblemError, match="step_response"):
            dmc.prepare_step_response(bad)
    other = DMC(s, 10, 3, 0.1, constraints=CONS, solver="daqp")
    with pytest.raises(ProblemError, match="another controller"):
        dmc.set_step_response(other.prepare_step_response(s))


@pytest.mark.parametrize("solver", ["daqp", "osqp", "closed-form-clipped"])
def test_prepared_swap_equals_array_swap(solver: str) -> None:
    """Swapping a prepared model in gives the same controller as swapping the array."""
    rng = np.random.default_rng(3)
    s, s2 = _stable_step(rng, 60), _stable_step(rng, 60)
    a = DMC(s, 10, 4, 0.05, constraints=CONS, solver=solver)
    b = DMC(s, 10, 4, 0.05, constraints=CONS, solver=solver)
    ys = np.cumsum(rng.normal(scale=0.05, size=80))
    for k, y in enumerate(ys):
        if k == 30:
            a.set_step_response(s2)
            b.set_step_response(b.prepare_step_response(s2))
            np.testing.assert_array_equal(a.free_response, b.free_response)
        assert a.step(y, 1.0) == b.step(y, 1.0)


@pytest.mark.parametrize("name", ["osqp", "daqp", "qpsolvers:osqp"])
def test_trusted_hessian_update_solves_like_a_fresh_setup(name: str) -> None:
    if name not in solvers.available():
        pytest.skip(f"{name} is not installed here")
    rng = np.random.default_rng(7)
    n = 4
    A = np.vstack([np.eye(n), np.tril(np.ones((n, n)))])
    lo, hi = np.full(2 * n, -0.3), np.full(2 * n, 0.3)
    M = rng.normal(size=(n, n))
    P1, P2 = M @ M.T + np.eye(n), M.T @ M + 0.5 * np.eye(n)
    q = rng.normal(size=n)
    warm = solvers.get_solver(name)
    warm.setup(solvers.QP(P1, q, A, lo, hi))
    warm.solve()
    warm.update_trusted_hessian(P2)
    exact = "casadi:qpoases" if "casadi:qpoases" in solvers.available() else name
    fresh = solvers.get_solver(exact)
    fresh.setup(solvers.QP(P2, q, A, lo, hi))
    np.testing.assert_allclose(warm.solve().x, fresh.solve().x, atol=1e-5)
    with pytest.raises(solvers.ProblemError, match="P"):
        warm.update_trusted_hessian(np.full((n, n), np.nan))


# -- RLS: the unrolled update against the textbook dense one --------------------------------
@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_unrolled_bierman_equals_the_dense_update(n: int) -> None:
    """P+ = (P - P φ φ' P / (λ + φ' P φ)) / λ, θ+ = θ + P+ φ ε (the forgetting form of eqs
    9-11), from the UD factors the generated code returns."""
    rng = np.random.default_rng(n)
    lam = 0.97
    M = np.triu(rng.normal(size=(n, n)), 1) + np.eye(n)
    d = rng.random(n) + 0.5
    P = (M * d) @ M.T
    theta = rng.normal(size=n)
    phi = rng.normal(size=n)
    y = float(rng.normal())
    U_new, d_new, th_new, _alpha, tr = _bierman(n)(
        M.ravel().tolist(), d.tolist(), theta.tolist(), phi.tolist(), y, 1.0 / lam
    )
    P_ref = (P - np.outer(P @ phi, phi @ P) / (lam + phi @ P @ phi)) / lam
    U = np.array(U_new).reshape(n, n)
    np.testing.assert_allclose((U * np.array(d_new)) @ U.T, P_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(th_new, theta + P_ref @ phi * (y - phi @ theta), rtol=1e-10)
    assert tr == pytest.approx(np.trace(P_ref), rel=1e-12)


# -- the adaptive step -------------------------------------------------------------------------
def _adaptive_run(steps: int, **kwargs: object) -> tuple[AdaptiveDMC, list[dict[str, object]]]:
    ctl = AdaptiveDMC(
        p=5,
        c=5,
        r=0.01,
        constraints=CONS,
        solver="daqp",
        supervisor=MEASURED_RULE,
        dither=0.02,
        **kwargs,  # type: ignore[arg-type]
    )
    y = [0.0, 0.0]
    u = [0.0]
    fields = []
    for k in range(steps):
        u.append(ctl.step(y[-1], (1.0, 0.0, -0.8, 0.3)[(k // 100) % 4]))
        fields.append(ctl.trace_fields())
        d = 0.3 if k > steps // 2 else 0.0
        y.append(1.80 * y[-1] - 0.8050 * y[-2] + 0.0050 * (u[-1] + d))
    return ctl, fields


def test_adaptive_history_is_a_bounded_ring() -> None:
    ctl, fields = _adaptive_run(300, history_length=50)
    h = ctl.history
    assert len(h) == 50 and h.n_total == 300
    np.testing.assert_array_equal(h["theta"], np.array([f["theta"] for f in fields[-50:]]))
    assert list(h["mode"]) == [f["mode"] for f in fields[-50:]]
    np.testing.assert_array_equal(h["trace_P"], [f["trace_P"] for f in fields[-50:]])


def test_refresh_installs_the_step_response_of_the_estimate() -> None:
    """In disturbance mode the model installed is the step response of the estimate θ̂ at the
    sample it was prepared (scipy.signal.lfilter of the ARX, independent of CasADi)."""
    ctl = AdaptiveDMC(
        p=5,
        c=5,
        r=0.01,
        constraints=CONS,
        solver="daqp",
        supervisor=MEASURED_RULE,
        dither=0.02,
        refresh=5,
    )
    y, u = [0.0, 0.0], [0.0]
    checked = 0
    prepared_theta = None
    for k in range(1600):
        pending_before = ctl._pending
        u.append(ctl.step(y[-1], (1.0, 0.0, -0.8, 0.3)[(k // 100) % 4]))
        if ctl._pending is not None and ctl._pending is not pending_before:
            prepared_theta = np.array(ctl.rls.theta)
        elif pending_before is not None and ctl._pending is None and ctl.mode == "disturbance":
            assert prepared_theta is not None
            a, b = prepared_theta[:2], prepared_theta[2:]
            n = ctl.dmc.step_response_.size
            ref = scipy.signal.lfilter(np.r_[0.0, b], np.r_[1.0, a], np.ones(n + 1))[1:]
            np.testing.assert_allclose(ctl.dmc.step_response_, ref, rtol=1e-9, atol=1e-12)
            checked += 1
        d = 0.3 if k > 800 else 0.0
        y.append(1.80 * y[-1] - 0.8050 * y[-2] + 0.0050 * (u[-1] + d))
    assert checked >= 3, f"only {checked} refreshes seen (mode share too small?)"


# -- defaults and scalars ------------------------------------------------------------------
def test_auto_is_daqp_when_installed() -> None:
    assert resolve_solver("auto") == ("daqp" if "daqp" in solvers.available() else "osqp")
    s = _stable_step(np.random.default_rng(1), 40)
    assert DMC(s, 10, 3, 0.1, constraints=CONS, solver="auto").solver == resolve_solver("auto")


@pytest.mark.parametrize("kind", [np.float64, np.float32, int, float])
def test_numpy_and_int_setpoints_act_like_floats(kind: type) -> None:
    s = _stable_step(np.random.default_rng(2), 40)
    a = DMC(s, 10, 3, 0.1, constraints=CONS, alpha=0.5)
    b = DMC(s, 10, 3, 0.1, constraints=CONS, alpha=0.5)
    for k, y in enumerate(np.linspace(0, 2, 30)):
        sp = kind(2 if k < 15 else -1)
        assert a.step(y, sp) == b.step(y, float(sp))


def test_prepared_model_is_a_frozen_record() -> None:
    s = _stable_step(np.random.default_rng(4), 40)
    m = DMC(s, 10, 3, 0.1, constraints=CONS).prepare_step_response(s)
    assert isinstance(m, PreparedModel)
    with pytest.raises(AttributeError):
        m.H = np.zeros(1)  # type: ignore[misc]
    assert not m.s.flags.writeable
    assert ARXModel  # (imported for the reader: the refresh tests use the ARX form)


# -- the bench and soak commands -------------------------------------------------------------
def test_bench_adaptive_reports_every_part(capsys: pytest.CaptureFixture[str]) -> None:
    from admc.apps.cli import main

    assert main(["bench", "adaptive", "--steps", "400"]) == 0
    out = capsys.readouterr().out
    for part in ("rls", "poles", "supervisor", "model", "dmc", "record"):
        assert f"| {part} |" in out


def test_bench_peers_hand_loops_agree_with_admc() -> None:
    """The hand-written DMC loops on raw DAQP/OSQP and cvxpy's parametrised problem give the
    first move the exact reference (DAQP) gives, each within its tolerance: an independent check
    of admc's controller and of the benchmark's formulation."""
    from admc.apps.bench import peers as bench_peers

    names = ("admc:daqp", "hand:daqp", "admc:osqp", "hand:osqp", "cvxpy:osqp", "qpsolvers:daqp")
    rows = bench_peers.run(5, 5, 150, names)
    assert [r.contender for r in rows] == list(names)
    for r in rows:
        assert r.calls > 0 and r.agrees, r
    assert rows[0].max_first_move_error == 0.0  # the driver's own controller


def test_bench_peers_c_step_moves_equal_the_python_step() -> None:
    """``admc-c:daqp`` (``DMC(engine="c")``) is fed as ``admc:daqp`` is; over a short replay
    (constrained steps included) its first moves equal the Python step's (the driver's, which
    ``admc:daqp`` reproduces exactly) to 1e-12."""
    from admc.apps.bench import peers as bench_peers
    from admc.codegen.build import compiler

    if compiler() is None:
        pytest.skip("no C compiler on this machine")
    rows = bench_peers.run(5, 5, 200, ("admc:daqp", "admc-c:daqp"))
    py, cc = rows
    assert py.max_first_move_error == 0.0
    assert cc.contender == "admc-c:daqp" and cc.calls == py.calls > 0 and not cc.note
    assert cc.max_first_move_error <= 1e-12, cc
    assert np.isfinite(cc.qp_median_us)  # the replay had constrained steps


def test_bench_peers_cvxpygen_matches_the_reference() -> None:
    """CVXPYgen's generated C for cvxpy:osqp's problem (generated once into the admc cache
    folder), with OSQP and with QOCO, gives the exact first move within its tolerance on every
    step and reports its own solve time besides the Python call's. Both modules load in one
    process (each has its own prefix: pybind11 registers their types process-wide)."""
    pytest.importorskip("cvxpygen", reason="cvxpygen not installed (the bench extra)")
    from admc.apps.bench import peers as bench_peers

    rows = bench_peers.run(5, 5, 120, ("admc:daqp", "cvxpygen:osqp", "cvxpygen:qocogen"))
    table = bench_peers.to_markdown(rows)
    for row in rows[1:]:
        assert not row.note, row.note
        assert row.calls > 0 and row.agrees, row
        assert 0 < row.own_median_us <= row.median_us
        assert f"{row.contender} at p = 5, c = 5: its own solve time" in table


def test_bench_peers_lists_a_missing_cvxpygen(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without CVXPYgen the contender is a row saying so, as for the other packages."""
    import builtins

    from admc.apps.bench import peers as bench_peers

    real_import = builtins.__import__

    def no_cvxpygen(name: str, *args: object, **kwargs: object) -> object:
        if name.split(".")[0] == "cvxpygen":
            raise ModuleNotFoundError("No module named 'cvxpygen'", name="cvxpygen")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_cvxpygen)
    (row,) = bench_peers.run(5, 5, 30, ("cvxpygen:osqp",))
    assert row.note == "not installed (cvxpygen)" and row.calls == 0
    assert "not installed (cvxpygen)" in bench_peers.to_markdown([row])


def test_bench_peers_lists_a_failed_cvxpygen_build(monkeypatch: pytest.MonkeyPatch) -> None:
    """A generation or compilation that fails is a row saying so (no traceback)."""
    from admc.apps.bench import contenders
    from admc.apps.bench import peers as bench_peers

    def failed(name: str, cq: object, s: object) -> object:
        raise contenders.CvxpygenBuildError("compiling failed (no extension built)")

    monkeypatch.setattr(bench_peers, "_make", failed)
    (row,) = bench_peers.run(5, 5, 30, ("cvxpygen:osqp",))
    assert row.note == "not built: compiling failed (no extension built)" and row.calls == 0


def test_bench_peers_rejects_an_unknown_contender(capsys: pytest.CaptureFixture[str]) -> None:
    from admc.apps.cli import main

    assert main(["bench", "peers", "--contender", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--contender" in err and "Traceback" not in err


def test_soak_command_reports_the_contract(capsys: pytest.CaptureFixture[str]) -> None:
    from admc.apps.cli import main

    assert main(["soak", "--loop", "adaptive", "--steps", "500"]) == 0
    assert "| yes |" in capsys.readouterr().out
