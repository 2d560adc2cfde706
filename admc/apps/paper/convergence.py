"""The paper's Figs 4-5: RLS convergence on the PID-stabilised quadrotor, as data."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...estimation.rls import RLS
from ...models.arx import ARXRegressor
from ...models.identification import excitation, identify_arx
from ...models.pid import altitude_pid
from ...models.quadrotor import Quadrotor


def rls_history(
    rho: float,
    lam: float = 0.97,
    dt: float = 0.025,
    t_end: float = 30.0,
    pwm: float = 0.1,
    seed: int = 0,
) -> dict[str, Any]:
    """Figs 4-5 as time series: the RLS estimates θ̂(k) of the run of :func:`rls_convergence`.

    Returns ``t`` (s, shape n), ``theta`` (n × 3, the estimate of [a1, a2, b1] after the update
    at ``t``), ``reference`` (3, batch least squares on the same record,
    :func:`admc.identify_arx`), ``command`` (the altitude-command deviation: step plus PRBS) and
    ``altitude`` (the deviation from hover the RLS sees).
    """
    plant = Quadrotor()
    pid = altitude_pid(plant.params, dt)
    n = round(t_end / dt)
    cmd = np.where(np.arange(n) * dt >= 1.0, 1.0, 0.0) + excitation("prbs", n, pwm, 8, seed)
    h0 = 1.0
    plant.reset(h0)
    est = RLS(3, lam=lam, rho=rho, theta0=[1.0, 1.0, 0.0])
    reg = ARXRegressor(2, 1)
    thetas = np.empty((n, 3))
    ys = np.empty(n)
    for k in range(n):
        y = plant.altitude() - h0
        ys[k] = y
        thetas[k] = est.update(reg.phi(), y)
        reg.push(y, cmd[k])
        plant.step(pid.step(y + h0, h0 + cmd[k]), dt)
        pid.record_applied(float(plant.last_applied[0]))
    ref = identify_arx(cmd, ys, 2, 1, dt).theta
    return {
        "t": np.arange(n) * dt,
        "theta": thetas,
        "reference": np.asarray(ref, dtype=float),
        "command": cmd,
        "altitude": ys,
        "rho": rho,
        "lambda": lam,
    }


def rls_convergence(
    rho: float,
    lam: float = 0.97,
    dt: float = 0.025,
    t_end: float = 30.0,
    pwm: float = 0.1,
    seed: int = 0,
    band: float = 0.05,
    history: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Figs 4-5: a 1 m altitude step at hover with PWM excitation; RLS from θ(0) = [1, 1, 0].

    The PID-stabilised quadrotor gets a 1 m step in its altitude command at t = 1 s plus a PRBS
    of amplitude ``pwm``; RLS (λ, P(0) = ρI) estimates θ = [a1, a2, b1] online. The reference
    is batch least squares on the same record (:func:`admc.identify_arx`). Returns, per
    parameter, the time it first comes within ``band`` (relative) of the reference and the time
    after which it stays there (``inf``: never for the rest of the record), and the final error.
    ``history``: the output of :func:`rls_history` for the same settings, if already computed.
    """
    h = history if history is not None else rls_history(rho, lam, dt, t_end, pwm, seed)
    thetas, ref = h["theta"], h["reference"]
    n = thetas.shape[0]
    rel_all = np.abs(thetas - ref) / np.abs(ref)
    out: dict[str, float] = {"rho": rho, "lambda": lam}
    for j, name in enumerate(("a1", "a2", "b1")):
        outside = np.flatnonzero(rel_all[:, j] > band)
        settle = (outside[-1] + 1) * dt if outside.size else 0.0
        out[f"settle_{name}_s"] = math.inf if outside.size and outside[-1] == n - 1 else settle
        first = np.flatnonzero(rel_all[:, j] <= band)
        out[f"first_{name}_s"] = float(first[0] * dt) if first.size else math.inf
    rel = np.max(rel_all, axis=1)
    return {
        **out,
        "final_rel_error": float(rel[-1]),
        "a1": float(thetas[-1, 0]),
        "a2": float(thetas[-1, 1]),
        "b1": float(thetas[-1, 2]),
        "a1_ref": float(ref[0]),
        "a2_ref": float(ref[1]),
        "b1_ref": float(ref[2]),
    }
