#!/usr/bin/python3
"""Plot the CG iterations per step of one or more runs against time.

    /usr/bin/python3 tools/plot_solver_iterations.py RUN_DIR[=LABEL] [...]
                     [-o out.png] [--solver viscous|pressure] [--window A,B]

Reads RUN_DIR/steps.csv (drumseg run); needs Debian's python3-matplotlib.
Each run is drawn per step (thin) and as a running mean over 0.1 s (thick).
--window A,B prints each run's peak and mean over A <= t <= B (the issue's
measure of grid independence at the avalanche onset: 3.5,5).
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path, column):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    if not rows or column not in rows[0]:
        sys.exit(f"{path}: no column {column}")
    return [float(r["t_s"]) for r in rows], [int(r[column]) for r in rows]


def running_mean(t, v, width):
    out, lo, acc = [], 0, 0.0
    for hi in range(len(t)):
        acc += v[hi]
        while t[hi] - t[lo] > width:
            acc -= v[lo]
            lo += 1
        out.append(acc / (hi - lo + 1))
    return out


def main(argv):
    runs, out, solver, window = [], "solver_iterations.png", "viscous", None
    k = 0
    while k < len(argv):
        a = argv[k]
        if a == "-o":
            out, k = argv[k + 1], k + 2
        elif a == "--solver":
            solver, k = argv[k + 1], k + 2
        elif a == "--window":
            window, k = [float(x) for x in argv[k + 1].split(",")], k + 2
        elif a in ("-h", "--help"):
            print(__doc__)
            return 0
        else:
            path, _, label = a.partition("=")
            runs.append((path, label or path.rstrip("/").split("/")[-1]))
            k += 1
    if not runs or solver not in ("viscous", "pressure"):
        print(__doc__)
        return 2
    fig, ax = plt.subplots(figsize=(8, 4))
    for path, label in runs:
        t, v = read(path + "/steps.csv", solver + "_iterations")
        line, = ax.plot(t, v, lw=0.4, alpha=0.5)
        ax.plot(t, running_mean(t, v, 0.1), lw=1.8, color=line.get_color(), label=label)
        if window:
            w = [x for s, x in zip(t, v) if window[0] <= s <= window[1]]
            if w:
                print(f"{label}: {solver} iterations over t = {window[0]:g}-{window[1]:g} s: "
                      f"peak {max(w)}, mean {sum(w) / len(w):.1f} ({len(w)} steps)")
    if window:
        ax.axvspan(window[0], window[1], color="0.9", zorder=0)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"{solver} CG iterations per step")
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
