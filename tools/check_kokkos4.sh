#!/usr/bin/env bash
# Compatibility check against a current Kokkos (4.x), as a user who brings
# their own through Kokkos_ROOT: builds the given Kokkos release with OpenMP
# into a scratch folder, builds drumseg against it and runs the whole test
# suite. With --cuda, also configures and builds that Kokkos with CUDA for
# the Hopper architecture (HOPPER90) with the nvcc on PATH (or CUDA_ROOT) and
# drumseg against it (compile only: no GPU needed).
#
#   tools/check_kokkos4.sh KOKKOS_TARBALL [--cuda] [--work DIR]
#
# KOKKOS_TARBALL: a Kokkos release source (e.g. kokkos-4.6.01.tar.gz). The
# work folder (default .deps/kokkos4-check, ignored by git) keeps the builds
# between calls; drumseg's own setup (tools/setup.sh) never reads it.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
tarball= cuda=0 work="$ROOT/.deps/kokkos4-check"
while [ $# -gt 0 ]; do
  case $1 in
    --cuda) cuda=1 ;;
    --work) work=$2; shift ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) tarball=$1 ;;
  esac
  shift
done
[ -n "$tarball" ] && [ -f "$tarball" ] || { echo "check_kokkos4.sh: give the Kokkos release tarball (see --help)" >&2; exit 2; }
JOBS=${JOBS:-$(nproc)}
say() { printf '\n== %s\n' "$*"; }
mkdir -p "$work"
src="$work/src"
if [ ! -f "$src/.unpacked" ]; then
  say "unpacking $(basename "$tarball")"
  rm -rf "$src" && mkdir -p "$src"
  tar xzf "$tarball" -C "$src" --strip-components=1
  touch "$src/.unpacked"
fi
version=$(sed -nE 's/^ *set\(Kokkos_VERSION_(MAJOR|MINOR|PATCH) ([0-9]+)\).*/\2/p' "$src/CMakeLists.txt" | paste -sd. -)
say "Kokkos ${version:-?} from $tarball"

kokkos_build() {  # PREFIX cmake-options...
  local prefix=$1; shift
  [ -f "$prefix/.complete" ] && return 0
  rm -rf "$prefix" "$prefix.build"
  cmake -S "$src" -B "$prefix.build" -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_CXX_STANDARD=17 \
        -DCMAKE_BUILD_TYPE=Release -DKokkos_ENABLE_SERIAL=ON -DKokkos_ENABLE_TESTS=OFF "$@" \
        > "$prefix.log" 2>&1 || { tail -n 30 "$prefix.log"; return 1; }
  cmake --build "$prefix.build" -j "$JOBS" >> "$prefix.log" 2>&1 || { tail -n 40 "$prefix.log"; return 1; }
  cmake --install "$prefix.build" >> "$prefix.log" 2>&1
  rm -rf "$prefix.build"
  touch "$prefix/.complete"
}

say "1. Kokkos with OpenMP"
start=$(date +%s)
kokkos_build "$work/kokkos-openmp" -DKokkos_ENABLE_OPENMP=ON
echo "   built in $(( $(date +%s) - start )) s (or kept from an earlier call): $work/kokkos-openmp"

say "2. drumseg against it"
cmake -S "$ROOT" -B "$work/build-openmp" -DKokkos_ROOT="$work/kokkos-openmp" -DCMAKE_BUILD_TYPE=Release \
  > "$work/build-openmp.log" 2>&1 || { tail -n 30 "$work/build-openmp.log"; exit 1; }
cmake --build "$work/build-openmp" -j "$JOBS" >> "$work/build-openmp.log" 2>&1 ||
  { tail -n 40 "$work/build-openmp.log"; echo "check_kokkos4.sh: drumseg did not build" >&2; exit 1; }
warnings=$(grep -c "warning" "$work/build-openmp.log" || true)
echo "   built; compiler warnings: $warnings"
"$work/build-openmp/drumseg" --version

say "3. the tests"
ctest --test-dir "$work/build-openmp" --output-on-failure
status=0

if [ $cuda = 1 ]; then
  say "4. Kokkos with CUDA for HOPPER90 (compile only)"
  CUDA_ROOT=${CUDA_ROOT:-$(dirname "$(dirname "$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)")")}
  export PATH="$CUDA_ROOT/bin:$PATH"
  nvcc --version | tail -n 2
  # nvcc_wrapper's default architecture (sm_70) is gone from CUDA 13's nvcc,
  # and CMake's compiler check runs before Kokkos adds its own: give it.
  if kokkos_build "$work/kokkos-cuda" -DKokkos_ENABLE_CUDA=ON -DKokkos_ARCH_HOPPER90=ON \
       -DCMAKE_CXX_COMPILER="$src/bin/nvcc_wrapper" -DCMAKE_CXX_FLAGS=-arch=sm_90; then
    cmake -S "$ROOT" -B "$work/build-cuda" -DKokkos_ROOT="$work/kokkos-cuda" -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_CXX_COMPILER="$src/bin/nvcc_wrapper" -DCMAKE_CXX_FLAGS=-arch=sm_90 \
      > "$work/build-cuda.log" 2>&1 &&
      cmake --build "$work/build-cuda" -j "$JOBS" >> "$work/build-cuda.log" 2>&1 &&
      echo "   drumseg builds with Kokkos ${version:-?} + CUDA (HOPPER90): $work/build-cuda/drumseg" ||
      { tail -n 30 "$work/build-cuda.log"; echo "   drumseg did not build with CUDA"; status=1; }
  else
    echo "   Kokkos ${version:-?} did not build with this nvcc for HOPPER90 (log: $work/kokkos-cuda.log)"
    status=1
  fi
fi
exit $status
