"""LQG inner loop for admc's altitude cascade: blocks, margins, force IAE, thrust noise.

Everything linear (no saturation, no DMC bounds, no sensor-fault logic).
Reuses admc's own interconnect machinery (admc.models.linear / admc.models.frequency).
"""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import scipy.linalg as sla

import admc
from admc.estimation.kalman import force_model
from admc.models.frequency import (
    Network,
    dmc_frequency_response,
    loop_crossings,
    margin_grid,
    spectral_radius,
)
from admc.models.linear import (
    _cascade_blocks,
    _flown_gains,
    _insert_filter,
    _margins_of,
    dmc_state_space,
)
from admc.models.pid import _plant_polynomials

PARAMS = admc.QuadrotorParams()
DT = 0.025
MASS = PARAMS.mass
N_FREQ = 800
T_SIM = 10.0


# ----------------------------------------------------------------------------- blocks


def plant_block(dt=DT):
    """h = G(z) (u1 + f): thrust deviation plus an external force input f (N)."""
    num_g, den_g = _plant_polynomials(PARAMS, dt)
    g = control.ss(control.tf(num_g, den_g, dt))
    B = np.asarray(g.B)
    D = np.asarray(g.D)
    return control.ss(
        g.A,
        np.hstack([B, B]),
        g.C,
        np.hstack([D, D]),
        dt,
        inputs=["u1", "f"],
        outputs=["h"],
        name="plant",
    )


def sensor_block(dt=DT):
    """y = h + n (n: the sensor noise input)."""
    return control.ss([], [], [], [[1.0, 1.0]], dt, inputs=["h", "n"], outputs=["y"], name="sensor")


def kalman_gain(sigma_y, q_v=0.0, q_f=0.05, q_u=0.0, dt=DT):
    """Steady-state current-estimate Kalman gain of [h, v, F]; process noise
    diag(0, q_v^2, q_f^2) + q_u^2 B B^T (q_u: a fictitious white input-force noise, N)."""
    A, B, C = force_model(MASS, dt)
    Q = np.diag([0.0, q_v * q_v, q_f * q_f]) + q_u * q_u * np.outer(B, B)
    R = np.array([[sigma_y * sigma_y]])
    P = sla.solve_discrete_are(A.T, C[:, None], Q, R)
    S = float(C @ P @ C) + sigma_y * sigma_y
    return A, B, C, (P @ C) / S


def filter_block(sigma_y, q_v=0.0, q_f=0.05, q_u=0.0, dt=DT):
    """Inputs [y, u1], outputs the current estimate [h, v, f]; state the prior."""
    A, B, C, K = kalman_gain(sigma_y, q_v, q_f, q_u, dt)
    IKC = np.eye(3) - np.outer(K, C)
    Af = A @ IKC
    Bf = np.column_stack([A @ K, B])
    Cf = IKC
    Df = np.column_stack([K, np.zeros(3)])
    return control.ss(Af, Bf, Cf, Df, dt, inputs=["y", "u1"], outputs=["h", "v", "f"], name="kf")


def lqr_gain(q_h, q_v, r=1.0, dt=DT):
    """Discrete LQR on the [h, v] double integrator (input the net force u1 + F)."""
    A, B, _ = force_model(MASS, dt)
    A2, B2 = A[:2, :2], B[:2, None]
    Q = np.diag([q_h, q_v])
    R = np.array([[r]])
    P = sla.solve_discrete_are(A2, B2, Q, R)
    K = np.linalg.solve(R + B2.T @ P @ B2, B2.T @ P @ A2)
    return K.ravel()  # [K_h, K_v]


def lqg_block(kh, kv, dt=DT):
    """u1 = K_h (cmd - h_hat) - K_v v_hat - F_hat (deviation from m g)."""
    return control.ss(
        [],
        [],
        [],
        [[kh, -kh, -kv, -1.0]],
        dt,
        inputs=["cmd", "h", "v", "f"],
        outputs=["u1"],
        name="lqg",
    )


def lqg_inner(sigma_y, kh, kv, q_v=0.0, q_f=0.05, q_u=0.0, dt=DT):
    """Blocks and connections of the LQG inner loop (cmd external)."""
    syss = [
        plant_block(dt),
        sensor_block(dt),
        filter_block(sigma_y, q_v, q_f, q_u, dt),
        lqg_block(kh, kv, dt),
    ]
    conns = [
        ["kf.y", "sensor.y"],
        ["kf.u1", "lqg.u1"],
        ["plant.u1", "lqg.u1"],
        ["lqg.h", "kf.h"],
        ["lqg.v", "kf.v"],
        ["lqg.f", "kf.f"],
    ]
    return syss, conns


# ----------------------------------------------------------------------------- networks


def closed_system(syss, links, inputs, outputs, dt=DT):
    """The network closed on ``links`` as (A, B, C, D) from the named (unconnected) block
    inputs to the named block outputs."""
    net = Network.of(syss, links)
    Ab, Bb, Cb, Db = net._stacked()
    k = net._k()
    E = np.zeros((len(net.inputs), len(inputs)))
    for j, name in enumerate(inputs):
        E[net.inputs[name], j] = 1.0
    M = np.linalg.inv(np.eye(len(net.outputs)) - Db @ k)
    read_x = M @ Cb  # v = read_x x + read_w w
    read_w = M @ Db @ E
    A = Ab + Bb @ k @ read_x
    B = Bb @ (k @ read_w + E)
    rows = [net.outputs[o] for o in outputs]
    return A, B, read_x[rows], read_w[rows], net


def step_response_inner(syss, conns, n=2000, dt=DT):
    """Step from cmd to plant.h of the inner loop, python-control; s[0] = h(1)."""
    A, B, C, D, _ = closed_system(
        syss, [*conns, ["sensor.h", "plant.h"]], ["lqg.cmd"], ["plant.h"], dt
    )
    sys = control.ss(A, B, C, D, dt)
    t = np.arange(n + 1) * dt
    _, y = control.step_response(sys, T=t)
    return np.ravel(y)[1:]


def settled_length(s, p=20, tol=1e-3, cap=1000):
    final = s[-1]
    out = np.nonzero(np.abs(s - final) > tol * abs(final))[0]
    n = (out[-1] + 1 if out.size else 1) + 10
    return int(min(max(n, p + 1), cap))


# ----------------------------------------------------------------------------- analysis


def _reduce_invariances(A, B, C, tol=1e-9):
    """Remove the modes at exactly 1 that no output sees (the DMC's invariance to a constant
    added to its free response; the PID's duplicated integrator in C_r and C_y): for each
    e with A e = e, C e = 0, z = x - (x_j / e_j) e is exact. Returns the reduced (A, B, C)
    and how many were removed."""
    removed = 0
    while True:
        M = np.vstack([A - np.eye(A.shape[0]), C])
        ns = sla.null_space(M, rcond=tol)
        if ns.shape[1] == 0:
            return A, B, C, removed
        e = ns[:, 0]
        j = int(np.argmax(np.abs(e)))
        e = e / e[j]
        Ar = A - np.outer(e, A[j])
        Br = B - np.outer(e, B[j])
        keep = np.ones(A.shape[0], bool)
        keep[j] = False
        A, B, C = Ar[np.ix_(keep, keep)], Br[keep], C[:, keep]
        removed += 1


def analyse(syss, conns, cuts, u_name, dmc, dt=DT, n_freq=N_FREQ, t_sim=T_SIM, sigma_y=None):
    """Margins at the two cuts (fast path, as admc.cascade_margins), spectral radius,
    1 N force step IAE and peak of h, and the thrust noise std per unit sigma_y."""
    closed = [[cuts["outer"][1], cuts["outer"][0]], ["sensor.h", "plant.h"]]
    dmc_resp = dmc_frequency_response(dmc, dt)
    w = margin_grid(dt, n_freq)
    res = {}
    for brk, cut in cuts.items():
        links = conns + [c for c in closed if c[0] != cut[1]]
        ev = Network.of(syss, links).evaluator(cut[1], cut[0], dt, {"dmc": dmc_resp})
        cr = loop_crossings(lambda x, ev=ev: -ev(x), w)
        res[brk] = _margins_of(cr.gain, cr.phase, cr.w_gain)
    links = conns + closed
    A, B, C, D, _net = closed_system(syss, links, ["plant.f", "sensor.n"], ["plant.h", u_name], dt)
    rho_all = spectral_radius(A, C[0])
    Ar, Br, Cr, n_removed = _reduce_invariances(A, B, C)
    rho = float(np.max(np.abs(np.linalg.eigvals(Ar))))
    # 1 N step force (the sign of a sag: -1 N; linear, so the magnitudes are the same)
    n = round(t_sim / dt)
    n_long = round(60.0 / dt)
    x = np.zeros(Ar.shape[0])
    h = np.zeros(n_long + 1)
    bf, ch, dh = Br[:, 0], Cr[0], D[0, 0]
    for k in range(n_long + 1):
        h[k] = ch @ x + dh * (-1.0)
        x = Ar @ x + bf * (-1.0)
    iae60 = float(np.sum(np.abs(h)) * dt)
    h10 = float(abs(h[n]))
    h = h[: n + 1]
    iae = float(np.sum(np.abs(h)) * dt)
    peak = float(np.max(np.abs(h)))
    # H2 norm of sensor noise -> applied thrust
    if rho < 1.0:
        bn = Br[:, 1:2]
        P = sla.solve_discrete_lyapunov(Ar, bn @ bn.T)
        cu, du = Cr[1:2], D[1:2, 1:2]
        h2 = float(np.sqrt((cu @ P @ cu.T + du @ du.T)[0, 0]))
    else:
        h2 = math.inf
    out = dict(
        pm_sensor=res["sensor"].phase_margin,
        gm_sensor=res["sensor"].gain_margin_db,
        gml_sensor=res["sensor"].lower_gain_margin_db,
        wc_sensor=res["sensor"].crossover_frequency,
        pm_cmd=res["outer"].phase_margin,
        gm_cmd=res["outer"].gain_margin_db,
        gml_cmd=res["outer"].lower_gain_margin_db,
        wc_cmd=res["outer"].crossover_frequency,
        rho=rho,
        rho_admc=rho_all,
        n_removed=n_removed,
        iae=iae,
        peak=peak,
        h2=h2,
        iae60=iae60,
        h10=h10,
    )
    if sigma_y is not None:
        out["noise"] = h2 * sigma_y
    return out


def worst_gm(r):
    return min(r["gm_sensor"], -r["gml_sensor"], r["gm_cmd"], -r["gml_cmd"])


# ----------------------------------------------------------------------------- cascades


def admc_cascade_blocks(cascade):
    """The blocks of an admc cascade (as cascade_margins builds them), with the plant taking
    an extra force input and the sensor an extra noise input."""
    dmc = cascade.outer.dmc if hasattr(cascade.outer, "dmc") else cascade.outer
    gains = _flown_gains(cascade.inner)
    dmc_ss = dmc_state_space(dmc, DT)
    syss, conns = _cascade_blocks(dmc_ss, gains, PARAMS, None, DT)
    est = getattr(cascade, "estimator", None)
    if est is not None:
        _insert_filter(syss, conns, cascade, est, None)
    syss = [
        plant_block() if b.name == "plant" else sensor_block() if b.name == "sensor" else b
        for b in syss
    ]
    cuts = {"outer": ("dmc.cmd", "pid_r.cmd"), "sensor": ("plant.h", "sensor.h")}
    return syss, conns, cuts, "pid.u1", dmc


def lqg_cascade(sigma_y, kh, kv, q_v=0.0, q_f=0.05, q_u=0.0, p=20, c=5, r=0.01, alpha=0.7):
    """The DMC re-derived on the LQG inner loop, and the whole cascade's blocks."""
    syss, conns = lqg_inner(sigma_y, kh, kv, q_v, q_f, q_u)
    s_long = step_response_inner(syss, conns)
    n = settled_length(s_long, p)
    s = s_long[:n]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dmc = admc.DMC(s, p=p, c=c, r=r, alpha=alpha)
    dmc_ss = dmc_state_space(dmc, DT)
    syss = [*syss, control.ss(dmc_ss, inputs=["y", "d"], outputs=["cmd"], name="dmc")]
    conns = [*conns, ["dmc.y", "kf.h"]]
    cuts = {"outer": ("dmc.cmd", "lqg.cmd"), "sensor": ("plant.h", "sensor.h")}
    return syss, conns, cuts, "lqg.u1", dmc, s
