#!/usr/bin/env bash
# The drum benchmark (`drumseg bench --state`): from a small run's checkpoint
# it runs the library step, prints its table, counts and V-cycles, and takes
# this version's solver settings unless --set gives them (the state here was
# run with block Gauss-Seidel and a loose viscous tolerance); two benchmarks
# of the same settings end with the same velocity, bit for bit.
# Usage: bench_state.sh DRUMSEG SOURCE_DIR WORK_DIR
set -euo pipefail
drumseg=$1 src=$2 work=$3
rm -rf "$work" && mkdir -p "$work"
cfg="$src/configs/triangle_fill70_small50.toml"
"$drumseg" run "$cfg" --out "$work/state" --set numerics.cells_across=40 --set run.end_time=0.4 \
  --set output.frame_interval=0 --set numerics.viscous_preconditioner=block_gauss_seidel \
  --set numerics.viscous_tolerance=1e-6 > "$work/run.log"
state="$work/state/checkpoint.h5"
fail() { echo "bench_state: $*"; exit 1; }

# Plain: this version's defaults (the coupled multigrid at 1e-8), not the state's.
"$drumseg" bench --state "$state" --steps 3 --save-state "$work/a.h5" > "$work/plain.log"
grep -q "^iterations per step: viscous" "$work/plain.log" || fail "no iterations line"
grep -qE "^per step: [0-9]+ loops .* [0-9]+ host read-backs" "$work/plain.log" || fail "no counts"
grep -qE "^[VW]-cycle, viscous coupled \(u, w\)" "$work/plain.log" ||
  fail "a plain benchmark did not take the default preconditioner"
[ "$(grep -cE '^ +[0-9]+ +[0-9.]+ +[0-9.]+ \|' "$work/plain.log")" -eq 3 ] || fail "not 3 step rows"

# --set gives the state's preconditioner back.
"$drumseg" bench --state "$state" --steps 3 --set numerics.viscous_preconditioner=block_gauss_seidel \
  > "$work/gs.log"
grep -q "^V-cycle, viscous u-block" "$work/gs.log" || fail "--set preconditioner ignored"

# The same settings again: the same velocity.
"$drumseg" bench --state "$state" --steps 3 --reference "$work/a.h5" > "$work/again.log"
grep -q "relative L2 difference 0.000e+00" "$work/again.log" || {
  grep "against the reference" "$work/again.log"
  fail "two benchmarks of the same settings differ"
}
# A looser viscous tolerance (the state's) gives another velocity.
"$drumseg" bench --state "$state" --steps 3 --set numerics.viscous_tolerance=1e-6 \
  --reference "$work/a.h5" > "$work/loose.log"
if grep -q "relative L2 difference 0.000e+00" "$work/loose.log"; then
  fail "--set viscous_tolerance changed nothing"
fi
echo "bench_state: ok"
