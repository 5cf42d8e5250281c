#!/usr/bin/env bash
# The baseline of the drum benchmark (docs/performance.md): 72f8893's drumseg
# (0.9, first-order transport, before the multigrid levers) with this
# version's `drumseg bench --state FILE --steps N [--set k=v]` ported onto it,
# built against the same Kokkos as build/, so that tools/bench_compare.sh can
# run both binaries on the same state:
#
#   tools/build_baseline.sh [WORKDIR]            (default /work/baseline)
#   printf '72f8893|%s|\nthis|build/drumseg|\n' WORKDIR/build/drumseg |
#     tools/bench_compare.sh runs/bench_state_1mm/checkpoint.h5 10 3
#
# WORKDIR/src: a detached git worktree of 72f8893 with
# tools/baseline-72f8893.patch applied (a later run resets it to 72f8893 and
# applies the patch again); WORKDIR/build: its Release build (drumseg only).
# The port (the patch): drivers/bench_state.cpp, this version's bench on
# 72f8893's kernels, with a Simulation that composes the step as 72f8893's
# `drumseg run` did (TimeLoop::step: flow step retried with half the Δt while
# a solve does not converge, the phase transport, the checks); the state's
# configuration read with the keys 72f8893 knows (the others ignored) and
# 72f8893's defaults for its solver settings (viscous preconditioner,
# tolerance, smoothing) unless --set gives them, as this version's bench takes
# its own; stage timers in FlowSolver::step (core/profiling.hpp); accessors
# for the two multigrids (the V-cycle timings); the bench's options in
# drivers/main.cpp. Loops and host read-backs are not counted (72f8893 has no
# loop-layer counters); Kokkos kernels, fences, copies and allocations are.
#
# Environment: KOKKOS_DIR (a Kokkos' lib/cmake/Kokkos; default: Kokkos_DIR of
# build/CMakeCache.txt, else .deps/kokkos-openmp from tools/setup.sh),
# JOBS (default 1), NICE (default 10).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
work=${1:-/work/baseline}
commit=72f8893
patch=$here/tools/baseline-72f8893.patch
jobs=${JOBS:-1}
run_nice() { nice -n "${NICE:-10}" "$@"; }
work=$(realpath -m "$work")
src=$work/src build=$work/build

[ -f "$patch" ] || { echo "build_baseline: no $patch" >&2; exit 1; }
git -C "$here" rev-parse -q --verify "$commit^{commit}" > /dev/null || {
  echo "build_baseline: commit $commit is not in $here (a shallow clone? git fetch --unshallow)" >&2
  exit 1
}

# --- Kokkos: the one build/ uses --------------------------------------------
cache=$here/build/CMakeCache.txt
kokkos_dir=${KOKKOS_DIR:-}
compiler=
if [ -f "$cache" ]; then
  [ -n "$kokkos_dir" ] || kokkos_dir=$(sed -n 's/^Kokkos_DIR:[A-Z]*=//p' "$cache" | head -n 1)
  compiler=$(sed -n 's/^CMAKE_CXX_COMPILER:[A-Z]*=//p' "$cache" | head -n 1)
fi
[ -n "$kokkos_dir" ] || kokkos_dir=$here/.deps/kokkos-openmp/lib/cmake/Kokkos
[ -f "$kokkos_dir/KokkosConfig.cmake" ] || {
  echo "build_baseline: no Kokkos at $kokkos_dir (run tools/setup.sh, or set KOKKOS_DIR)" >&2
  exit 1
}

# --- 72f8893 with the port ----------------------------------------------------
mkdir -p "$work"
if [ -e "$src" ]; then
  top=$(git -C "$src" rev-parse --show-toplevel 2> /dev/null || true)
  [ "$top" = "$src" ] || { echo "build_baseline: $src exists and is not a git worktree" >&2; exit 1; }
  git -C "$src" checkout -q --detach -f "$commit"
  git -C "$src" reset -q --hard "$commit"
  git -C "$src" clean -q -f -d  # the files the port added
else
  git -C "$here" worktree add -q --force --detach "$src" "$commit"
fi
git -C "$src" apply "$patch"
echo "build_baseline: $src is $(git -C "$src" rev-parse --short=12 HEAD) with $(basename "$patch")"

# --- Release build of drumseg ---------------------------------------------------
args=(-DCMAKE_BUILD_TYPE=Release -DDRUMSEG_TESTS=OFF -DKokkos_DIR="$kokkos_dir")
[ -z "$compiler" ] || args+=(-DCMAKE_CXX_COMPILER="$compiler")
start=$SECONDS
run_nice cmake -S "$src" -B "$build" "${args[@]}" > "$work/configure.log" 2>&1 ||
  { tail -n 30 "$work/configure.log"; exit 1; }
grep -m 1 'Kokkos .* at ' "$work/configure.log" || true
if ! run_nice cmake --build "$build" --target drumseg -j "$jobs" > "$work/build.log" 2>&1; then
  grep -E -A 3 'error' "$work/build.log" | head -n 40 || tail -n 30 "$work/build.log"
  echo "build_baseline: build failed ($work/build.log)" >&2
  exit 1
fi
grep -E 'warning:' "$work/build.log" || true
echo "build_baseline: built in $((SECONDS - start)) s; run it as"
echo "  $build/drumseg bench --state STATE --steps N [--set k=v]"
echo "$build/drumseg"
