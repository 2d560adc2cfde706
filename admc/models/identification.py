"""ARX identification by least squares, and the experiment the paper runs to get its data (§2.2)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from .._validate import MAX_MAGNITUDE, choice, instance, integer, real, vector
from ..exceptions import ProblemError
from .arx import ARXModel, arx_regressors
from .pid import PID, altitude_pid
from .quadrotor import Quadrotor


def identify_arx(u: np.ndarray, y: np.ndarray, na: int, nb: int, dt: float) -> ARXModel:
    """Least-squares ARX fit, eqs (3)-(5).

    Minimises :math:`\\sum_k (y(k) - \\varphi(k)^\\top\\theta)^2` with

    :math:`\\varphi(k) = [-y(k-1) \\dots -y(k-n_a), u(k-1) \\dots u(k-n_b)]`. Use deviation
    variables (subtract the operating point) so that the model has no offset term, like the
    paper's eqs (6)-(7). Solved with ``numpy.linalg.lstsq`` (an orthogonal factorisation, not the
    normal equations).
    """
    integer("na", na, low=0)
    integer("nb", nb, low=1)  # an ARX model needs b_1
    dt = real("dt", dt, low=0.0, low_open=True)
    Phi, Y = arx_regressors(u, y, na, nb)  # validates u, y (finite, below 1e100)
    if Phi.shape[0] < Phi.shape[1]:
        raise ProblemError(f"u, y: need at least {Phi.shape[1] + max(na, nb)} samples")
    try:
        theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    except np.linalg.LinAlgError as err:  # SVD did not converge
        raise ProblemError(f"u, y: the least-squares fit failed ({err})") from err
    if not (np.isfinite(theta).all() and np.abs(theta).max() < MAX_MAGNITUDE):
        raise ProblemError("u, y: the fitted parameters are not representable (degenerate data)")
    return ARXModel.from_theta(theta, na, nb, dt)


def fit_percent(model: ARXModel, u: np.ndarray, y: np.ndarray) -> float:
    """Simulation fit (NRMSE, %) of ``model`` on a record, the figure MATLAB's ``compare`` reports.

    .. math::

        \\mathrm{fit} = 100\\,\\Big(1 - \\frac{\\lVert y - \\hat y\\rVert}
                                     {\\lVert y - \\bar y\\rVert}\\Big)

    with :math:`\\hat y` the model's free-run simulation from rest (not one-step prediction).
    """
    instance("model", model, ARXModel, "an admc.ARXModel")
    u = vector("u", u, min_length=2, max_abs=MAX_MAGNITUDE)
    y = vector("y", y, min_length=2, max_abs=MAX_MAGNITUDE)
    if u.shape != y.shape or u.ndim != 1:
        raise ProblemError(f"u, y: need equal 1-d shapes, got {u.shape} and {y.shape}")
    y_hat = model.simulate(u)
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0:
        raise ProblemError("y: constant record, fit undefined")
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / den)


@dataclass(frozen=True)
class Experiment:
    """Input-output record of the PID-stabilised quadrotor, in deviation variables.

    ``u`` is the altitude command minus ``h0``, ``y`` the altitude minus ``h0``. ``thrust_demand``
    is the thrust the PID asked for at each sample (its unclamped sum :math:`v_k`, see
    :mod:`admc.models.pid`) and ``thrust`` the thrust the plant applied
    (``plant.last_applied[0]``), in N.
    ``thrust_initial`` is the thrust applied before sample 0 (the slew limiter's start),
    ``max_thrust`` and ``max_thrust_step`` the plant's limits :math:`T_{max}` and
    :math:`\\dot T_{max}\\,\\Delta t`.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    kind: str
    thrust_demand: np.ndarray
    thrust: np.ndarray
    thrust_initial: float
    max_thrust: float
    max_thrust_step: float

    @property
    def saturated(self) -> np.ndarray:
        """Per sample: the demand left :math:`[0, T_{max}]` or moved more than
        :math:`\\dot T_{max}\\,\\Delta t` from the previous applied thrust (the plant clipped it).

        .. math::

            v_k < 0 \\;\\lor\\; v_k > T_{max} \\;\\lor\\;
            |v_k - u^{applied}_{k-1}| > \\dot T_{max}\\,\\Delta t
        """
        v = self.thrust_demand
        prev = np.r_[self.thrust_initial, self.thrust[:-1]]
        out_of_range = (v < 0.0) | (v > self.max_thrust)
        too_fast = np.abs(v - prev) > self.max_thrust_step
        return np.asarray(out_of_range | too_fast, dtype=bool)

    @property
    def n_saturated(self) -> int:
        """Number of samples in :attr:`saturated` (0: the loop stayed linear throughout)."""
        return int(np.count_nonzero(self.saturated))


def excitation(
    kind: Literal["step", "prbs"], n: int, amplitude: float = 0.5, hold: int = 20, seed: int = 0
) -> np.ndarray:
    """A step (from sample 10) or a PRBS (``scipy.signal.max_len_seq``, each bit held ``hold``
    samples, random start from ``seed``) of the given amplitude."""
    from scipy.signal import max_len_seq

    choice("kind", kind, ("step", "prbs"))
    n = integer("n", n, low=0, high=10**9)
    amplitude = real("amplitude", amplitude, max_abs=MAX_MAGNITUDE)
    hold = integer("hold", hold, low=1, high=10**9)
    seed = integer("seed", seed, low=0)
    if kind == "step":
        u = np.zeros(n)
        u[10:] = amplitude
        return u
    if kind == "prbs":
        bits = max(4, math.ceil(math.log2(n / hold + 1)))
        state = np.random.default_rng(seed).integers(0, 2, bits)
        state[0] = 1  # an all-zero register would stay zero
        seq = max_len_seq(bits, state=state)[0]
        u = amplitude * (2.0 * np.repeat(seq, hold)[:n] - 1.0)
        return np.asarray(np.r_[u, np.zeros(max(0, n - u.size))], dtype=np.float64)
    raise ProblemError(f"kind: must be 'step' or 'prbs', got {kind!r}")


def run_experiment(
    kind: Literal["step", "prbs"] = "prbs",
    dt: float = 0.025,
    t_end: float = 60.0,
    amplitude: float = 0.02,
    hold_time: float = 0.5,
    h0: float = 1.0,
    seed: int = 0,
    plant: Quadrotor | None = None,
    pid: PID | None = None,
) -> Experiment:
    """Excite the stabilised plant as the paper does (§2.2: a step; a PWM/PRBS for richness).

    The PID closes the altitude loop; the excitation is added to its altitude command. The
    default amplitude, 2 cm, keeps the loop linear: the thrust steps it asks for reach about a
    third of the slew limit (:attr:`Experiment.n_saturated` is 0), where the paper-like 0.5 m
    drives the thrust into its bounds and slew limit on about one sample in six (docs/loops.md).
    """
    plant = plant or Quadrotor()
    pid = pid or altitude_pid(plant.params, dt)
    n = round(t_end / dt)
    u = excitation(kind, n, amplitude, max(1, round(hold_time / dt)), seed)
    plant.reset(h0)
    pid.reset()
    thrust_initial = float(plant.last_applied[0])
    y, demand, applied = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        h = plant.altitude()
        y[k] = h - h0
        thrust = pid.step(h, h0 + u[k])
        demand[k] = pid.last_unsaturated  # before the PID's own clamp to [0, T_max]
        plant.step(thrust, dt)
        applied[k] = float(plant.last_applied[0])
        pid.record_applied(applied[k])
    p = plant.params
    return Experiment(
        np.arange(n) * dt,
        u,
        y,
        dt,
        kind,
        thrust_demand=demand,
        thrust=applied,
        thrust_initial=thrust_initial,
        max_thrust=p.max_thrust,
        max_thrust_step=p.thrust_slew_rate * dt,
    )


#: Candidate orders of :func:`select_order`: ARX(n, n) for n = 1..6 (the loop is 4th order).
DEFAULT_ORDERS: tuple[tuple[int, int], ...] = tuple((n, n) for n in range(1, 7))


@dataclass(frozen=True)
class OrderSelection:
    """Result of :func:`select_order`: one row per candidate ``(na, nb)``, and the choice.

    ``fit_train`` and ``fit_validation`` are :func:`fit_percent` on the training and held-out
    records (``-inf`` where the free-run simulation overflowed); ``chosen`` indexes the rows.
    """

    orders: tuple[tuple[int, int], ...]
    models: tuple[ARXModel, ...]
    fit_train: tuple[float, ...]
    fit_validation: tuple[float, ...]
    tol: float
    chosen: int

    @property
    def order(self) -> tuple[int, int]:
        """The chosen ``(na, nb)``."""
        return self.orders[self.chosen]

    @property
    def model(self) -> ARXModel:
        """The chosen model."""
        return self.models[self.chosen]


def _fit_or_inf(model: ARXModel, u: np.ndarray, y: np.ndarray) -> float:
    # an unstable candidate overflows in free run: it is the worst fit, not an error
    with np.errstate(over="ignore", invalid="ignore"):
        fit = fit_percent(model, u, y)
    return fit if math.isfinite(fit) else -math.inf


def select_order(
    u: np.ndarray,
    y: np.ndarray,
    u_val: np.ndarray,
    y_val: np.ndarray,
    dt: float,
    orders: Sequence[tuple[int, int]] = DEFAULT_ORDERS,
    tol: float = 0.5,
) -> OrderSelection:
    """Fit each candidate ARX order on ``(u, y)`` and choose on the held-out ``(u_val, y_val)``.

    The criterion: the candidate with the fewest parameters :math:`n_a + n_b` (the first listed
    among equals) whose held-out free-run fit is within ``tol`` percentage points of the best,

    .. math::

        \\hat n = \\min\\{n_a + n_b : \\mathrm{fit}_{val}(n_a, n_b) \\ge
                     \\max \\mathrm{fit}_{val} - \\mathrm{tol}\\}.

    Free run on other data scores what DMC uses, multi-step prediction (the step response),
    and penalises an over-fitted order; the tolerance takes the most parsimonious order that
    does as well. AIC/BIC on the one-step residuals would not work on noise-free records: for
    every order at or above the true one the residual variance is rounding noise
    (:math:`\\sim 10^{-20}`), so its logarithm, and the choice, are arbitrary.
    """
    tol_f = float(tol)
    if not (math.isfinite(tol_f) and tol_f >= 0.0):
        raise ProblemError(f"tol: must be finite and >= 0 (percentage points), got {tol!r}")
    cands = tuple((na, nb) for na, nb in orders)
    if not cands:
        raise ProblemError("orders: need at least one (na, nb) candidate")
    models = tuple(identify_arx(u, y, na, nb, dt) for na, nb in cands)
    fit_train = tuple(_fit_or_inf(m, np.asarray(u), np.asarray(y)) for m in models)
    fit_val = tuple(_fit_or_inf(m, np.asarray(u_val), np.asarray(y_val)) for m in models)
    best = max(fit_val)
    if best == -math.inf:
        raise ProblemError("orders: every candidate diverges in free run on the validation data")
    good = [i for i, f in enumerate(fit_val) if f >= best - tol_f]
    chosen = min(good, key=lambda i: (sum(cands[i]), i))
    return OrderSelection(cands, models, fit_train, fit_val, tol_f, chosen)


def identify_plant(
    dt: float = 0.025,
    na: int | None = None,
    nb: int | None = None,
    seed: int = 0,
    *,
    allow_saturation: bool = False,
    orders: Sequence[tuple[int, int]] = DEFAULT_ORDERS,
    tol: float = 0.5,
    **experiment: Any,
) -> tuple[ARXModel, dict[str, float]]:
    """Identify the stabilised loop from a PRBS run and report fit % on held-out data.

    Fits on a PRBS record (:func:`run_experiment`, default 2 cm), scores on an independent PRBS
    record (seed + 1) and on a step of the same amplitude. With ``na = nb = None`` the order is
    chosen by :func:`select_order` on the held-out PRBS (ARX(4, 4) for the default loop, which is
    exact); ``na=2, nb=1`` is the paper's structure (eqs 6-7).

    Returns the model and ``{"fit_train", "fit_validation", "fit_step", "na", "nb",
    "n_saturated"}`` (``n_saturated`` summed over the three records).

    Raises
    ------
    ProblemError
        If any record saturated the thrust (bounds or slew limit) and ``allow_saturation`` is
        False: the input is at fault (``amplitude`` too large for the plant's limits), and a
        linear model of a clipped loop is wrong however well it fits. An error, not a warning,
        because the model is cached and reused (:func:`admc.sim.loops.identified_model`), where a
        warning would be seen once, if at all.
    """
    if (na is None) != (nb is None):
        raise ProblemError(f"na, nb: give both or neither, got na={na!r}, nb={nb!r}")
    train = run_experiment("prbs", dt=dt, seed=seed, **experiment)
    val = run_experiment("prbs", dt=dt, seed=seed + 1, **experiment)
    step_kwargs = {k: v for k, v in experiment.items() if k != "t_end"}
    step = run_experiment("step", dt=dt, t_end=20.0, **step_kwargs)
    n_saturated = train.n_saturated + val.n_saturated + step.n_saturated
    if n_saturated and not allow_saturation:
        raise ProblemError(
            f"amplitude: the experiment saturated the thrust on {n_saturated} samples "
            f"(train {train.n_saturated}, validation {val.n_saturated}, step "
            f"{step.n_saturated}); lower the amplitude or pass allow_saturation=True"
        )
    if na is None or nb is None:
        model = select_order(train.u, train.y, val.u, val.y, dt, orders, tol).model
    else:
        model = identify_arx(train.u, train.y, na, nb, dt)
    return model, {
        "fit_train": fit_percent(model, train.u, train.y),
        "fit_validation": fit_percent(model, val.u, val.y),
        "fit_step": fit_percent(model, step.u, step.y),
        "na": model.na,
        "nb": model.nb,
        "n_saturated": n_saturated,
    }
