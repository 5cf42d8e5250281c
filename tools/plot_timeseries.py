#!/usr/bin/python3
"""Plot the diagnostics of one or more runs: S(t), peak speed and surface angle.

    /usr/bin/python3 tools/plot_timeseries.py RUN_DIR [RUN_DIR ...] [-o out.png]
                                              [--at T1,T2,...] [--mean A,B]

Reads RUN_DIR/timeseries.csv (drumseg run; a run still going or stopped
shows as far as it got); needs Debian's python3-matplotlib.

--at T1,T2,...  also print a table of S at these times (s; linear between the
                diagnostics rows, "-" past a run's end) for every run, with
                each run's relative difference from the first run's value.
--mean A,B      add the mean of S over the rows with A <= t <= B to the table.
A NaN in S (no grains yet) shows as nan.
"""
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path) as f:
        reader = csv.DictReader(f)
        keys = reader.fieldnames or ["t_s", "S"]
        # (A killed run can leave a cut-off last line: short of fields, dropped.)
        rows = [r for r in reader if all(r.get(k) is not None for k in keys)]
    # (A run that has just started has the header only: empty columns.)
    return {k: [float(r[k]) if r[k] not in ("", "nan") else float("nan") for r in rows]
            for k in keys}


def s_columns(ts):
    """The S columns of a run: S_<species> for n >= 3 species, else S."""
    return [k for k in ts if k.startswith("S_")] or ["S"]


def value_at(ts, key, t):
    """S at time t, linear between rows; None outside the rows' range."""
    times, values = ts["t_s"], ts[key]
    if not times or t < times[0] - 1e-9 or t > times[-1] + 1e-9:
        return None
    for k in range(len(times)):
        if abs(times[k] - t) <= 1e-9:
            return values[k]
        if times[k] > t:
            a = (t - times[k - 1]) / (times[k] - times[k - 1])
            return values[k - 1] + a * (values[k] - values[k - 1])
    return values[-1]


def mean_over(ts, key, a, b):
    v = [x for t, x in zip(ts["t_s"], ts[key]) if a - 1e-9 <= t <= b + 1e-9]
    # Only when the run covers the whole interval (else it is not comparable).
    if not v or ts["t_s"][-1] < b - 1e-9:
        return None
    return sum(v) / len(v)


def print_table(runs, times, mean):
    heads = [f"{t:g} s" for t in times] + ([f"mean {mean[0]:g}-{mean[1]:g} s"] if mean else [])
    width = max(len(label) for label, _ in runs) + 2
    print("S".ljust(width) + "".join(" " + h.rjust(21) for h in heads))
    first = {}
    for n, (label, ts) in enumerate(runs):
        for key in s_columns(ts):
            values = [value_at(ts, key, t) for t in times]
            if mean:
                values.append(mean_over(ts, key, *mean))
            if n == 0:
                first[key] = values
            cells = []
            for v, ref in zip(values, first.get(key, [None] * len(values))):
                if v is None:
                    cells.append("-")
                elif n == 0 or ref is None or ref == 0:
                    cells.append(f"{v:.5g}")
                else:
                    cells.append(f"{v:.5g} ({100 * (v / ref - 1):+.2f} %)")
            name = label if key == "S" else f"{label} {key}"
            print(name.ljust(width) + "".join(" " + c.rjust(21) for c in cells))


def numbers(text, option, count=None):
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if not all(math.isfinite(x) for x in v) or (count == 2 and len(v) == 2 and v[0] > v[1]):
        v = []
    if not v or (count and len(v) != count):
        print(f"plot_timeseries.py: {option} takes "
              + (f"{count} comma-separated numbers A <= B" if count else "comma-separated numbers")
              + f", got '{text}' (--help for the usage)", file=sys.stderr)
        raise SystemExit(2)
    return v


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    out = "timeseries.png"
    times, mean = None, None
    for opt in ("-o", "--at", "--mean"):
        if opt in argv:
            k = argv.index(opt)
            if k + 1 >= len(argv):
                print(f"plot_timeseries.py: {opt} needs a value\n{__doc__}", file=sys.stderr)
                return 2
            value = argv[k + 1]
            argv = argv[:k] + argv[k + 2:]
            if opt == "-o":
                out = value
            elif opt == "--at":
                times = numbers(value, opt)
            else:
                mean = numbers(value, opt, 2)
    unknown = [a for a in argv if a.startswith("-")]
    missing = [d for d in argv if not d.startswith("-") and not os.path.isfile(os.path.join(d, "timeseries.csv"))]
    if unknown or missing or not argv:
        why = ([f"unknown option {' '.join(unknown)}"] if unknown else []) + (
            [f"no timeseries.csv in {', '.join(missing)}"] if missing else []) or ["no run folder"]
        print(f"plot_timeseries.py: {'; '.join(why)}\n{__doc__}", file=sys.stderr)
        return 2
    runs = []
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True, dpi=110)
    for d in argv:
        ts = read(os.path.join(d, "timeseries.csv"))
        label = os.path.basename(os.path.normpath(d))
        runs.append((d, ts))
        s_cols = s_columns(ts)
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
    if times or mean:
        print_table(runs, times or [], mean)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
