"""Final tables: baselines, the feasible LQG Pareto front and the special designs, every row
re-evaluated (adds the 60-s IAE and |h(10 s)|), with the filter-loop / inner-loop diagnostics.
Usage: python final_table.py samples.jsonl ...   (writes final_tables.md, final_rows.json)"""

import json
import math
import sys
import warnings

import diag
import lqg_lib as L
import numpy as np

import admc

warnings.simplefilter("ignore")
RHO = 1.0  # stability only; the slow-tail screen is on the re-evaluated 60-s IAE
TAIL = 1.10  # keep designs with IAE(60 s) <= 1.10 * IAE(10 s)
recs = []
for f in sys.argv[1:]:
    for l in open(f):
        r = json.loads(l)
        if "error" in r or not r.get("rho", 2) < RHO or not math.isfinite(r.get("noise", math.inf)):
            continue
        r["wgm"] = min(r["gm_sensor"], -r["gml_sensor"], r["gm_cmd"], -r["gml_cmd"])
        recs.append(r)


def feas(r):
    return r["pm_sensor"] >= 45 and r["pm_cmd"] >= 45 and r["wgm"] >= 6


def key(r):
    return (
        round(math.log10(r["Qh"]), 6),
        round(math.log10(max(r["Qv"], 1e-9)), 6),
        round(r["q_v"], 8),
        round(r["q_u"], 8),
        round(r["q_F"], 8),
    )


def front(rs, keys):
    return sorted(
        [
            r
            for r in rs
            if not any(
                all(o[k] <= r[k] for k in keys) and any(o[k] < r[k] for k in keys) for o in rs
            )
        ],
        key=lambda r: r[keys[0]],
    )


def reeval(s, r):
    kh, kv = L.lqr_gain(r["Qh"], r["Qv"])
    syss, conns, cuts, u, dmc, st = L.lqg_cascade(s, kh, kv, r["q_v"], r["q_F"], r["q_u"])
    x = L.analyse(syss, conns, cuts, u, dmc, sigma_y=s)
    x.update(
        {k: r[k] for k in ("Qh", "Qv", "q_v", "q_u", "q_F")}, Kh=kh, Kv=kv, n_model=int(st.size)
    )
    x["kf"] = diag.kf_loop(s, r["q_v"], r["q_F"], r["q_u"]).phase_margin
    x["inner"] = diag.inner_sensor(s, kh, kv, r["q_v"], r["q_F"], r["q_u"]).phase_margin
    return x


def row(label, x, d):
    knobs = (
        (
            f"Q_h {x['Qh']:.3g}, Q_v {x['Qv']:.2g}, q_v {x['q_v']:.2g}, q_u {x['q_u']:.2g}, q_F {x['q_F']:.2g} "
            f"(K_h {x['Kh']:.2f}, K_v {x['Kv']:.2f})"
        )
        if "Qh" in x
        else ""
    )
    extra = f"{x['kf']:.0f}° / {x['inner']:.0f}°" if "kf" in x else "—"
    return (
        f"| {label} | {knobs} | {x['pm_sensor']:.1f}°, {x['gm_sensor']:.1f}/{x['gml_sensor']:.1f} dB "
        f"| {x['pm_cmd']:.1f}°, {x['gm_cmd']:.1f} dB | {x['iae']:.4f} ({x['iae'] / d['iae']:.2f}) "
        f"| {100 * x['peak']:.2f} ({x['peak'] / d['peak']:.2f}) | {x['noise']:.3f} ({x['noise'] / d['noise']:.2f}) "
        f"| {x['iae60']:.4f} | {x['rho']:.4f} | {extra} |"
    )


HDR = (
    "| row | knobs | sensor break PM, GM up/low | command break PM, GM | force IAE 10 s, m·s (×default) "
    "| peak, cm (×) | thrust noise std, N (×) | IAE 60 s | ρ | KF-loop / inner-only PM |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)
lines, dump = [], {}
for s in (0.005, 0.01, 0.02):
    d = L.analyse(*L.admc_cascade_blocks(admc.dmc_loop(sigma_y=s, alpha=0.7)), sigma_y=s)
    rb = L.analyse(
        *L.admc_cascade_blocks(admc.dmc_loop(sigma_y=s, **admc.ROBUST_TUNING)), sigma_y=s
    )
    rs = [r for r in recs if r["sigma_y"] == s]
    uniq = {}
    for r in rs:
        uniq.setdefault(key(r), r)
    rs = list(uniq.values())
    F = [r for r in rs if feas(r)]
    n_feas_raw = len(F)
    F = [dict(reeval(s, r), wgm=r["wgm"]) for r in F]
    F = [r for r in F if r["iae60"] <= TAIL * r["iae"]]
    F05 = [r for r in F if abs(r["q_F"] - 0.05) < 1e-12]
    lines.append(
        f"\n#### σ_y = {s * 1000:g} mm — {len(rs)} distinct stable designs, {n_feas_raw} reach ≥ 45° / 6 dB at both breaks, {len(F)} of them without a slow force tail (IAE 60 s ≤ {TAIL} × IAE 10 s; {len(F05)} of those with q_F = 0.05)\n"
    )
    lines.append(HDR)
    lines.append(row("**default**", d, d))
    lines.append(row("**robust preset**", rb, d))
    sel = []
    fr = front(F, ["noise", "iae"])
    idx = sorted(set(np.linspace(0, len(fr) - 1, min(6, len(fr))).round().astype(int)))
    sel += [(f"front {i + 1}/{len(idx)}", fr[j]) for i, j in enumerate(idx)]

    def ratio(r):
        return max(r["iae"] / d["iae"], r["peak"] / d["peak"], r["noise"] / d["noise"])

    sel.append(("min max-ratio (all knobs)", min(F, key=ratio)))
    if F05:
        sel.append(("min max-ratio (q_F = 0.05)", min(F05, key=ratio)))
    ab = [r for r in rs if r["wgm"] >= 6 and ratio(r) <= 1.0]
    if ab:
        sel.append(
            ("best PM with (a),(b) kept", max(ab, key=lambda r: min(r["pm_sensor"], r["pm_cmd"])))
        )
    x = [r for r in F if r["noise"] <= rb["noise"]]
    if x:
        sel.append(("min IAE, noise ≤ robust", min(x, key=lambda r: r["iae"])))
    x = [r for r in F if r["noise"] <= rb["noise"] and r["peak"] <= rb["peak"]]
    if x:
        sel.append(("min IAE, noise & peak ≤ robust", min(x, key=lambda r: r["iae"])))
    domd = [r for r in F if ratio(r) <= 1]
    domr = [
        r
        for r in F
        if r["iae"] <= rb["iae"] and r["peak"] <= rb["peak"] and r["noise"] <= rb["noise"]
    ]
    dump[s] = dict(default=d, robust=rb, rows=[])
    for label, r in sel:
        xr = r if "kf" in r else reeval(s, r)
        dump[s]["rows"].append(dict(label=label, **{k: v for k, v in xr.items()}))
        lines.append(row(label, xr, d))
        print(label, "done", flush=True)
    lines.append(
        f"\nfeasible designs dominating the default: {len(domd)}; dominating the robust preset: {len(domr)}"
    )
    print("\n".join(lines[-20:]), flush=True)
open("final_tables.md", "w").write("\n".join(lines) + "\n")
json.dump(dump, open("final_rows.json", "w"), indent=1, default=str)
