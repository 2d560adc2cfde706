"""Grid sweep of the LQG inner loop (LQR weights, filter rate noise q_v, fictitious input
noise q_u, optionally the force random walk q_F) with the DMC re-derived on it.
Usage: python sweep.py OUT.jsonl [grid]"""

import itertools
import json
import sys
import time
import warnings

import lqg_lib as L

warnings.simplefilter("ignore")

out = sys.argv[1]
grid = sys.argv[2] if len(sys.argv) > 2 else "main"
if grid == "main":
    QH = [10, 30, 100, 300, 1000, 3000, 1e4, 3e4]
    QV = [0.0, 10.0, 100.0]
    RN = [0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 1.0]
    QU = [0.0, 0.3, 1.0, 3.0]
    QF = [0.05]
elif grid == "qf":
    QH = [3, 10, 30, 100, 300, 1000]
    QV = [0.0, 10.0]
    RN = [0.0, 0.1, 0.3, 1.0]
    QU = [0.0, 1.0]
    QF = [0.02, 0.15, 0.5]
SIG = [0.005, 0.01, 0.02]
t0 = time.time()
with open(out, "a") as fh:
    for s, qh, qv, rn, qu, qf in itertools.product(SIG, QH, QV, RN, QU, QF):
        rec = dict(sigma_y=s, Qh=qh, Qv=qv, R=1.0, q_v=rn, q_u=qu, q_F=qf)
        try:
            kh, kv = L.lqr_gain(qh, qv)
            rec.update(Kh=float(kh), Kv=float(kv))
            syss, conns, cuts, u, dmc, st = L.lqg_cascade(s, kh, kv, q_v=rn, q_f=qf, q_u=qu)
            rec["n_model"] = int(st.size)
            rec.update(L.analyse(syss, conns, cuts, u, dmc, sigma_y=s))
        except Exception as err:
            rec["error"] = repr(err)
        fh.write(json.dumps(rec) + "\n")
        fh.flush()
print("done", time.time() - t0)
