"""DMC's eq. (17) disturbance term, known inputs and the free-response re-prediction.

Independent references: the linear PID loop (command to altitude,
:func:`admc.models.pid.altitude_closed_loop`, and force to altitude,
:func:`admc.linear.force_transfer_functions`) simulated here by ``scipy.signal.lfilter`` of its
transfer functions, and the free response written as an explicit double sum over the applied
moves and disturbance changes.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from admc import DMC, Constraints, OutputConstraint, ProblemError
from admc.models.linear import force_responses, force_transfer_functions, loop_model
from admc.models.pid import altitude_closed_loop, altitude_pid
from admc.models.quadrotor import QuadrotorParams
from tests.conftest import arx_step_response, loop_dynamic_matrix

GAINS = altitude_pid().gains
PARAMS = QuadrotorParams()
H0 = 1.0
P, C = 20, 5
#: model length: longer than every run below plus the horizon, so no move is ever older than
#: the model and the truncation cannot enter (the plant below is the untruncated loop)
N_MODEL = 400
LIMITS = Constraints(u_min=0.0, u_max=20.0, du_min=-0.05, du_max=0.05)


def _ba(tf) -> tuple[np.ndarray, np.ndarray]:
    """A proper discrete transfer function N(z)/D(z) as lfilter's (b, a) in powers of z^-1."""
    num = np.ravel(np.asarray(tf.num[0][0], dtype=float))
    den = np.ravel(np.asarray(tf.den[0][0], dtype=float))
    return np.r_[np.zeros(den.size - num.size), num], den


@lru_cache(maxsize=1)
def _loop():
    """(s, sd) of the DMC (the project's functions) and (bT, aT, bF, aF) of the plant."""
    s = loop_model(GAINS).step_response(N_MODEL)
    sd, _ = force_responses(GAINS, n=N_MODEL)
    bT, aT = _ba(altitude_closed_loop(GAINS, PARAMS))
    bF, aF = _ba(force_transfer_functions(GAINS, PARAMS)[0])
    return s, sd, (bT, aT, bF, aF)


def _run_linear_plant(feed: bool, d_step: float = -1.0, k0: int = 40, n: int = 150):
    """The DMC on the linear loop with a step force ``d_step`` from sample ``k0`` (held over each
    sample, like the simulator's). At each sample, after ``feed_forward`` (if ``feed``) and before
    ``step``: the DMC's p-step prediction with no further move, eq. (19)
    ``y0[1..p] + (y - y0[0])``, and the plant's true future with the command and the force held,
    by lfilter. Returns (errors true - predicted [n, p], commands)."""
    s, sd, (bT, aT, bF, aF) = _loop()
    dmc = DMC(s, P, C, 0.01, alpha=0.9, constraints=LIMITS, solver="daqp", u0=H0,
              disturbance_response=sd)  # fmt: skip
    u = np.zeros(n + P + 1)  # command deviation from H0 at each sample
    d = np.zeros(n + P + 1)
    err = np.empty((n, P))
    cmds = np.empty(n)
    for k in range(n):
        d[k] = d_step if k >= k0 else 0.0
        # strictly proper: y(k) depends on u(0..k-1), d(0..k-1) only
        y = H0 + lfilter(bT, aT, u[: k + 1])[k] + lfilter(bF, aF, d[: k + 1])[k]
        if feed:
            dmc.feed_forward(d[k])
        fr = dmc.free_response
        predicted = fr[1 : P + 1] + (y - fr[0])
        uh = u[: k + P + 1].copy()
        uh[k:] = u[k - 1] if k else 0.0
        dh = d[: k + P + 1].copy()
        dh[k:] = d[k]
        true = H0 + lfilter(bT, aT, uh)[k + 1 :] + lfilter(bF, aF, dh)[k + 1 :]
        err[k] = true - predicted
        cmds[k] = dmc.step(y, H0)
        u[k] = cmds[k] - H0
    return err, cmds


def test_feed_forward_predicts_the_linear_loop_exactly_after_a_step_force() -> None:
    """With feed_forward(d) from the onset the prediction over the whole horizon equals the
    lfilter-simulated future of the loop at every sample, before and after the force."""
    err, cmds = _run_linear_plant(feed=True)
    assert np.abs(err).max() < 1e-9
    # not a vacuous agreement: the DMC did move against the force (a -1 N force)
    assert cmds[40:].max() - H0 > 1e-2


def test_without_feed_forward_the_error_is_the_known_disturbance_response() -> None:
    """Eq. (19) alone: the correction y - y0[0] = d sd(m) (m samples after the onset) is taken
    as constant over the horizon, so the error at i steps ahead is d (sd(m + i) - sd(m)) with
    sd the force response, here lfilter of the force transfer function on a unit step."""
    d_step, k0, n = -1.0, 40, 150
    err, _ = _run_linear_plant(feed=False, d_step=d_step, k0=k0, n=n)
    _, _, (_, _, bF, aF) = _loop()
    sd = lfilter(bF, aF, np.ones(n + P + 1))  # sd[j] = altitude j samples after the step
    assert sd[0] == 0.0
    expected = np.zeros((n, P))
    for k in range(k0, n):
        m = k - k0
        expected[k] = d_step * (sd[m + 1 : m + P + 1] - sd[m])
    np.testing.assert_allclose(err, expected, rtol=0, atol=1e-9)
    # at the onset the error grows over the whole horizon (sd peaks later than p samples)
    at_onset = np.abs(err[k0])
    assert np.all(np.diff(at_onset) > 0)
    assert at_onset[-1] == pytest.approx(abs(d_step) * sd[P], rel=1e-9)
    assert at_onset[-1] > 0.05  # metres: 5 cm mispredicted 0.5 s ahead
    assert np.abs(err[:k0]).max() < 1e-9  # before the force the prediction is exact


def _small_dmc(s: np.ndarray, **kw) -> DMC:
    kw.setdefault("constraints", Constraints(-100.0, 100.0, -10.0, 10.0))
    return DMC(s, 10, 3, 0.1, solver="daqp", u0=0.5, **kw)


S_A = arx_step_response([-1.5, 0.56], [0.06], 25)  # DC gain 1, poles 0.8, 0.7
S_B = arx_step_response([-1.2, 0.35], [0.2], 25)  # DC gain 1.33, poles 0.7, 0.5
SD = arx_step_response([-0.6], [0.3], 12)  # shorter than the model: settled beyond 12


def _ext(s: np.ndarray, m: int) -> np.ndarray:
    return np.r_[s, np.full(m - s.size, s[-1])]


def test_add_known_input_shifts_like_a_move_but_keeps_u_prev() -> None:
    a, b = _small_dmc(S_A), _small_dmc(S_A)
    rng = np.random.default_rng(1)
    for _ in range(12):
        y, sp = rng.normal(), rng.normal()
        assert a.step(y, sp) == b.step(y, sp)
    u = a.u_prev
    before = a.free_response
    a.add_known_input(0.3)  # a dither the plant gets on top of the DMC's input
    b.record_applied(u + 0.3)  # the same input change, as a move b applied
    m = before.size  # max(N, p + 1) = 25
    np.testing.assert_allclose(a.free_response - before, 0.3 * _ext(S_A, m), rtol=0, atol=1e-13)
    np.testing.assert_allclose(a.free_response, b.free_response, rtol=0, atol=1e-13)
    assert a.u_prev == u and b.u_prev == pytest.approx(u + 0.3)
    # from here on both choose the same moves (same prediction, no bound active)
    for _ in range(5):
        y, sp = rng.normal(), rng.normal()
        ua_prev, ub_prev = a.u_prev, b.u_prev
        assert a.step(y, sp) - ua_prev == pytest.approx(b.step(y, sp) - ub_prev, abs=1e-12)
    # ignored: zero, non-finite, huge
    fr = a.free_response
    for bad in (0.0, math.nan, math.inf, -math.inf, 1e100, 1e308):
        a.add_known_input(bad)
    np.testing.assert_array_equal(a.free_response, fr)


def _free_by_sum(s, sd, y_first, moves, dd, m) -> np.ndarray:
    """y0(K + i), i < m, after K samples: y_first + sum_j s(K+i-j) du(j) + sum_j sd(K+i-j) dd(j),
    every response settled at its last value beyond its length (1-based s(t), t = K+i-j >= 1)."""
    K = len(moves)
    out = np.full(m, float(y_first))
    for i in range(m):
        for j in range(K):
            t = K + i - j
            out[i] += s[min(t, s.size) - 1] * moves[j]
            out[i] += sd[min(t, sd.size) - 1] * dd[j]
    return out


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(30, 70))
def test_set_step_response_repredicts_from_the_move_history(seed: int, K: int) -> None:
    """After K samples (more than the model length, so some moves are settled history) of
    moves, record_applied corrections, known inputs and fed-forward disturbances, swapping
    the model re-predicts the input part with the new model: the free response equals the
    explicit sum with S_B, and that of a fresh DMC on S_B forced through the same inputs."""
    rng = np.random.default_rng(seed)
    cons = Constraints(-3.0, 3.0, -0.4, 0.4)
    kw = {"constraints": cons, "disturbance_response": SD}
    a1, a2, fresh = _small_dmc(S_A, **kw), _small_dmc(S_A, **kw), _small_dmc(S_B, **kw)
    ys, u_prev, d_prev = [], 0.5, 0.0
    moves, dd = [], []
    for _ in range(K):
        y, sp = rng.normal(0.0, 1.0), rng.normal(0.0, 2.0)
        ys.append(y)
        # (from the second sample on; a level given before the first step is tested below)
        d = float(rng.normal()) if ys[1:] and rng.random() < 0.3 else d_prev
        for dmc in (a1, a2, fresh):
            dmc.feed_forward(d)
        u = a1.step(y, sp)
        a2.step(y, sp)
        fresh.step(y, sp)
        if rng.random() < 0.3:  # the actuator applied something else
            u = float(np.clip(u + rng.normal(0.0, 0.2), -3.0, 3.0))
            a1.record_applied(u)
            a2.record_applied(u)
        fresh.record_applied(u)  # the fresh DMC is forced through a1's input sequence
        delta = float(rng.normal(0.0, 0.05)) if rng.random() < 0.2 else 0.0
        for dmc in (a1, a2, fresh):
            dmc.add_known_input(delta)
        moves.append(u - u_prev + delta)
        dd.append(d - d_prev)
        u_prev, d_prev = u, d
    m = a1.free_response.size
    old = _free_by_sum(S_A, SD, ys[0], moves, dd, m)
    np.testing.assert_allclose(a1.free_response, old, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(a2.free_response, a1.free_response)
    a1.set_step_response(S_B)
    a2.set_step_response(S_B, repredict=False)
    new = _free_by_sum(S_B, SD, ys[0], moves, dd, m)
    np.testing.assert_allclose(a1.free_response, new, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a1.free_response, fresh.free_response, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a2.free_response, old, rtol=0, atol=1e-10)  # kept
    np.testing.assert_array_equal(a1.G, loop_dynamic_matrix(S_B, 10, 3))
    # same model, prediction and input: the next command is the fresh DMC's
    y, sp = rng.normal(), rng.normal()
    assert a1.step(y, sp) == pytest.approx(fresh.step(y, sp), abs=1e-9)


def test_feed_forward_without_disturbance_response_is_a_no_op() -> None:
    a, b = _small_dmc(S_A), _small_dmc(S_A)
    for k in range(5):
        a.step(0.1 * k, 1.0)
        b.step(0.1 * k, 1.0)
    fr = a.free_response
    a.feed_forward(2.0)
    np.testing.assert_array_equal(a.free_response, fr)
    assert a.disturbance == 0.0
    assert a.step(0.3, 1.0) == b.step(0.3, 1.0)


def test_feed_forward_ignores_non_finite_and_huge_levels() -> None:
    a = _small_dmc(S_A, disturbance_response=SD)
    a.step(0.0, 0.5)
    fr = a.free_response
    for bad in (math.nan, math.inf, -math.inf, 1e100, -1e308):
        a.feed_forward(bad)
        np.testing.assert_array_equal(a.free_response, fr)
        assert a.disturbance == 0.0
    # the next valid level counts from the last valid one (0): y0[i] += sd(i) * 0.5, y0[0] kept
    a.feed_forward(0.5)
    sd_vec = np.r_[0.0, _ext(SD, fr.size - 1)]
    np.testing.assert_allclose(a.free_response - fr, 0.5 * sd_vec, rtol=0, atol=1e-15)
    assert a.disturbance == 0.5
    a.feed_forward(0.5)  # no change: nothing added
    np.testing.assert_allclose(a.free_response - fr, 0.5 * sd_vec, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "bad", [[math.nan], [], "abc", ["a", "b"], [1.0, math.inf], [1e100], [[1.0], [object()]]]
)
def test_bad_disturbance_response_raises_naming_the_field(bad) -> None:
    with pytest.raises(ProblemError, match="disturbance_response"):
        _small_dmc(S_A, disturbance_response=bad)
    oc = OutputConstraint(np.linspace(0.0, 1.0, 10), lower=-5.0, upper=5.0)
    with pytest.raises(ProblemError, match="disturbance_output_response"):
        _small_dmc(S_A, output_constraint=oc, disturbance_response=SD,
                   disturbance_output_response=bad)  # fmt: skip


def test_feed_forward_before_the_first_step_is_not_lost() -> None:
    s, sd, _ = _loop()

    def make() -> DMC:
        return DMC(s, P, C, 0.01, solver="daqp", u0=H0, disturbance_response=sd)

    told_y, default = make(), make()
    told_y.reset(y=H0)  # at rest at H0: the same state the first measurement gives
    for dmc in (told_y, default):
        dmc.feed_forward(-1.0)
    assert default.step(H0, H0) == pytest.approx(told_y.step(H0, H0), abs=1e-12)


def test_set_alpha_validates_and_equals_a_dmc_built_with_it() -> None:
    a, b = _small_dmc(S_A), _small_dmc(S_A, alpha=0.6)
    a.set_alpha(0.6)
    for k in range(8):
        assert a.step(0.05 * k, 1.0) == b.step(0.05 * k, 1.0)
    for bad in (1.0, -0.1, math.nan, "x", None):
        with pytest.raises(ProblemError, match="alpha"):
            a.set_alpha(bad)  # type: ignore[arg-type]
    assert a.alpha == 0.6
