#!/usr/bin/python3
"""Plot the diagnostics of one or more runs: S(t), peak speed and surface angle.

    /usr/bin/python3 tools/plot_timeseries.py RUN_DIR [RUN_DIR ...] [-o out.png]

Reads RUN_DIR/timeseries.csv (drumseg run); needs Debian's python3-matplotlib.
"""
import csv
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: [float(r[k]) if r[k] not in ("", "nan") else float("nan") for r in rows]
            for k in rows[0]}


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    out = "timeseries.png"
    if "-o" in argv:
        k = argv.index("-o")
        out = argv[k + 1]
        argv = argv[:k] + argv[k + 2:]
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True, dpi=110)
    for d in argv:
        ts = read(os.path.join(d, "timeseries.csv"))
        label = os.path.basename(os.path.normpath(d))
        s_cols = [k for k in ts if k.startswith("S_")] or ["S"]
        for k in s_cols:
            ax[0].plot(ts["t_s"], ts[k], label=f"{label} {k}" if len(s_cols) > 1 else label)
        ax[1].plot(ts["t_s"], ts["max_speed_mps"], label=label)
        ax[2].plot(ts["t_s"], ts["surface_angle_deg"], label=label)
    ax[0].set_ylabel("segregation intensity S")
    ax[1].set_ylabel("peak grain speed / (m/s)")
    ax[2].set_ylabel("surface angle / deg")
    ax[2].set_xlabel("t / s")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
