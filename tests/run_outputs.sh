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
# The resolved configuration reads back to itself.
"$drumseg" run "$work/t1/config.toml" --out "$work/t3" > /dev/null
diff <(grep -v '^#' "$work/t1/config.toml") <(grep -v '^#' "$work/t3/config.toml")
# The per-step checks stop a run: with run.check_tolerance below round-off
# (|sum - 1| is 1.1e-16 after the first step) the run fails at step 1 with
# exit status 1, says which check and where the failing state is, and keeps
# what it wrote before (the state at t = 0, the summary with the reason).
set +e
OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/strict" --set numerics.cells_across=40 \
  --set run.end_time=0.5 --set run.check_tolerance=1e-17 > "$work/strict.log" 2>&1
st=$?
set -e
[ $st -eq 1 ] && grep -q "no longer sum to 1 .*> run.check_tolerance = 1e-17) at step 1 " "$work/strict.log" ||
  { echo "strict check: status $st"; cat "$work/strict.log"; exit 1; }
[ -s "$work/strict/failure.h5" ] && [ -s "$work/strict/snapshot_000000.h5" ] &&
  grep -q '"status": "failed"' "$work/strict/summary.json" &&
  grep -q '"reason": "the phase fractions no longer sum to 1' "$work/strict/summary.json"
# The default tolerance (1e-12) lets the same run through those steps.
OMP_NUM_THREADS=1 "$drumseg" run "$cfg" --out "$work/default_tol" --set numerics.cells_across=40 \
  --set run.end_time=0.05 > "$work/default_tol.log"
grep -q '"status": "finished"' "$work/default_tol/summary.json"
echo "run outputs: OK"
