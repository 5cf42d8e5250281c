#!/usr/bin/env bash
# The flowing state of the drum benchmark (`drumseg bench --state`): the 70 %
# 50:50 triangle at Δx = 1 mm (257 cells across) run from rest to t = 5 s,
# the avalanche onset, where the viscous solve is hardest. Writes
# OUT/checkpoint.h5 (≈ 1.3 MB; OUT defaults to runs/bench_state_1mm). About
# 2 min on two cores (measured at dc68d17).
#
#   tools/make_bench_state.sh [OUT] [DRUMSEG]     (DRUMSEG: default build/drumseg)
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$here/runs/bench_state_1mm}
drumseg=${2:-$here/build/drumseg}
end_time=${BENCH_STATE_TIME:-5}
"$drumseg" run "$here/configs/triangle_fill70_small50.toml" --out "$out" --overwrite \
  --set numerics.cells_across=257 --set run.end_time="$end_time" \
  --set output.frame_interval=0 --set output.snapshot_interval=1e9
echo "bench state: $out/checkpoint.h5 (t = $end_time s); run: drumseg bench --state $out/checkpoint.h5"
