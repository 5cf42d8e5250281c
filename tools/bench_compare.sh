#!/usr/bin/env bash
# Alternated drum benchmarks (docs/performance.md): each setting in turn,
# ROUNDS times, so that a noisy machine's drift hits all of them alike.
# One line per run: stage times, cell-updates/s (overall, median), solver
# iterations, transport substeps, loops and host read-backs per step.
#
#   tools/bench_compare.sh STATE STEPS ROUNDS < SETTINGS
#
# SETTINGS: one "label|binary|extra arguments" per line, e.g.
#   72f8893|/path/to/old/drumseg|
#   split|build/drumseg|--set numerics.air_expulsion=split
# THREADS (default 2) sets OMP_NUM_THREADS.
set -euo pipefail
state=${1:?benchmark state (checkpoint.h5)} steps=${2:?steps} rounds=${3:?rounds}
mapfile -t settings
for ((k = 1; k <= rounds; ++k)); do
  for line in "${settings[@]}"; do
    [ -n "$line" ] || continue
    IFS='|' read -r label bin args <<< "$line"
    # shellcheck disable=SC2086  # args are split on purpose
    out=$(OMP_NUM_THREADS=${THREADS:-2} "$bin" bench --state "$state" --steps "$steps" $args 2>&1) ||
      { echo "$label: failed"; echo "$out" | tail -n 3; continue; }
    pick() { echo "$out" | grep -oE "$1" | head -n 1 || true; }
    stages="$(pick 'viscous [0-9.]+ ms'), $(pick 'pressure [0-9.]+ ms'), $(pick 'transport [0-9.]+ ms')"
    rate="$(pick 'overall [0-9.e+]+') $(pick 'median [0-9.e+]+')"
    its=$(echo "$out" | sed -n 's/^iterations per step: //p')
    counts=$(echo "$out" | sed -nE 's/^per step: ([0-9]+) loops.* ([0-9]+) host read-backs.*/\1 loops, \2 host read-backs/p')
    echo "round $k, $label: $stages | $rate | $its | $counts"
  done
done
