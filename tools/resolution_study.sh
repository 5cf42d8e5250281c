#!/usr/bin/env bash
# Grid convergence of the reference case (issue 5, SPEC §7): the 70 % 50:50 case
# at Δx ≈ 1, 0.7 and 0.5 mm, one after the other, then S(t) of all three in one
# figure. Hours to days on a workstation: a script you run, not a test.
#
#   tools/resolution_study.sh [OUT_DIR] [--set key=value ...]
#
# OUT_DIR (default runs/resolution) gets dx1.0mm/, dx0.7mm/, dx0.5mm/ (each what
# `drumseg run` writes), S_resolution.png and S_resolution.csv (S at 8, 16, …,
# 48 s per grid). Rerunning it continues: a finished grid is skipped, an
# interrupted one restarts from its checkpoint (Ctrl-C / SIGTERM checkpoint
# and stop cleanly). Extra --set options go to every run (e.g. run.end_time).
# Threads: OMP_NUM_THREADS (default: all cores).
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
# (RESOLUTION_GRIDS="name cells;name cells;..." replaces them, e.g. for a quick try).
IFS=';' read -ra grids <<< "${RESOLUTION_GRIDS:-1.0mm 257;0.7mm 367;0.5mm 514}"
for g in "${grids[@]}"; do
  set -- $g
  dir=$out/dx$1 cells=$2
  if [ -f "$dir/summary.json" ] && grep -q '"status": "finished"' "$dir/summary.json" \
     && [ ${#extra[@]} -eq 0 ]; then
    echo "== dx $1: finished before, skipped (give --set run.end_time=T to extend it)"
    continue
  fi
  if [ -f "$dir/checkpoint.h5" ]; then
    echo "== dx $1: continuing from $dir/checkpoint.h5"
    set +e
    "$drumseg" run --restart "$dir" "${extra[@]}"
    st=$?
  else
    echo "== dx $1 ($cells cells across) -> $dir"
    set +e
    "$drumseg" run "$cfg" --out "$dir" --set numerics.cells_across=$cells "${extra[@]}"
    st=$?
  fi
  set -e
  if [ $st -ne 0 ]; then
    echo "== dx $1 stopped (status $st); rerun this script to continue" >&2
    exit $st
  fi
done

dirs=()
for g in "${grids[@]}"; do set -- $g; [ -f "$out/dx$1/timeseries.csv" ] && dirs+=("$out/dx$1"); done
/usr/bin/python3 - "$out" "${dirs[@]}" <<'EOF'
import csv, os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
out, dirs = sys.argv[1], sys.argv[2:]
fig, ax = plt.subplots(figsize=(7, 4.5), dpi=110)
rows = []
for d in dirs:
    with open(os.path.join(d, "timeseries.csv")) as f:
        ts = list(csv.DictReader(f))
    t = [float(r["t_s"]) for r in ts]
    s = [float(r["S"]) for r in ts]
    name = os.path.basename(d).replace("dx", "Δx = ").replace("mm", " mm")
    ax.plot(t, s, label=name)
    at = {}
    for T in (8, 16, 24, 32, 40, 48):
        near = [k for k, tk in enumerate(t) if abs(tk - T) < 1e-6]
        at[T] = s[near[0]] if near else float("nan")
    rows.append([os.path.basename(d), t[-1]] + [at[T] for T in (8, 16, 24, 32, 40, 48)])
ax.axhline(0.77, color="k", ls=":", label="reference, Δx ≈ 0.28 mm, 48 s")
ax.set_xlabel("t (s)"), ax.set_ylabel("S"), ax.legend(), ax.grid(alpha=0.3)
ax.set_title("70 % fill, 50:50, 2.5 rpm: segregation intensity")
fig.tight_layout()
fig.savefig(os.path.join(out, "S_resolution.png"))
with open(os.path.join(out, "S_resolution.csv"), "w") as f:
    f.write("grid,t_end_s,S_8,S_16,S_24,S_32,S_40,S_48\n")
    for r in rows:
        f.write(",".join(str(x) for x in r) + "\n")
print("wrote", os.path.join(out, "S_resolution.png"), "and S_resolution.csv")
EOF
