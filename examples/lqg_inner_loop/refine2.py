"""Second refinement (Nelder-Mead), per sigma_y, with the slow-mode loophole closed:
P2a: dominance ratio, q_F fixed at the default 0.05 (4 knobs: Qh, Qv, q_v, q_u);
P2b: dominance ratio, q_F free in [1e-3, 1], closed-loop spectral radius <= 0.995 (penalty);
P1a: best worst-break phase margin with (a), (b) kept, q_F = 0.05.
All also require rho <= 0.995. Usage: python refine2.py OUT.jsonl samples..."""

import json
import math
import sys
import warnings

import numpy as np
import sobol as S
from scipy.optimize import minimize

warnings.simplefilter("ignore")
base = json.load(open("baseline.json"))
out = sys.argv[1]
recs = [json.loads(l) for f in sys.argv[2:] for l in open(f)]
LO = np.array([-0.5, -2.0, -2.5, -2.0, -3.0])
HI = np.array([4.5, 2.5, 1.0, 2.0, 0.0])
RHO = 0.995


def metrics(r, d):
    if "error" in r or not r.get("rho", 2) < 1 or not math.isfinite(r.get("noise", math.inf)):
        return None
    wgm = min(r["gm_sensor"], -r["gml_sensor"], r["gm_cmd"], -r["gml_cmd"])
    ratio = max(r["iae"] / d["iae"], r["peak"] / d["peak"], r["noise"] / d["noise"])
    slow = 100 * max(0, r["rho"] - RHO)
    pen = (
        max(0, 45 - r["pm_sensor"]) / 45 + max(0, 45 - r["pm_cmd"]) / 45 + max(0, 6 - wgm) / 6
    ) + slow
    viol = (
        max(0, r["iae"] / d["iae"] - 1)
        + max(0, r["peak"] / d["peak"] - 1)
        + max(0, r["noise"] / d["noise"] - 1)
    )
    return dict(
        P2=ratio + 10 * pen,
        P1=-min(r["pm_sensor"], r["pm_cmd"]) + 100 * viol + 10 * max(0, 6 - wgm) + 10 * slow,
    )


def x_of(r):
    return np.log10(
        [r["Qh"], max(r["Qv"], 1e-2), max(r["q_v"], 10**-2.5), max(r["q_u"], 1e-2), r["q_F"]]
    )


with open(out, "a") as fh:
    for s in (0.005, 0.01, 0.02):
        d = base[f"default s={s}"]
        for name, prob, fix in (("P2a", "P2", True), ("P2b", "P2", False), ("P1a", "P1", True)):
            pool = [
                (metrics(r, d), r)
                for r in recs
                if r["sigma_y"] == s and (not fix or abs(r["q_F"] - 0.05) < 1e-12)
            ]
            pool = [(m, r) for m, r in pool if m is not None]
            m0, r0 = min(pool, key=lambda t: t[0][prob])
            print(s, name, "start", m0[prob], flush=True)
            x0 = x_of(r0)

            def full(x):
                return np.clip(np.r_[x, np.log10(0.05)] if fix else x, LO, HI)

            def f(x):
                r = S.evaluate(s, full(x))
                r["problem"] = name
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                m = metrics(r, d)
                return 1e3 if m is None else m[prob]

            res = minimize(
                f,
                x0[:4] if fix else x0,
                method="Nelder-Mead",
                options=dict(maxfev=110, xatol=1e-3, fatol=1e-4),
            )
            print(s, name, "end", res.fun, 10 ** full(res.x), flush=True)
