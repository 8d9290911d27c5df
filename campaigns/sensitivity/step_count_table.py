#!/usr/bin/env python3
"""Tabulates the step-count study (paper_scale_k.campaign.ron; docs/sensitivity.md).

    saltus analyze DIR --window T0:T1 [--from-start] --no-figures
    python3 campaigns/sensitivity/step_count_table.py DIR --from T0 --to T1 [--from-start] [--bin W]

DIR is the campaign directory (it holds runs/<id>/). Q over the common window [T0, T1] of
simulated time (with --from-start: counted from each run's start of averaging), with its
batch-means error by blocking, is what `saltus analyze --window` wrote for each run
(DIR/analysis-window-[from-start-]T0-T1/records.json, or --records FILE): the averaging is
saltus_analysis's, not this script's; the script checks that the record averaged the
samples its timeseries.csv holds in the window. The run's own estimate (from its
detected start of stationarity to its end) and its diagnostics are printed beside it, from
its summary.json. Per stiffness: the mean of the runs' window means and the spread of the
seeds over sqrt(n); the differences of each softer stiffness from the stiffest, paired by
seed, with their mean, standard error, t and Student-t 95 % interval; then Q(t) in bins of W of simulated time from the earliest start of
averaging, per seed (seeds in ascending order; a bin a run does not cover in full, at its
start or its end, is left out for it), from its timeseries.csv. Units: Q in
rho_p d sqrt(g~ d), times in sqrt(d/g~), lengths in d, wall in s. Standard library only.
"""

import argparse
import csv
import decimal
import json
import math
import os
import sys


def value(x):
    """The number of a summary entry ({"value": v, ...}, {"value": v, "error": e} or v)."""
    if isinstance(x, dict):
        return x.get("value")
    return x


def rust_float(x):
    """x as Rust's `{}` prints an f64: the shortest round-trip digits, never an exponent
    (185.0 -> "185", 125.5 -> "125.5", 1e-05 -> "0.00001")."""
    r = format(decimal.Decimal(repr(float(x))), "f")
    if "." in r:
        r = r.rstrip("0").rstrip(".")
    return r


def run_row(rundir, t0, t1, windowed, from_start):
    with open(os.path.join(rundir, "summary.json")) as f:
        s = json.load(f)
    rec = windowed.get(os.path.basename(rundir))
    if rec is None or not rec.get("q"):
        raise ValueError("not in the window's records (saltus analyze left it out)")
    ts, qs, series = [], [], []
    with open(os.path.join(rundir, "timeseries.csv")) as f:
        rows = csv.reader(f)
        header = next(rows)
        if not header[0].startswith("t [") or not header[1].startswith("Q ["):
            raise ValueError(f"{rundir}/timeseries.csv: unexpected header {header[:2]}")
        for r in rows:
            t = float(r[0])
            series.append((t, float(r[1])))
    if len(series) < 2:
        raise ValueError("fewer than 2 samples in timeseries.csv")
    origin = series[0][0] if from_start else 0.0
    # the samples saltus_analysis's RunRecord::rewindow takes: within a quarter sampling
    # interval of the window's edges counts as inside
    edge = 0.25 * (series[-1][0] - series[0][0]) / (len(series) - 1)
    for t, q in series:
        if t0 - edge <= t - origin <= t1 + edge:
            ts.append(t)
            qs.append(q)
    if not ts:
        raise ValueError(f"no sample of timeseries.csv in the window {t0}:{t1}")
    # the record must have averaged exactly these samples (a records file made while the
    # run was still going, or before it was restarted, would not have)
    w = rec.get("window") or {}
    seen = (rec.get("t_stationary"), rec.get("averaged_kept"), w.get("origin"))
    if (None in seen or abs(seen[0] - ts[0]) > 1e-9
            or abs(seen[1] - (ts[-1] - ts[0])) > 1e-9 or abs(seen[2] - origin) > 1e-9):
        raise ValueError(
            f"its record averaged from t = {seen[0]} over {seen[1]} (origin {seen[2]}), its "
            f"timeseries.csv now gives {len(ts)} samples at t = {ts[0]}-{ts[-1]} (origin "
            f"{origin}) in the window: records.json is stale, run saltus analyze --window again")
    q, e = rec["q"]["value"], rec["q"]["error"]
    res = s.get("results") or {}
    qrun = res.get("Q") or {}
    eq = s.get("equilibration") or {}
    diag = s.get("diagnostics") or {}
    num = s.get("numerics") or {}
    contact = s.get("contact") or {}
    k = None
    for v in contact.values() if isinstance(contact, dict) else []:
        if isinstance(v, dict) and "stiffness" in v:
            k = v["stiffness"]
    if k is None:
        k = contact.get("stiffness") if isinstance(contact, dict) else None
    return {
        "id": os.path.basename(rundir),
        "k": k,
        "seed": (s.get("scene") or {}).get("seed"),
        "dt": value(num.get("dt")),
        "steps": num.get("steps"),
        "t_end": value((s.get("time") or {}).get("simulated")),
        "wall": value((s.get("time") or {}).get("wall")),
        "window": (ts[0], ts[-1], len(ts)),
        "q": q,
        "q_err": e,
        "q_run": qrun.get("value"),
        "q_run_err": qrun.get("error"),
        "stationary": eq.get("stationary"),
        "t_kept": value(eq.get("t_kept")),
        "p99": value(diag.get("impact_peak_overlap_p99")),
        "max_overlap": value(diag.get("run_max_overlap")),
        "top_hits": diag.get("top_hits"),
        "glued": diag.get("glued_layer_impacts"),
        "series": series,
        "sample": (series[1][0] - series[0][0]) if len(series) > 1 else 0.0,
    }


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--from", dest="t0", type=float, required=True,
                    help="window start, sqrt(d/g~)")
    ap.add_argument("--to", dest="t1", type=float, required=True,
                    help="window end, sqrt(d/g~)")
    ap.add_argument("--from-start", action="store_true",
                    help="the window counts from each run's start of averaging, as "
                         "`saltus analyze --window T0:T1 --from-start`")
    ap.add_argument("--records", default=None,
                    help="records.json of `saltus analyze DIR --window T0:T1 [--from-start]` "
                         "(default DIR/analysis-window-[from-start-]T0-T1/records.json)")
    ap.add_argument("--bin", type=float, default=25.0,
                    help="bin width of the Q(t) table, sqrt(d/g~) (default 25)")
    a = ap.parse_args()
    if not a.bin > 0:
        sys.exit(f"error: --bin {a.bin}: must be > 0 (sqrt(d/g~))")
    if not a.t1 > a.t0:
        sys.exit(f"error: --to {a.t1} must be above --from {a.t0} (sqrt(d/g~))")
    runs = os.path.join(a.dir, "runs")
    if not os.path.isdir(runs):
        sys.exit(f"error: {runs} is not a directory (DIR must be a campaign directory)")
    window = f"{rust_float(a.t0)}:{rust_float(a.t1)}"
    flag = " --from-start" if a.from_start else ""
    sub = "from-start-" if a.from_start else ""
    records = a.records or os.path.join(
        a.dir, f"analysis-window-{sub}{rust_float(a.t0)}-{rust_float(a.t1)}", "records.json")
    try:
        with open(records) as f:
            recs = json.load(f)["records"]
    except (OSError, KeyError, json.JSONDecodeError) as e:
        sys.exit(f"error: {records}: {e}; first run `saltus analyze {a.dir} "
                 f"--window {window}{flag} --no-figures`")
    windowed = {r["id"]: r for r in recs}
    for r in recs:
        w = r.get("window")
        w = w if isinstance(w, dict) else {}
        if (w.get("t0"), w.get("t1"), w.get("from_start")) != (a.t0, a.t1, a.from_start):
            sys.exit(f"error: {records}: run {r['id']} was averaged over {w or None}, "
                     f"not the window {window}{flag}")
    rows = []
    for name in sorted(os.listdir(runs)):
        d = os.path.join(runs, name)
        if not os.path.isfile(os.path.join(d, "summary.json")):
            print(f"# {name}: no summary.json yet, left out", file=sys.stderr)
            continue
        try:
            rows.append(run_row(d, a.t0, a.t1, windowed, a.from_start))
        except (ValueError, OSError, KeyError, json.JSONDecodeError) as e:
            print(f"# {name}: {e}, left out", file=sys.stderr)
    print("| k (m g~/d) | seed | dt | t_end | wall (s) | window [t0, t1] (samples) "
          "| Q over the window | Q of the run (from t_kept; stationary?) "
          "| impact p99, run max overlap (d) | top hits, glued-layer impacts |")
    print("| --- " * 10 + "|")
    for r in sorted(rows, key=lambda r: (-(r["k"] or 0), r["seed"] or 0)):
        w = r["window"]
        print(f"| {fmt(r['k'], '.4g')} | {r['seed']} | {fmt(r['dt'], '.4g')} "
              f"| {fmt(r['t_end'], '.1f')} | {fmt(r['wall'], '.0f')} "
              f"| [{w[0]:.1f}, {w[1]:.1f}] ({w[2]}) | {r['q']:.4f} ± {r['q_err']:.4f} "
              f"| {fmt(r['q_run'], '.4f')} ± {fmt(r['q_run_err'], '.4f')} "
              f"(from {fmt(r['t_kept'], '.1f')}; {r['stationary']}) "
              f"| {fmt(r['p99'], '.3f')}, {fmt(r['max_overlap'], '.3f')} "
              f"| {r['top_hits']}, {r['glued']} |")
    print()
    print("| k (m g~/d) | runs | mean Q over the window ± seed spread/sqrt(n) "
          "| mean of the runs' own errors | wall per run (s) |")
    print("| --- | --- | --- | --- | --- |")
    for k in sorted({r["k"] for r in rows}, key=lambda k: -(k or 0)):
        g = [r for r in rows if r["k"] == k]
        qs = [r["q"] for r in g]
        m = sum(qs) / len(qs)
        spread = (math.sqrt(sum((q - m) ** 2 for q in qs) / (len(qs) - 1) / len(qs))
                  if len(qs) > 1 else float("nan"))
        err = sum(r["q_err"] for r in g) / len(g)
        walls = [r["wall"] for r in g if r["wall"] is not None]
        wall = sum(walls) / len(walls) if len(walls) == len(g) else None
        print(f"| {fmt(k, '.4g')} | {len(g)} | {m:.4f} ± {spread:.4f} | {err:.4f} "
              f"| {fmt(wall, '.0f')} |")
    # paired by seed (a seed fixes the bed): each other stiffness minus the stiffest
    ks = sorted({r["k"] for r in rows}, key=lambda k: -(k or 0))
    by = {(r["k"], r["seed"]): r["q"] for r in rows}
    if len(ks) > 1:
        print()
        print("| k (m g~/d) minus the stiffest, per seed | seeds | differences (seed order) "
              "| mean ± its standard error (relative to the stiffest's mean) "
              "| t | 95 % interval (Student t, n - 1 degrees of freedom) |")
        print("| --- | --- | --- | --- | --- | --- |")
        for k in ks[1:]:
            seeds = sorted(s for (kk, s) in by if kk == k and (ks[0], s) in by)
            d = [by[(k, s)] - by[(ks[0], s)] for s in seeds]
            base = sum(by[(ks[0], s)] for s in seeds) / len(seeds) if seeds else float("nan")
            if len(d) < 2:
                print(f"| {fmt(k, '.4g')} | {len(d)} | - | - | - | - |")
                continue
            m = sum(d) / len(d)
            se = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1) / len(d))
            # two-sided 97.5 % quantiles of Student's t for 1..9 degrees of freedom
            tq = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262]
            q975 = tq[len(d) - 2] if len(d) - 2 < len(tq) else 1.96
            pc = lambda x: f"{100 * x / base:+.1f} %"
            print(f"| {fmt(k, '.4g')} | {len(d)} | {' '.join(f'{x:+.4f}' for x in d)} "
                  f"| {m:+.4f} ± {se:.4f} ({pc(m)} ± {100 * se / base:.1f} %) "
                  f"| {m / se if se > 0 else float('nan'):.1f} "
                  f"| {pc(m - q975 * se)} to {pc(m + q975 * se)} |")
    # Q(t) in bins, per seed (bins a run does not cover in full are left out for it)
    starts = [r["series"][0][0] for r in rows if r["series"]]
    if not starts:
        return
    t_start = min(starts)
    print()
    print(f"Q(t) per seed, in bins of {a.bin:g} from t = {t_start:.1f} (sqrt(d/g~)):")
    print()
    t_last = max(r["series"][-1][0] for r in rows if r["series"])
    edges = []
    lo = t_start
    while lo + a.bin <= t_last + 1e-9:
        edges.append((lo, lo + a.bin))
        lo += a.bin
    print("| t | " + " | ".join(f"k = {fmt(k, '.4g')}" for k in ks) + " |")
    print("| --- " * (len(ks) + 1) + "|")
    for lo, hi in edges:
        cells = []
        for k in ks:
            means = []
            for r in sorted(rows, key=lambda r: r["seed"] or 0):
                if r["k"] != k:
                    continue
                v = [q for t, q in r["series"] if lo <= t < hi]
                full = (r["series"] and r["series"][-1][0] >= hi - 1e-9
                        and r["series"][0][0] <= lo + r["sample"] + 1e-9)
                means.append(f"{sum(v) / len(v):.3f}" if v and full else "-")
            cells.append(" ".join(means) if means else "-")
        print(f"| {lo:.0f}-{hi:.0f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
