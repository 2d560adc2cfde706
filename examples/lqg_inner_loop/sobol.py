"""Quasi-random (Sobol) sample of the continuous LQG design space, per sigma_y:
log10 Qh in [-0.5, 4.5], log10 Qv in [-2, 2.5], log10 q_v in [-2.5, 1], log10 q_u in
[-2, 2], log10 q_F in [-2, 0] (R = 1). Usage: python sobol.py OUT.jsonl N"""

import json
import sys
import time
import warnings

import lqg_lib as L
import numpy as np
from scipy.stats import qmc

warnings.simplefilter("ignore")

LO = np.array([-0.5, -2.0, -2.5, -2.0, -2.0])
HI = np.array([4.5, 2.5, 1.0, 2.0, 0.0])


def evaluate(s, x):
    qh, qv, rn, qu, qf = 10.0 ** np.asarray(x, float)
    rec = dict(sigma_y=s, Qh=qh, Qv=qv, R=1.0, q_v=rn, q_u=qu, q_F=qf)
    try:
        kh, kv = L.lqr_gain(qh, qv)
        rec.update(Kh=float(kh), Kv=float(kv))
        syss, conns, cuts, u, dmc, st = L.lqg_cascade(s, kh, kv, q_v=rn, q_f=qf, q_u=qu)
        rec["n_model"] = int(st.size)
        rec.update(L.analyse(syss, conns, cuts, u, dmc, sigma_y=s))
    except Exception as err:
        rec["error"] = repr(err)
    return rec


if __name__ == "__main__":
    out, n = sys.argv[1], int(sys.argv[2])
    pts = qmc.scale(qmc.Sobol(5, scramble=True, seed=1).random(n), LO, HI)
    t0 = time.time()
    with open(out, "a") as fh:
        for s in (0.005, 0.01, 0.02):
            for x in pts:
                fh.write(json.dumps(evaluate(s, x)) + "\n")
                fh.flush()
    print("done", time.time() - t0)
