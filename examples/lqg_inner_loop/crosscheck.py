"""Independent check of the force IAE/peak and thrust-noise H2 via control.interconnect."""

import time
import warnings

import control
import lqg_lib as L
import numpy as np

import admc


def check(syss, conns, cuts, u, dmc, s, label):
    closed = [[cuts["outer"][1], cuts["outer"][0]], ["sensor.h", "plant.h"]]
    t0 = time.time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sys_ = control.interconnect(
            syss,
            connections=conns + closed,
            inplist=["plant.f", "sensor.n"],
            outlist=["plant.h", u],
        )
    n = 400
    T = np.arange(n + 1) * L.DT
    resp = control.forced_response(sys_, T=T, U=np.vstack([-np.ones(n + 1), np.zeros(n + 1)]))
    h = resp.outputs[0]
    iae = np.sum(np.abs(h)) * L.DT
    # impulse response of n -> u, long horizon, sum of squares
    N = 20000
    U = np.zeros((2, N))
    U[1, 0] = 1.0
    r2 = control.forced_response(sys_, T=np.arange(N) * L.DT, U=U)
    h2 = np.sqrt(np.sum(r2.outputs[1] ** 2))
    mine = L.analyse(syss, conns, cuts, u, dmc, sigma_y=s)
    print(
        label,
        f"interconnect: IAE {iae:.5f} peak {np.max(np.abs(h)):.5f} H2 {h2:.4f} | mine: IAE {mine['iae']:.5f} peak {mine['peak']:.5f} H2 {mine['h2']:.4f}  ({time.time() - t0:.0f}s)",
        flush=True,
    )


s = 0.01
cas = admc.dmc_loop(sigma_y=s, alpha=0.7)
check(*L.admc_cascade_blocks(cas), s, "default 1cm")
kh, kv = L.lqr_gain(100, 10)
syss, conns, cuts, u, dmc, st = L.lqg_cascade(s, kh, kv, q_v=0.3)
check(syss, conns, cuts, u, dmc, s, "lqg qh100 qv10 rn0.3")
# margins by the interconnect reference for the LQG cascade (as cascade_margins' method="interconnect")
from admc.models.linear import _margins

for brk, cut in cuts.items():
    links = conns + [
        c for c in [[cuts["outer"][1], cuts["outer"][0]], ["sensor.h", "plant.h"]] if c[0] != cut[1]
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ol = control.interconnect(syss, connections=links, inplist=[cut[1]], outlist=[cut[0]])
    ol = -control.ss(ol.A, ol.B, ol.C, ol.D, L.DT)
    print(brk, "interconnect reference:", _margins(ol, L.DT, 3200))
mine = L.analyse(syss, conns, cuts, u, dmc, sigma_y=s)
print("fast:", {k: round(v, 3) for k, v in mine.items() if k.startswith(("pm", "gm"))})
