"""ARX identification by least squares, and the experiment the paper runs to get its data (§2.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.signal import max_len_seq

from .arx import ARXModel
from .exceptions import ProblemError
from .pid import PID, altitude_pid
from .quadrotor import Quadrotor
from .rls import arx_regressors


def identify_arx(u: np.ndarray, y: np.ndarray, na: int, nb: int, dt: float) -> ARXModel:
    """Least-squares ARX fit, eqs (3)-(5).

    Minimises :math:`\\sum_k (y(k) - \\varphi(k)^\\top\\theta)^2` with

    :math:`\\varphi(k) = [-y(k-1) \\dots -y(k-n_a), u(k-1) \\dots u(k-n_b)]`. Use deviation
    variables (subtract the operating point) so that the model has no offset term, like the
    paper's eqs (6)-(7). Solved with ``numpy.linalg.lstsq`` (an orthogonal factorisation, not the
    normal equations).
    """
    Phi, Y = arx_regressors(u, y, na, nb)
    if not (np.isfinite(Phi).all() and np.isfinite(Y).all()):
        raise ProblemError("u, y: contain non-finite values")
    if Phi.shape[0] < Phi.shape[1]:
        raise ProblemError(f"u, y: need at least {Phi.shape[1] + max(na, nb)} samples")
    theta, *_ = np.linalg.lstsq(Phi, Y, rcond=None)
    return ARXModel.from_theta(theta, na, nb, dt)


def fit_percent(model: ARXModel, u: np.ndarray, y: np.ndarray) -> float:
    """Simulation fit (NRMSE, %) of ``model`` on a record, the figure MATLAB's ``compare`` reports.

    .. math::

        \\mathrm{fit} = 100\\,\\Big(1 - \\frac{\\lVert y - \\hat y\\rVert}
                                     {\\lVert y - \\bar y\\rVert}\\Big)

    with :math:`\\hat y` the model's free-run simulation from rest (not one-step prediction).
    """
    u = np.asarray(u, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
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
    :mod:`admc.pid`) and ``thrust`` the thrust the plant applied (``plant.last_applied[0]``), in N.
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


def identify_plant(
    dt: float = 0.025, na: int = 2, nb: int = 1, seed: int = 0, **experiment: Any
) -> tuple[ARXModel, dict[str, float]]:
    """Identify the stabilised loop from a PRBS run and report fit % on held-out data.

    Fits on a PRBS record, then scores on an independent PRBS record (another seed) and on a
    step record. Returns the model and ``{"fit_train", "fit_validation", "fit_step"}``.
    """
    train = run_experiment("prbs", dt=dt, seed=seed, **experiment)
    model = identify_arx(train.u, train.y, na, nb, dt)
    val = run_experiment("prbs", dt=dt, seed=seed + 1, **experiment)
    step_kwargs = {k: v for k, v in experiment.items() if k not in ("t_end", "amplitude")}
    step = run_experiment("step", dt=dt, t_end=20.0, amplitude=0.5, **step_kwargs)
    return model, {
        "fit_train": fit_percent(model, train.u, train.y),
        "fit_validation": fit_percent(model, val.u, val.y),
        "fit_step": fit_percent(model, step.u, step.y),
    }
