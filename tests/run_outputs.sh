#!/usr/bin/env bash
# `drumseg run` writes the initial state and the snapshots as HDF5 + XDMF with
# the resolved configuration embedded, and the output does not depend on the
# thread count (bit for bit at t = 0, to round-off after flow steps); the
# per-step checks stop a run that breaks them.
# Usage: run_outputs.sh DRUMSEG SOURCE_DIR WORK_DIR
set -euo pipefail
drumseg=$1 src=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
cfg="$src/configs/triangle_fill70_small50.toml"

OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/t1" --set numerics.cells_across=96 --set run.end_time=0.05 --set output.snapshot_interval=0.05 > "$work/t1.log"
OMP_NUM_THREADS=2 "$drumseg" run "$cfg" --out "$work/t2" --set numerics.cells_across=96 --set run.end_time=0.05 --set output.snapshot_interval=0.05 > "$work/t2.log"
grep -q "concurrency 1" "$work/t1.log" && grep -q "concurrency 2" "$work/t2.log"

for f in config.toml snapshot_000000.h5 snapshot_000000.xmf snapshots.xmf; do
  [ -s "$work/t1/$f" ] || { echo "missing $f"; exit 1; }
done
# The embedded configuration is the resolved one (the override included).
h5dump -A "$work/t1/snapshot_000000.h5" > "$work/attrs.txt"
grep -q 'cells_across = 96' "$work/attrs.txt"
grep -q 'fill = 0.7' "$work/attrs.txt"
grep -q 'ATTRIBUTE "git_hash"' "$work/attrs.txt"
# Identical initial state with 1 and 2 threads: every dataset and attribute.
h5diff "$work/t1/snapshot_000000.h5" "$work/t2/snapshot_000000.h5"
# After 5 flow steps: identical too (every sum has a fixed order).
/usr/bin/python3 "$src/tests/compare_snapshots.py" "$work/t1/snapshot_000001.h5" \
  "$work/t2/snapshot_000001.h5" 0 > "$work/threads.txt" || { cat "$work/threads.txt"; exit 1; }
tail -n 1 "$work/threads.txt"
cmp "$work/t1/config.toml" "$work/t2/config.toml"
# The XDMF sidecars are valid XML and point at datasets of the stated shape.
/usr/bin/python3 "$src/tests/check_xdmf.py" "$work/t1/snapshot_000000.xmf" "$work/t1/snapshots.xmf"
# The sidewall-support picture of the bed at rest (hydrostatic p): the walls
# hold the grains below a depth of W / (2 mu_W) = 5.41 mm, so the share of
# grain cells with R > 1 lies between those deeper than 5.41 mm ± half a cell.
/usr/bin/python3 "$src/tools/plot_snapshot.py" "$work/t1/snapshot_000000.h5" "$work/support.png" \
  --support > "$work/support.txt"
[ -s "$work/support.png" ]
/usr/bin/python3 - "$work/t1/snapshot_000000.h5" "$work/support.txt" <<'PY'
import re, sys, tomllib
import h5py, numpy as np
with h5py.File(sys.argv[1], "r") as f:
    a, fl = f.attrs, f["fields"]
    nz, dx, z0 = int(a["nz"]), float(a["dx"]), float(a["z0"])
    depth = f["drum"].attrs["surface_height_t0"] - (z0 + dx * (np.arange(nz) + 0.5))
    inside = (fl["kappa"][...] > 0) & (fl["phi_grains"][...] > 0.5)
    wall = tomllib.loads(bytes(a["config"]).decode())["sidewall"]
d = np.broadcast_to(depth[:, None], inside.shape)[inside]
limit = wall["gap"] / (2 * wall["friction"])
low, high = 100 * np.mean(d > limit + dx / 2), 100 * np.mean(d > limit - dx / 2)
got = float(re.search(r"R > 1 in ([0-9.]+) %", open(sys.argv[2]).read()).group(1))
print(f"support at rest: R > 1 in {got} % of the grain cells, expected {low:.1f}-{high:.1f} %")
sys.exit(0 if low - 0.05 <= got <= high + 0.05 else 1)
PY
# The S table of plot_timeseries.py: the two thread counts agree, the value at
# the end is the summary's S, between rows it is linear, the mean is that of
# the rows, and a time past the end shows "-".
/usr/bin/python3 "$src/tools/plot_timeseries.py" "$work/t1" "$work/t2" -o "$work/ts.png" \
  --at 0.05,0.03,1 --mean 0,0.05 > "$work/table.txt"
[ -s "$work/ts.png" ]
/usr/bin/python3 - "$work/table.txt" "$work/t1" <<'PY'
import csv, json, sys
import numpy as np
rows = [l.split() for l in open(sys.argv[1]) if l.split() and l.split()[0].endswith(("/t1", "/t2"))]
ts = list(csv.DictReader(open(sys.argv[2] + "/timeseries.csv")))
t, S = np.array([float(r["t_s"]) for r in ts]), np.array([float(r["S"]) for r in ts])
end = json.load(open(sys.argv[2] + "/summary.json"))["S"]
assert len(ts) >= 2 and abs(t[-1] - 0.05) < 1e-12, t
want = [f"{end:.5g}", f"{np.interp(0.03, t, S):.5g}", "-", f"{S.mean():.5g}"]
assert rows[0][1:] == want, (rows[0], want)
assert rows[1][1:] == [want[0], "(+0.00", "%)", want[1], "(+0.00", "%)", "-", want[3], "(+0.00", "%)"], rows[1]
print("S table:", " | ".join(" ".join(r) for r in rows))
PY
# A cut-off last line (a killed run) is dropped: the run reads as before it.
cp -r "$work/t1" "$work/cut" && printf '0.06,0.2' >> "$work/cut/timeseries.csv"
/usr/bin/python3 "$src/tools/plot_timeseries.py" "$work/t1" "$work/cut" -o "$work/cut.png" \
  --at 0.05,0.06 > "$work/cut.txt"
grep -Eq "/cut +[0-9.e-]+ \(\+0\.00 %\) +-$" "$work/cut.txt" || { echo "cut-off line:"; cat "$work/cut.txt"; exit 1; }
# The resolved configuration reads back to itself, and a run of it is a run of
# the original config: named after it, in runs/<its name> by default.
exe=$(realpath "$drumseg") resolved=$(realpath "$work/t1/config.toml")
mkdir "$work/cwd" && (cd "$work/cwd" && "$exe" run "$resolved" > /dev/null)
t3="$work/cwd/runs/triangle_fill70_small50"
diff <(grep -v '^#' "$work/t1/config.toml") <(grep -v '^#' "$t3/config.toml")
grep -q '^  "config": "triangle_fill70_small50",$' "$t3/summary.json" || { cat "$t3/summary.json"; exit 1; }
# Run again from there, its default folder is its own: the finished run there is
# replaced, under the same name (read before that run's summary is deleted).
(cd "$work/cwd" && "$exe" run runs/triangle_fill70_small50/config.toml > "$work/again.log")
grep -q "deleted .* files of the earlier run (finished)" "$work/again.log" &&
  grep -q '^  "config": "triangle_fill70_small50",$' "$t3/summary.json" || { cat "$t3/summary.json"; exit 1; }
# The per-step checks stop a run: with run.check_tolerance below round-off
# (|sum - 1| or the mass drift is ~1e-16 after the first step) the run fails at step 1 with
# exit status 1, says which check and where the failing state is, and keeps
# what it wrote before (the state at t = 0, the summary with the reason).
OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/strict" --set numerics.cells_across=40 \
  --set run.end_time=0.5 --set run.check_tolerance=1e-17 > "$work/strict.log" 2>&1 && st=0 || st=$?
[ $st -eq 1 ] && grep -Eq "(no longer sum to 1 .*> run.check_tolerance = 1e-17\)|mass drifted by .* > run.check_tolerance = 1e-17) at step 1 " "$work/strict.log" ||
  { echo "strict check: status $st"; cat "$work/strict.log"; exit 1; }
[ -s "$work/strict/failure.h5" ] && [ -s "$work/strict/snapshot_000000.h5" ] &&
  grep -q '"status": "failed"' "$work/strict/summary.json" &&
  grep -Eq '"reason": "(the phase fractions no longer sum to 1|a phase.s mass drifted)' "$work/strict/summary.json"
# The default tolerance (1e-12) lets the same run through those steps.
OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/default_tol" --set numerics.cells_across=40 \
  --set run.end_time=0.05 > "$work/default_tol.log"
grep -q '"status": "finished"' "$work/default_tol/summary.json"
echo "run outputs: OK"
