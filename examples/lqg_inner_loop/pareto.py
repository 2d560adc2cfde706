"""Pareto tables of the sweep against the default and the robust cascades.
Usage: python pareto.py sweep1.jsonl [sweep2.jsonl ...]"""

import json
import math
import sys

base = json.load(open("baseline.json"))
recs = []
for f in sys.argv[1:]:
    for line in open(f):
        r = json.loads(line)
        if "error" in r or not r.get("rho", 2) < 1.0 or not math.isfinite(r.get("noise", math.inf)):
            continue
        r["wgm"] = min(r["gm_sensor"], -r["gml_sensor"], r["gm_cmd"], -r["gml_cmd"])
        r["wpm"] = min(r["pm_sensor"], r["pm_cmd"])
        recs.append(r)


def feas(r, pm=45.0, gm=6.0):
    return r["pm_sensor"] >= pm and r["pm_cmd"] >= pm and r["wgm"] >= gm


def fmt(r, name=None):
    knobs = name or (
        f"Qh={r['Qh']:g} Qv={r['Qv']:g} q_v={r['q_v']:g} q_u={r['q_u']:g} q_F={r['q_F']:g}"
        f" (K_h={r['Kh']:.2f}, K_v={r['Kv']:.2f})"
    )
    return (
        f"| {knobs} | {r['pm_sensor']:.1f}° {r['gm_sensor']:.1f}/{r['gml_sensor']:.1f} dB "
        f"| {r['pm_cmd']:.1f}° {r['gm_cmd']:.1f} dB | {r['iae']:.4f} | {100 * r['peak']:.2f} "
        f"| {r['noise']:.3f} |"
    )


HDR = (
    "| design | sensor break PM, GM up/low | command break PM, GM | force IAE (m·s) | peak (cm) "
    "| thrust noise std (N) |\n|---|---|---|---|---|---|"
)


def front(rs, keys):
    out = []
    for r in rs:
        if not any(all(o[k] <= r[k] for k in keys) and any(o[k] < r[k] for k in keys) for o in rs):
            out.append(r)
    return sorted(out, key=lambda r: r[keys[0]])


for s in (0.005, 0.01, 0.02):
    d = base[f"default s={s}"]
    rb = base[f"robust s={s}"]
    rs = [r for r in recs if r["sigma_y"] == s]
    F = [r for r in rs if feas(r)]
    print(
        f"\n### sigma_y = {s * 1000:g} mm  ({len(rs)} stable designs, {len(F)} with >=45 deg / 6 dB at both breaks)\n"
    )
    print(HDR)
    print(fmt(d, "**default** (PID on ĥ)"))
    print(fmt(rb, "**robust** (ROBUST_TUNING)"))
    dom = [
        r for r in F if r["iae"] <= d["iae"] and r["peak"] <= d["peak"] and r["noise"] <= d["noise"]
    ]
    print(f"\ndominating the default (feasible and IAE, peak, noise all <= default): {len(dom)}")
    for r in sorted(dom, key=lambda r: r["noise"])[:5]:
        print(fmt(r))
    # best margin with (a) and (b) kept
    ab = [
        r
        for r in rs
        if r["iae"] <= d["iae"]
        and r["peak"] <= d["peak"]
        and r["noise"] <= d["noise"]
        and r["wgm"] >= 6
    ]
    print(f"\nbest worst-break phase margin with (a), (b) kept and >= 6 dB ({len(ab)} designs):")
    print(HDR)
    for r in sorted(ab, key=lambda r: -r["wpm"])[:3]:
        print(fmt(r))
    domr = [
        r
        for r in F
        if r["iae"] <= rb["iae"] and r["peak"] <= rb["peak"] and r["noise"] <= rb["noise"]
    ]
    print(f"\nfeasible designs dominating the robust preset: {len(domr)}")
    # Pareto front of feasible designs on (iae, noise, peak)
    fr = front(F, ["noise", "iae", "peak"])
    print(
        f"\nPareto front of the feasible designs in (noise, IAE, peak): {len(fr)} points; a selection:"
    )
    print(HDR)
    fr2 = front(F, ["noise", "iae"])
    for r in fr2:
        print(fmt(r))
    # cheapest feasible in noise, cheapest in IAE
    if F:
        print("\nmin noise feasible:")
        print(fmt(min(F, key=lambda r: r["noise"])))
        print("min IAE feasible:")
        print(fmt(min(F, key=lambda r: r["iae"])))
        print("min IAE feasible with noise <= robust:")
        x = [r for r in F if r["noise"] <= rb["noise"]]
        if x:
            print(fmt(min(x, key=lambda r: r["iae"])))
        print("min noise feasible with IAE <= default:")
        x = [r for r in F if r["iae"] <= d["iae"]]
        if x:
            print(fmt(min(x, key=lambda r: r["noise"])))
        print("min noise feasible with IAE <= robust:")
        x = [r for r in F if r["iae"] <= rb["iae"] and r["peak"] <= rb["peak"]]
        if x:
            print(fmt(min(x, key=lambda r: r["noise"])))
