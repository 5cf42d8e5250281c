#!/usr/bin/python3
"""S against cost for finished runs (docs/results.md, "Per cost").

    /usr/bin/python3 tools/per_cost.py LABEL=RUN_DIR [LABEL=RUN_DIR ...]
        [--binary build/drumseg] [--steps 20] [--rounds 3] [--threads 2]
        [--at 48] [--mean 40,48] [--csv out.csv] [--png out.png]

For each run: the cost of a step at the run's last state (`drumseg bench
--state RUN_DIR/checkpoint.h5 --steps N`, the runs alternated ROUNDS times
so that a drifting machine hits them alike; the median of the rounds'
seconds a step), times the run's steps (summary.json), against S at --at and
the mean of S over --mean (timeseries.csv). The last state is usually the
most segregated, where the transport takes most substeps, so the estimate
is an upper bound of the run's cost; compare runs by its ratios. Nothing
else should run meanwhile. Needs Debian's python3-matplotlib for --png.
"""
import argparse
import csv
import json
import os
import re
import statistics
import subprocess
import sys


def s_of(run, at, window):
    with open(os.path.join(run, "timeseries.csv")) as f:
        rows = [(float(r["t_s"]), float(r["S"])) for r in csv.DictReader(f) if r.get("S")]
    if not rows:
        sys.exit(f"{run}: timeseries.csv has no rows")
    t_end = rows[-1][0]
    if at > t_end * (1 + 1e-9):
        sys.exit(f"{run}: ends at t = {t_end:g} s, before --at {at:g}")
    s_at = min(rows, key=lambda r: abs(r[0] - at))[1]
    inside = [s for t, s in rows if window[0] - 1e-9 <= t <= window[1] + 1e-9]
    return s_at, (sum(inside) / len(inside) if inside else float("nan"))


def step_seconds(binary, run, steps, threads):
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_PROC_BIND="false")
    out = subprocess.run([binary, "bench", "--state", os.path.join(run, "checkpoint.h5"),
                          "--steps", str(steps)], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{run}: drumseg bench failed:\n{out.stdout[-800:]}{out.stderr[-800:]}")
    # The seconds a step from the overall rate (the printed "s per step" has
    # two digits): cells / (cell-updates/s).
    m = re.search(r"cell-updates/s:.* overall ([0-9.e+-]+) \((\d+) cells", out.stdout)
    if not m:
        sys.exit(f"{run}: no overall cell-updates/s in drumseg bench's output")
    return int(m.group(2)) / float(m.group(1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    ap.add_argument("--binary", default="build/drumseg")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--at", type=float, default=48.0)
    ap.add_argument("--mean", default="40,48")
    ap.add_argument("--csv")
    ap.add_argument("--png")
    a = ap.parse_args()
    window = [float(v) for v in a.mean.split(",")]
    if len(window) != 2 or window[0] > window[1]:
        sys.exit("--mean takes A,B with A <= B")
    runs = []
    for item in a.runs:
        label, sep, run = item.partition("=")
        if not sep or not label or not run:
            sys.exit(f"expected LABEL=RUN_DIR, got {item!r}")
        for f in ("checkpoint.h5", "summary.json", "timeseries.csv"):
            if not os.path.isfile(os.path.join(run, f)):
                sys.exit(f"{run}: no {f}")
        with open(os.path.join(run, "summary.json")) as f:
            summary = json.load(f)
        runs.append({"label": label, "run": run, "steps": int(summary["steps"]),
                     "dx_mm": 1e3 * float(summary["dx_m"]), "times": []})
    for k in range(a.rounds):
        for r in runs:
            r["times"].append(step_seconds(a.binary, r["run"], a.steps, a.threads))
            print(f"round {k + 1}, {r['label']}: {r['times'][-1]:.4f} s a step", flush=True)
    rows = []
    for r in runs:
        s_at, s_mean = s_of(r["run"], a.at, window)
        sec = statistics.median(r["times"])
        rows.append([r["label"], f"{r['dx_mm']:.3f}", f"{sec:.4f}", f"{min(r['times']):.4f}",
                     f"{max(r['times']):.4f}", r["steps"], f"{sec * r['steps']:.0f}",
                     f"{s_at:.4f}", f"{s_mean:.4f}"])
    head = ["label", "dx_mm", "s_per_step_median", "s_per_step_min", "s_per_step_max", "steps",
            "run_s_estimate", f"S_{a.at:g}s", f"S_mean_{window[0]:g}_{window[1]:g}s"]
    w = csv.writer(sys.stdout)
    w.writerow(head)
    w.writerows(rows)
    if a.csv:
        with open(a.csv, "w", newline="") as f:
            cw = csv.writer(f)
            cw.writerow(head)
            cw.writerows(rows)
    if a.png:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        cost = [float(r[6]) for r in rows]
        ax.plot(cost, [float(r[7]) for r in rows], "o", label=f"S({a.at:g} s)")
        ax.plot(cost, [float(r[8]) for r in rows], "s", mfc="none",
                label=f"mean S over {window[0]:g}–{window[1]:g} s")
        for r, c in zip(rows, cost):
            ax.annotate(r[0], (c, float(r[7])), textcoords="offset points", xytext=(5, 4),
                        fontsize=8)
        ax.set_xscale("log")
        ax.set_xlabel(f"estimated run, s on {a.threads} threads (step at the last state × steps)")
        ax.set_ylabel("segregation intensity S")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        fig.savefig(a.png, dpi=110)
        print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
