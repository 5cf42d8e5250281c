#!/usr/bin/env bash
# Grid convergence of the reference case (issue 5, docs/physics.md §7): the 70 % 50:50 case
# at Δx ≈ 1, 0.7 and 0.5 mm, one after the other, then S(t) of all three in one
# figure. Hours to days on a workstation: a script you run, not a test.
#
#   tools/resolution_study.sh [OUT_DIR] [--set key=value ...]
#
# OUT_DIR (default runs/resolution) gets dx1.0mm/, dx0.7mm/, dx0.5mm/ (each what
# `drumseg run` writes), S_resolution.png (S(t) of every grid, a stopped one up
# to where it got) and S_resolution.csv (per grid: status, end time, steps,
# wall time, cell-updates/s (a running or SIGKILLed grid: blank, its end the
# last row), and S at 8, 16, …, 48 s, linear between the rows
# of timeseries.csv, nan past the grid's end; the table is printed too).
# Rerunning it continues: a finished grid is skipped, an interrupted one
# restarts from its checkpoint, first, before any grid not yet started
# (Ctrl-C / SIGTERM to drumseg checkpoint and stop it cleanly; the figure and
# table are then drawn of what there is, and the script exits with drumseg's
# status). Extra --set options go to every run
# (e.g. run.end_time; with any, finished grids are continued, not skipped).
# Threads: OMP_NUM_THREADS (default: all cores). DRUMSEG: the binary (default
# build/drumseg). RESOLUTION_GRIDS="name cells;name cells;..." replaces the
# three grids and RESOLUTION_TIMES="t1,t2,..." the table's times (a quick try,
# the test).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
drumseg=${DRUMSEG:-$here/build/drumseg}
cfg=$here/configs/triangle_fill70_small50.toml
out=runs/resolution
if [ $# -gt 0 ] && [ "${1#--}" = "$1" ]; then out=$1; shift; fi
extra=("$@")
[ -x "$drumseg" ] || { echo "no $drumseg: run tools/setup.sh first" >&2; exit 2; }
mkdir -p "$out"

# side 0.257 m across: 257, 367, 514 cells give Δx = 1.0, 0.70, 0.50 mm
IFS=';' read -ra grids <<< "${RESOLUTION_GRIDS:-1.0mm 257;0.7mm 367;0.5mm 514}"
times=${RESOLUTION_TIMES:-8,16,24,32,40,48}
finished() { [ -f "$1/summary.json" ] && grep -q '"status": "finished"' "$1/summary.json"; }
# An interrupted grid (a checkpoint, not finished) goes first, then the others
# in their order: a study carried over several sessions finishes what it
# started before it starts another grid.
order=() rest=()
for g in "${grids[@]}"; do
  set -- $g
  if [ -f "$out/dx$1/checkpoint.h5" ] && ! finished "$out/dx$1"; then order+=("$g"); else rest+=("$g"); fi
done
order+=(${rest[@]+"${rest[@]}"})
status=0
for g in "${order[@]}"; do
  set -- $g
  dir=$out/dx$1 cells=$2
  if finished "$dir" && [ ${#extra[@]} -eq 0 ]; then
    echo "== dx $1: finished before, skipped (give --set run.end_time=T to extend it)"
    continue
  fi
  set +e
  if [ -f "$dir/checkpoint.h5" ]; then
    echo "== dx $1: continuing from $dir/checkpoint.h5"
    "$drumseg" run --restart "$dir" "${extra[@]}"
  else
    echo "== dx $1 ($cells cells across) -> $dir"
    # Snapshots every 16 s (0, 16, 32, 48): the run folders are committed
    # between sessions (README); the steps land on the same times as with the
    # config's 1 s, so the fields do not change.
    "$drumseg" run "$cfg" --out "$dir" --set numerics.cells_across=$cells \
      --set output.snapshot_interval=16 "${extra[@]}"
  fi
  status=$?
  set -e
  if [ $status -ne 0 ]; then
    echo "== dx $1 stopped (status $status); rerun this script to continue" >&2
    break
  fi
done

names=() dirs=()
for g in "${grids[@]}"; do
  set -- $g
  [ -f "$out/dx$1/timeseries.csv" ] && names+=("$1 $2") && dirs+=("$out/dx$1")
done
if [ ${#dirs[@]} -gt 0 ]; then
  /usr/bin/python3 - "$here/tools" "$out" "$times" "${#dirs[@]}" "${names[@]}" "${dirs[@]}" <<'PY'
import json, math, os, sys
sys.path.insert(0, sys.argv[1])
from plot_timeseries import read, value_at  # noqa: E402 (it sets matplotlib to Agg)
import matplotlib.pyplot as plt  # noqa: E402
out, times, n = sys.argv[2], [float(x) for x in sys.argv[3].split(",")], int(sys.argv[4])
names, dirs = sys.argv[5:5 + n], sys.argv[5 + n:5 + 2 * n]


def s_at(ts, T):
    """S at T, linear between the rows; nan outside the rows' range."""
    v = value_at(ts, "S", T)
    return math.nan if v is None else v


fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
header = ["grid", "cells_across", "status", "t_end_s", "steps", "wall_s", "cell_updates_per_s"]
header += ["S_%g" % T for T in times]
rows = []
for name, d in zip(names, dirs):
    ts = read(os.path.join(d, "timeseries.csv"))
    t, s = ts["t_s"], ts["S"]
    summary = {}
    try:
        with open(os.path.join(d, "summary.json")) as f:
            summary = json.load(f)
    except (OSError, ValueError):
        pass  # a run that has not yet written one (it is written at each stop)
    grid, cells = name.split()
    status = summary.get("status", "running")
    label = "Δx = %s mm" % grid.replace("mm", "")
    if status != "finished" and t:
        label += " (to t = %.3g s)" % t[-1]
    ax.plot(t, s, label=label)
    # A running grid's summary.json is the one written at its start (zeros).
    done = status != "running"  # (also a grid killed by SIGKILL: its last summary)
    t_end = summary.get("t_s", math.nan) if done else (t[-1] if t else math.nan)
    rows.append([grid, cells, status, t_end]
                + [summary.get(k, "") if done else "" for k in ("steps", "wall_s", "cell_updates_per_s")]
                + [s_at(ts, T) for T in times])
ax.axhline(0.77, color="k", ls=":", label="reference, Δx ≈ 0.28 mm, 48 s")
ax.set_xlabel("t (s)"), ax.set_ylabel("S"), ax.legend(), ax.grid(alpha=0.3)
ax.set_title("70 % fill, 50:50, 2.5 rpm: segregation intensity")
fig.tight_layout()
fig.savefig(os.path.join(out, "S_resolution.png"))


def cell(x, digits=6):
    if isinstance(x, float):
        return "nan" if math.isnan(x) else "%.*g" % (digits, x)
    return str(x)


with open(os.path.join(out, "S_resolution.csv"), "w") as f:
    f.write(",".join(header) + "\n")
    for r in rows:
        f.write(",".join(cell(x, 10) for x in r) + "\n")
widths = [max(len(header[k]), *(len(cell(r[k])) for r in rows)) for k in range(len(header))]
for r in [header] + rows:
    print("  ".join((cell(x) if r is not header else x).rjust(w) for x, w in zip(r, widths)))
print("wrote", os.path.join(out, "S_resolution.png"), "and S_resolution.csv")
PY
fi
exit $status
