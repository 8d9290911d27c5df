#!/usr/bin/env python3
"""Writes records.json: synthetic run records of a small campaign with known thresholds.

Not simulation output: every record is made from the seed's laws with a fixed, documented
pseudo-noise, so that `saltus analyze records.json` has known answers and its tables can be
committed and reproduced exactly (crates/cli/tests/analyze.rs). Internal units
(d = g~ = rho_p = 1): tau = Theta, Q in rho_p d sqrt(g~ d).

Conditions (Theta_t_true is what the tau_g(0) data are built from):
  A  s = 2000, Ga = 10, Spherical(24, 0.5)   Theta_t_true = 0.0036, saltation (hop ~ 20 d)
  B  s = 2000, Ga = 10, Spherical(6, 0)      Theta_t_true = 0.0052 (D* doubled), saltation
  C  s = 2.65, Ga = 20, Spherical(24, 0.5)   Theta_t_true = 0.08, bedload (hop < d near Theta_t)
Each has runs at several Theta; A also has a run whose transport ceased (resting bed,
tau_g(0) ~ tau) and an unstable one, B a run flagged never stationary.
"""
import json
import math


def noise(k):
    v = math.sin(k * 12.9898) * 43758.5453
    return (v - math.floor(v)) * 2 - 1


def f_s(s):
    return 1 / (1 + math.sqrt(10 / s))


def record(rid, k, s, ga, theta, tt, drag, re_c, sig_tau, hop0, hop_slope, status="finished",
           stationary=None, ceased=False):
    d_plus = (ga * ga / s) ** (1 / 3)
    x = theta - tt
    q = s ** (1 / 3) * (1.7 * x + 13 * f_s(s) * x * x) * (1 + 0.03 * noise(k + 100))
    tau_g0 = theta - tt + sig_tau * noise(k)
    q_err = 0.04 * abs(q)
    last = None
    if ceased:
        q, q_err, tau_g0, last = 2e-4, 1e-3, theta * (1 + 0.01 * noise(k)), 0.0
    return {
        "id": rid, "status": status, "s": s, "ga": ga, "theta": theta, "kn": None,
        "d_plus": d_plus, "drag": drag, "d_star": math.sqrt(24 * s / re_c) * d_plus, "seed": 1,
        "q": {"value": q, "error": q_err},
        "tau_g0": {"value": tau_g0, "error": sig_tau},
        "m0": x / 0.6, "hop_height": hop0 + hop_slope * x, "z_bar": 1.1 * hop0 + 1.5 + hop_slope * x,
        "q_last_quarter": last, "averaged": 600.0, "stationary": stationary, "ceased_reported": None,
    }


def sph(re_c, cd):
    return {"law": "spherical", "re_c": re_c, "cd_inf": cd, "knudsen": None, "re_c_effective": re_c}


recs = []
k = 0
for th in [0.005, 0.008, 0.012, 0.02, 0.03]:
    k += 1
    recs.append(record(f"A_th{th}", k, 2000.0, 10.0, th, 0.0036, sph(24.0, 0.5), 24.0, 2e-4, 20.0, 60.0))
k += 1
recs.append(record("A_th0.0038_ceased", k, 2000.0, 10.0, 0.0038, 0.0036, sph(24.0, 0.5), 24.0, 2e-4, 20.0, 60.0, ceased=True))
k += 1
r = record("A_th0.05_unstable", k, 2000.0, 10.0, 0.05, 0.0036, sph(24.0, 0.5), 24.0, 2e-4, 20.0, 60.0, status="unstable")
r["q"] = None
r["tau_g0"] = None
recs.append(r)
for th in [0.008, 0.012, 0.02, 0.03]:
    k += 1
    recs.append(record(f"B_th{th}", k, 2000.0, 10.0, th, 0.0052, sph(6.0, 0.0), 6.0, 3e-4, 28.0, 80.0))
k += 1
recs.append(record("B_th0.05_not_stationary", k, 2000.0, 10.0, 0.05, 0.0052, sph(6.0, 0.0), 6.0, 3e-4, 28.0, 80.0, stationary=False))
for th in [0.12, 0.16, 0.24, 0.32]:
    k += 1
    recs.append(record(f"C_th{th}", k, 2.65, 20.0, th, 0.08, sph(24.0, 0.5), 24.0, 2e-3, 0.3, 4.0))

with open("records.json", "w") as f:
    json.dump({"format": "saltus-run-records", "version": 1, "records": recs}, f, indent=2)
    f.write("\n")
