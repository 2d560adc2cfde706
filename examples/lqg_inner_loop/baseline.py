import json
import time

import lqg_lib as L
import numpy as np

import admc
from admc.estimation.vertical import VerticalKalman

# filter gain check
for s in (0.005, 0.01, 0.02):
    for qv in (0.0, 0.2):
        K1 = VerticalKalman(sigma_y=s, rate_noise=qv).K
        K2 = L.kalman_gain(s, qv)[3]
        print("K check", s, qv, np.max(np.abs(K1 - K2)))

rows = {}
cases = [("DMC0 (raw PID, alpha 0.7)", None, dict(alpha=0.7))]
for s in (0.005, 0.01, 0.02):
    cases.append((f"default s={s}", s, dict(alpha=0.7)))
    cases.append((f"robust s={s}", s, dict(admc.ROBUST_TUNING)))
for name, s, kw in cases:
    t0 = time.time()
    cas = admc.dmc_loop(sigma_y=s, **kw)
    ref = admc.linear.cascade_margins(cas)
    syss, conns, cuts, u, dmc = L.admc_cascade_blocks(cas)
    r = L.analyse(syss, conns, cuts, u, dmc, sigma_y=s)
    r["ref_pm_sensor"] = ref.sensor.phase_margin
    r["ref_pm_cmd"] = ref.outer.phase_margin
    r["ref_gm_sensor"] = (ref.sensor.gain_margin_db, ref.sensor.lower_gain_margin_db)
    r["ref_gm_cmd"] = (ref.outer.gain_margin_db, ref.outer.lower_gain_margin_db)
    r["ref_rho"] = ref.spectral_radius
    r["n_model"] = int(np.asarray(dmc._s_ext).size)
    rows[name] = r
    print(
        name,
        f"{time.time() - t0:.1f}s",
        {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()},
        flush=True,
    )
json.dump(rows, open("baseline.json", "w"), indent=1, default=str)
