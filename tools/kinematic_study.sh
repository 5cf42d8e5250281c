#!/usr/bin/env bash
# The prescribed-flow drum study (docs/verification.md): S(t) of
# configs/verify/kinematic_drum.toml over one revolution on several grids,
# with the second-order transport, its thinc_bvd face states and the
# streamline order (the default, "streamline"), the same without the
# streamline order ("thinc_bvd"), with the superbee limiter ("superbee") and
# with Koren's ("second_order"), both without it, and the first-order scheme
# ("first_order"), and the default on a transport grid twice as fine as the
# flow grid of GRIDS ("refined2", numerics.transport_refinement = 2; with the
# fine grid's stream function by cubics across the free surface,
# numerics.refined_stencils = "cubic": "refined2_cubic"). Each
# run names its limiter and whether it takes the streamline order, so a run
# is the same whatever the defaults.
#
#   tools/kinematic_study.sh [OUT] [GRIDS] [SCHEMES]
#     OUT      run folders (default runs/kinematic)
#     GRIDS    cells across the 0.1 m drum (default "50 100 200 400": Δx = 2, 1, 0.5, 0.25 mm)
#     SCHEMES  default "streamline thinc_bvd superbee second_order first_order"
#
# A finished grid is skipped, an interrupted one continued from its checkpoint.
# Then docs/kinematic/S_kinematic.csv and docs/kinematic/S_kinematic.png are
# remade from every finished or partial run under OUT (rows of runs no longer
# under OUT are kept from the table there), and the last frame of the finest
# finished run of each scheme is copied there.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=${1:-runs/kinematic}
GRIDS=${2:-"50 100 200 400"}
SCHEMES=${3:-"streamline thinc_bvd superbee second_order first_order"}
BIN=${DRUMSEG:-$ROOT/build/drumseg}
for n in $GRIDS; do
  for s in $SCHEMES; do
    dir="$OUT/${s}_n$n"
    status=$(sed -n 's/.*"status": "\([a-z]*\)".*/\1/p' "$dir/summary.json" 2>/dev/null | head -1 || true)
    if [ "$status" = finished ]; then echo "$dir: finished"; continue; fi
    if [ -f "$dir/checkpoint.h5" ]; then
      "$BIN" run --restart "$dir"
    else
      off=(--set numerics.transport_streamline_order=false)
      case $s in
        streamline | refined2 | refined2_cubic)
          scheme=(--set numerics.transport_scheme='"second_order"' --set numerics.transport_limiter='"thinc_bvd"'
                  --set numerics.transport_streamline_order=true)
          case $s in
            refined2) scheme+=(--set numerics.transport_refinement=2 --set numerics.refined_stencils='"surface"') ;;
            refined2_cubic) scheme+=(--set numerics.transport_refinement=2 --set numerics.refined_stencils='"cubic"') ;;
          esac ;;
        thinc_bvd | superbee) scheme=(--set numerics.transport_scheme='"second_order"' --set numerics.transport_limiter="\"$s\"" "${off[@]}") ;;
        second_order) scheme=(--set numerics.transport_scheme='"second_order"' --set numerics.transport_limiter='"koren"' "${off[@]}") ;;
        *) scheme=(--set numerics.transport_scheme="\"$s\"") ;;
      esac
      "$BIN" run "$ROOT/configs/verify/kinematic_drum.toml" --out "$dir" \
        --set numerics.cells_across="$n" "${scheme[@]}"
    fi
  done
done
mkdir -p "$ROOT/docs/kinematic"
/usr/bin/python3 "$ROOT/tools/plot_kinematic.py" "$OUT" "$ROOT/docs/kinematic"
for s in second_order superbee thinc_bvd streamline first_order refined2 refined2_cubic; do
  best=""
  for d in "$OUT"/${s}_n*; do
    grep -q '"status": "finished"' "$d/summary.json" 2>/dev/null || continue
    n=${d##*_n}
    if [ -z "$best" ] || [ "$n" -gt "${best##*_n}" ]; then best=$d; fi
  done
  [ -n "$best" ] || continue
  last=$(ls "$best"/frames/frame_*.png 2>/dev/null | tail -n 1)
  [ -n "$last" ] && cp "$last" "$ROOT/docs/kinematic/frame_${s}_n${best##*_n}.png"
done
