#!/usr/bin/env bash
# The effect on results of each step-cost lever (docs/performance.md): for
# the current defaults and for each lever alone (a --set), then all chosen
# levers together,
#   * S(16 s) of the default case (configs/triangle_fill70_small50.toml, 72
#     cells across), and its change against the defaults;
#   * the velocity after 20 steps from the drum benchmark's state, against
#     the defaults' (relative L2 difference), with the benchmark's cost.
# Writes OUT/levers.csv and the logs. LEVERS (one "name|key=value ..." per
# line, the first being the reference) replaces the list below.
#
#   tools/lever_study.sh OUT [STATE] [DRUMSEG]
#     STATE: the benchmark state (default runs/bench_state_1mm/checkpoint.h5,
#            from tools/make_bench_state.sh); DRUMSEG: default build/drumseg
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:?output folder}
state=${2:-$here/runs/bench_state_1mm/checkpoint.h5}
drumseg=${3:-$here/build/drumseg}
cfg=$here/configs/triangle_fill70_small50.toml
mkdir -p "$out"
# name|--set options (space-separated key=value; "-" for none)
if [ -n "${LEVERS:-}" ]; then
  mapfile -t levers <<< "$LEVERS"
else
levers=(
  "defaults|-"
  "previous_guess|numerics.viscous_initial_guess=previous"
  "viscous_tol_1e-8|numerics.viscous_tolerance=1e-8"
  "viscous_tol_1e-6|numerics.viscous_tolerance=1e-6"
  "pressure_tol_1e-9|numerics.pressure_tolerance=1e-9"
  "viscous_smoothing_1|numerics.viscous_smoothing=1"
  "all_chosen|numerics.viscous_initial_guess=previous numerics.viscous_tolerance=1e-8 numerics.pressure_tolerance=1e-9"
  "control_viscous_tol_1e-12|numerics.viscous_tolerance=1e-12"
  "control_pressure_tol_1e-13|numerics.pressure_tolerance=1e-13"
)
fi
echo "lever,set,S16,S16_change_pct,velocity_rel_l2_20_steps,bench_cell_updates_per_s,bench_viscous_its,bench_pressure_its" > "$out/levers.csv"
for entry in "${levers[@]}"; do
  name=${entry%%|*} sets=${entry#*|}
  args=()
  [ "$sets" != "-" ] && for kv in $sets; do args+=(--set "$kv"); done
  echo "== $name ($sets)"
  "$drumseg" run "$cfg" --out "$out/$name" --overwrite --set run.end_time=16 \
    --set output.frame_interval=0 "${args[@]}" > "$out/$name.run.log" 2>&1
  S=$(/usr/bin/python3 -c "import json;print(json.load(open('$out/$name/summary.json'))['S'])")
  ref=()
  [ -n "${first:-}" ] && ref=(--reference "$out/$first.state.h5")
  "$drumseg" bench --state "$state" --steps 20 "${args[@]}" --save-state "$out/$name.state.h5" \
    "${ref[@]}" > "$out/$name.bench.log" 2>&1
  rate=$(grep -oE "overall [0-9.e+]+" "$out/$name.bench.log" | cut -d" " -f2 || true)
  its=$(grep -oE "viscous [0-9.]+, pressure [0-9.]+" "$out/$name.bench.log" | tr -d ',' | awk '{print $2","$4}' || true)
  l2=$(grep -oE "relative L2 difference [0-9.e+-]+" "$out/$name.bench.log" | awk '{print $4}' || true)
  [ -z "${first:-}" ] && { first=$name; S0=$S; l2=0; }
  change=$(/usr/bin/python3 -c "print(f'{100*($S/$S0-1):.3f}')")
  echo "$name,\"$sets\",$S,$change,${l2:-nan},$rate,$its" | tee -a "$out/levers.csv"
done
