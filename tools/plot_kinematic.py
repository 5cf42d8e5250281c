#!/usr/bin/python3
"""Table and figure of the prescribed-flow drum study (tools/kinematic_study.sh).

    /usr/bin/python3 tools/plot_kinematic.py RUNS_DIR OUT_DIR

Reads RUNS_DIR/<scheme>_n<cells>/{timeseries.csv,steps.csv,summary.json} (a
run still going shows as far as it got) and writes OUT_DIR/S_kinematic.csv
(one row per run: S at 4, 8, ..., 24 s, cost) and OUT_DIR/S_kinematic.png
(S(t) per grid: thinc_bvd with the streamline order solid, the same on a
transport grid twice as fine (numerics.transport_refinement = 2, "refined2";
its grid is the flow grid's) dashed, and with its stream function by cubics
across the free surface (numerics.refined_stencils = "cubic", "refined2_cubic")
dash-dot-dotted, thinc_bvd alone dash-dotted, superbee
dotted; Koren's limiter solid, first order dashed). A
row of the OUT_DIR/S_kinematic.csv already there whose run is not under RUNS_DIR (run folders are not kept in git) stays in the
table and is drawn from its 4 s samples, with markers. Needs Debian's
python3-matplotlib.
"""
import csv
import json
import os
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

TIMES = [4, 8, 12, 16, 20, 24]
# Run-folder prefix: (order in the table, line style, legend name, figure panel).
SCHEMES = {"second_order": (0, "-", "second order (Koren)", 1),
           "superbee": (1, ":", "second order, superbee", 0),
           "thinc_bvd": (2, "-.", "second order, thinc_bvd", 0),
           "streamline": (3, "-", "thinc_bvd + streamline order", 0),
           "first_order": (4, "--", "first order", 1),
           "refined2": (5, "--", "thinc_bvd + streamline order, transport grid 2x finer", 0),
           "refined2_cubic": (6, (0, (6, 1, 1, 1, 1, 1)), "the same, its stream function by cubics across the surface", 0)}
# The panels' titles: the sharp limiters (the default: thinc_bvd with the
# streamline order; thinc_bvd alone; superbee), then Koren's and the
# first-order scheme; one colour per grid in both.
PANELS = ["default (dashed: transport 2x; dash-dot-dot: its cubic ψ), thinc_bvd, superbee",
          "second order with Koren's limiter, and first order"]
HEADER = (["scheme", "cells_across", "dx_mm", "status", "t_end_s"] + [f"S_{t}s" for t in TIMES]
          + ["steps", "substeps_per_step", "wall_s"])


def read_csv(path):
    with open(path) as f:
        rows = [r for r in csv.DictReader(f)]
    return [r for r in rows if all(v not in (None, "") for v in r.values())]


def at(ts, S, t):
    """S at time t, linear between rows; None past the end."""
    for k in range(1, len(ts)):
        if ts[k] >= t - 1e-9:
            w = (t - ts[k - 1]) / (ts[k] - ts[k - 1])
            return S[k - 1] + w * (S[k] - S[k - 1])
    return None


def main(runs, out):
    found = []
    for name in sorted(os.listdir(runs)) if os.path.isdir(runs) else []:
        m = re.fullmatch(r"(" + "|".join(SCHEMES) + r")_n(\d+)", name)
        d = os.path.join(runs, name)
        if not m or not os.path.exists(os.path.join(d, "timeseries.csv")):
            continue
        rows = read_csv(os.path.join(d, "timeseries.csv"))
        steps = read_csv(os.path.join(d, "steps.csv"))
        try:
            with open(os.path.join(d, "summary.json")) as f:
                summary = json.load(f)
        except (OSError, ValueError):
            summary = {}
        ts = [float(r["t_s"]) for r in rows]
        S = [float(r["S"]) for r in rows]
        sub = [int(r["transport_substeps"]) for r in steps]
        found.append(dict(scheme=m.group(1), cells=int(m.group(2)), dx=summary.get("dx_m"),
                          t=ts, S=S, status=summary.get("status", "?"),
                          steps=len(sub), substeps=sum(sub), wall=summary.get("wall_s")))
    # Rows of the table already there whose runs are gone: kept, drawn from the samples.
    table = os.path.join(out, "S_kinematic.csv")
    have = {(r["scheme"], r["cells"]) for r in found}
    kept = []
    if os.path.exists(table):
        with open(table) as f:
            for row in csv.DictReader(f):
                key = (row["scheme"], int(row["cells_across"]))
                if row["scheme"] not in SCHEMES or key in have:
                    continue
                pts = [(t, float(row[f"S_{t}s"])) for t in TIMES if row.get(f"S_{t}s")]
                kept.append(dict(scheme=key[0], cells=key[1], row=row,
                                 dx=float(row["dx_mm"]) * 1e-3 if row["dx_mm"] else None,
                                 t=[0.0] + [t for t, _ in pts], S=[0.0] + [v for _, v in pts]))
    if not found and not kept:
        sys.exit(f"plot_kinematic.py: no runs under {runs}")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "S_kinematic.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(HEADER)
        for r in sorted(found + kept, key=lambda r: (SCHEMES[r["scheme"]][0], r["cells"])):
            if "row" in r:
                w.writerow([r["row"].get(k, "") for k in HEADER])
                continue
            vals = [at(r["t"], r["S"], t) for t in TIMES]
            w.writerow([r["scheme"], r["cells"], f"{1e3 * r['dx']:.3g}" if r["dx"] else "",
                        r["status"], f"{r['t'][-1]:.4g}"]
                       + ["" if v is None else f"{v:.5f}" for v in vals]
                       + [r["steps"], f"{r['substeps'] / max(r['steps'], 1):.2f}",
                          "" if r["wall"] is None else f"{r['wall']:.0f}"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8), sharey=True)
    colours = {}
    palette = ["#d7191c", "#2b5ac8", "#1a9641", "#f08c00", "#7b3294"]
    for r in sorted(found + kept, key=lambda r: (r["cells"], SCHEMES[r["scheme"]][0])):
        c = colours.setdefault(r["cells"], palette[len(colours) % len(palette)])
        dx = f"{1e3 * r['dx']:.3g} mm" if r["dx"] else f"{r['cells']} cells"
        _, style, name, panel = SCHEMES[r["scheme"]]
        ax = axes[panel]
        ax.plot(r["t"], r["S"], color=c, ls=style, marker="o" if "row" in r else None,
                ms=3, label=f"{dx}, {name}")
    for ax, title in zip(axes, PANELS):
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax.set_title(title, fontsize=9)
    axes[0].set_ylabel("S")
    fig.suptitle("Prescribed-flow drum: segregation intensity S(t)"
                 " (markers: 4 s samples of runs no longer on disk)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "S_kinematic.png"), dpi=110)
    print(f"wrote {out}/S_kinematic.csv, {out}/S_kinematic.png")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
