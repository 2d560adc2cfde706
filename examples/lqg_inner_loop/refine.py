"""Nelder-Mead refinement from the best sampled points, per sigma_y:
P2: minimise the dominance ratio max(IAE/IAE_def, peak/peak_def, noise/noise_def) with
    >= 45 deg and >= 6 dB at both breaks as penalties (<= 1 would dominate the default);
P1: maximise min(PM_sensor, PM_command) with (a), (b) kept and >= 6 dB as penalties.
Usage: python refine.py OUT.jsonl sample1.jsonl [sample2.jsonl ...]"""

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


def metrics(r, d):
    if "error" in r or not r.get("rho", 2) < 1 or not math.isfinite(r.get("noise", math.inf)):
        return None
    wgm = min(r["gm_sensor"], -r["gml_sensor"], r["gm_cmd"], -r["gml_cmd"])
    ratio = max(r["iae"] / d["iae"], r["peak"] / d["peak"], r["noise"] / d["noise"])
    pen = max(0, 45 - r["pm_sensor"]) / 45 + max(0, 45 - r["pm_cmd"]) / 45 + max(0, 6 - wgm) / 6
    viol = (
        max(0, r["iae"] / d["iae"] - 1)
        + max(0, r["peak"] / d["peak"] - 1)
        + max(0, r["noise"] / d["noise"] - 1)
    )
    return dict(
        P2=ratio + 10 * pen,
        P1=-min(r["pm_sensor"], r["pm_cmd"]) + 100 * viol + 10 * max(0, 6 - wgm),
    )


def x_of(r):
    return np.log10(
        [r["Qh"], max(r["Qv"], 1e-2), max(r["q_v"], 10**-2.5), max(r["q_u"], 1e-2), r["q_F"]]
    )


with open(out, "a") as fh:
    for s in (0.005, 0.01, 0.02):
        d = base[f"default s={s}"]
        pool = [(metrics(r, d), r) for r in recs if r["sigma_y"] == s]
        pool = [(m, r) for m, r in pool if m is not None]
        for prob in ("P2", "P1"):
            m0, r0 = min(pool, key=lambda t: t[0][prob])
            print(s, prob, "start", m0[prob], flush=True)

            def f(x):
                x = np.clip(x, S.LO, S.HI)
                r = S.evaluate(s, x)
                r["problem"] = prob
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                m = metrics(r, d)
                return 1e3 if m is None else m[prob]

            res = minimize(
                f,
                x_of(r0),
                method="Nelder-Mead",
                options=dict(maxfev=110, initial_simplex=None, xatol=1e-3, fatol=1e-4),
            )
            print(s, prob, "end", res.fun, 10 ** np.clip(res.x, S.LO, S.HI), flush=True)
