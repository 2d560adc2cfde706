"""Rows the final table screens out: the best designs with q_F held at 0.05 (the brief's knobs only) and
the tail-allowed minimax optimum, with their 60-s IAE. Usage: python extra_rows.py samples..."""

import json
import math
import sys
import warnings

import diag
import lqg_lib as L

warnings.simplefilter("ignore")
base = json.load(open("baseline.json"))
recs = [json.loads(l) for f in sys.argv[1:] for l in open(f)]
recs = [
    r
    for r in recs
    if "error" not in r and r.get("rho", 2) < 1 and math.isfinite(r.get("noise", math.inf))
]
for r in recs:
    r["wgm"] = min(r["gm_sensor"], -r["gml_sensor"], r["gm_cmd"], -r["gml_cmd"])


def feas(r):
    return r["pm_sensor"] >= 45 and r["pm_cmd"] >= 45 and r["wgm"] >= 6


for s in (0.005, 0.01, 0.02):
    d = base[f"default s={s}"]

    def ratio(r):
        return max(r["iae"] / d["iae"], r["peak"] / d["peak"], r["noise"] / d["noise"])

    F = [r for r in recs if r["sigma_y"] == s and feas(r)]
    F05 = [r for r in F if abs(r["q_F"] - 0.05) < 1e-12]
    picks = [
        ("q_F=0.05: min max-ratio (tails allowed)", min(F05, key=ratio)),
        ("q_F=0.05: min noise", min(F05, key=lambda r: r["noise"])),
        ("q_F=0.05: min IAE", min(F05, key=lambda r: r["iae"])),
        ("all knobs: min max-ratio (tails allowed)", min(F, key=ratio)),
    ]
    for label, r in picks:
        kh, kv = L.lqr_gain(r["Qh"], r["Qv"])
        syss, conns, cuts, u, dmc, st = L.lqg_cascade(s, kh, kv, r["q_v"], r["q_F"], r["q_u"])
        x = L.analyse(syss, conns, cuts, u, dmc, sigma_y=s)
        kf = diag.kf_loop(s, r["q_v"], r["q_F"], r["q_u"]).phase_margin
        inn = diag.inner_sensor(s, kh, kv, r["q_v"], r["q_F"], r["q_u"]).phase_margin
        print(
            f"| {s * 1000:g} mm: {label} | Q_h {r['Qh']:.3g}, Q_v {r['Qv']:.2g}, q_v {r['q_v']:.2g}, q_u {r['q_u']:.2g}, q_F {r['q_F']:.2g} (K_h {kh:.2f}, K_v {kv:.2f}) "
            f"| {x['pm_sensor']:.1f}°, {x['gm_sensor']:.1f}/{x['gml_sensor']:.1f} dB | {x['pm_cmd']:.1f}°, {x['gm_cmd']:.1f} dB "
            f"| {x['iae']:.4f} ({x['iae'] / d['iae']:.2f}) | {100 * x['peak']:.2f} ({x['peak'] / d['peak']:.2f}) | {x['noise']:.3f} ({x['noise'] / d['noise']:.2f}) "
            f"| {x['iae60']:.4f} | {x['rho']:.4f} | {kf:.0f}° / {inn:.0f}° |",
            flush=True,
        )
