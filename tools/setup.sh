#!/usr/bin/env bash
# drumseg setup on Debian 12: installs the Debian packages, builds Kokkos 3.4.1
# from Debian's trilinos source package into .deps/, then builds drumseg.
#
#   tools/setup.sh            OpenMP build      -> build/drumseg
#   tools/setup.sh --cuda     CUDA (Ampere80)   -> build-cuda/drumseg (compile only here)
#   tools/setup.sh --debug    Debug + Kokkos bounds checking -> build-debug/drumseg
#
# A second run only rebuilds what changed. Environment: DRUMSEG_DEBIAN_MIRROR
# (the archive `apt-get source` fetches trilinos from; default: the one that
# serves bookworm main in this machine's own apt sources), CUDA_ROOT (default:
# nvcc on PATH or /usr/local/cuda), JOBS (default: nproc).
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
DEPS="$ROOT/.deps"
JOBS=${JOBS:-$(nproc)}
# The archive of this machine's apt sources that serves bookworm main: one-line
# (sources.list, *.list) or deb822 (*.sources) entries.
apt_mirror() {
  local f
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -f "$f" ] || continue
    awk '$1 ~ /^deb(-src)?$/ { u = ""; s = ""; for (i = 2; i <= NF; ++i) {
           if ($i ~ /^\[/) { while ($i !~ /\]$/) ++i; continue }
           if (u == "") u = $i; else if (s == "") { s = $i; break } }
         if (s == "bookworm" && $0 ~ / main( |$)/) { print u; exit } }' "$f"
  done
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    awk 'BEGIN { RS = ""; FS = "\n" } {
           u = ""; ok = 0; main = 0
           for (i = 1; i <= NF; ++i) {
             if ($i ~ /^URIs:/) { split(substr($i, 6), a, " "); u = a[1] }
             if ($i ~ /^Suites:/ && $i ~ /[ ]bookworm( |$)/) ok = 1
             if ($i ~ /^Components:/ && $i ~ /[ ]main( |$)/) main = 1 }
           if (u != "" && ok && main) { print u; exit } }' "$f"
  done
}
MIRROR=${DRUMSEG_DEBIAN_MIRROR:-$(apt_mirror | head -n 1)}
variant=openmp
case "${1:-}" in
  "") ;;
  --cuda) variant=cuda ;;
  --debug) variant=debug ;;
  -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
  *) echo "setup.sh: unknown option '$1' (use --cuda, --debug or nothing)" >&2; exit 2 ;;
esac

say() { printf '\033[1m== %s\033[0m\n' "$*"; }
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo

# --- 1. Debian packages --------------------------------------------------------
PACKAGES=(build-essential cmake pkg-config git ca-certificates
          libeigen3-dev libhdf5-dev hdf5-tools libfftw3-dev libtomlplusplus-dev libcli11-dev
          libgtest-dev libpng-dev libopenmpi-dev openmpi-bin
          python3-numpy python3-matplotlib python3-h5py python3-pil
          ffmpeg)  # ffmpeg: DIR/movie.mp4 from the frames (test movie)
missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  say "installing Debian packages: ${missing[*]}"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# --- 2. Kokkos 3.4.1 source from Debian's trilinos package -------------------------
# Sets SRC to the extracted Kokkos source tree.
kokkos_source() {
  local src="$DEPS/src/kokkos-3.4.1"
  SRC=$src
  if [ ! -f "$src/CMakeLists.txt" ]; then
    [ -n "$MIRROR" ] || { echo "setup.sh: no apt source of this machine serves Debian bookworm main;" \
      "set DRUMSEG_DEBIAN_MIRROR to a Debian archive URL" >&2; exit 1; }
    say "fetching Kokkos 3.4.1 (Debian source package trilinos from $MIRROR)"
    local apt="$DEPS/apt"
    mkdir -p "$apt/lists/partial" "$apt/cache/archives/partial" "$DEPS/src"
    # A private deb-src list, lists and cache: /etc/apt is never touched.
    echo "deb-src [signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] $MIRROR bookworm main" \
      > "$apt/sources.list"
    local o=(-o "Dir::Etc::SourceList=$apt/sources.list" -o "Dir::Etc::SourceParts=/dev/null"
             -o "Dir::State::Lists=$apt/lists" -o "Dir::Cache=$apt/cache"
             -o "Debug::NoLocking=1")
    [ "$(id -u)" -ne 0 ] || o+=(-o "APT::Sandbox::User=root")
    apt-get "${o[@]}" update -q
    (cd "$DEPS/src" && apt-get "${o[@]}" source --download-only trilinos)
    local tarball
    tarball=$(ls "$DEPS"/src/trilinos_*.orig.tar.gz | head -n 1)
    local tmp="$DEPS/src/extract"
    rm -rf "$tmp" && mkdir -p "$tmp"
    tar -xzf "$tarball" -C "$tmp" --wildcards '*/packages/kokkos/*'
    rm -rf "$src" && mv "$tmp"/*/packages/kokkos "$src" && rm -rf "$tmp"
    grep -q "tag:  3.4.01" "$src/master_history.txt" ||
      { echo "setup.sh: the trilinos package does not hold Kokkos 3.4.1" >&2; exit 1; }
    rm -f "$DEPS"/src/trilinos_*
  fi
}

# build_kokkos PREFIX SOURCE [cmake options...]
build_kokkos() {
  local prefix=$1 src=$2
  shift 2
  if [ -f "$prefix/.complete" ]; then return; fi
  say "building Kokkos into ${prefix#$ROOT/} ($*)"
  local bld="$prefix.build"
  rm -rf "$bld" "$prefix"
  cmake -S "$src" -B "$bld" -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_CXX_STANDARD=17 \
        -DKokkos_ENABLE_SERIAL=ON -DKokkos_ENABLE_TESTS=OFF "$@" > "$bld.log" 2>&1 ||
    { tail -n 30 "$bld.log"; exit 1; }
  cmake --build "$bld" -j "$JOBS" >> "$bld.log" 2>&1 || { tail -n 40 "$bld.log"; exit 1; }
  cmake --install "$bld" >> "$bld.log" 2>&1
  rm -rf "$bld"
  touch "$prefix/.complete"
}

kokkos_source
case $variant in
  openmp)
    build_kokkos "$DEPS/kokkos-openmp" "$SRC" -DCMAKE_BUILD_TYPE=Release -DKokkos_ENABLE_OPENMP=ON
    KOKKOS="$DEPS/kokkos-openmp"; BUILD="$ROOT/build"; EXTRA=(-DCMAKE_BUILD_TYPE=Release) ;;
  debug)
    build_kokkos "$DEPS/kokkos-openmp-debug" "$SRC" -DCMAKE_BUILD_TYPE=Debug \
      -DKokkos_ENABLE_OPENMP=ON -DKokkos_ENABLE_DEBUG=ON -DKokkos_ENABLE_DEBUG_BOUNDS_CHECK=ON
    KOKKOS="$DEPS/kokkos-openmp-debug"; BUILD="$ROOT/build-debug"; EXTRA=(-DCMAKE_BUILD_TYPE=Debug) ;;
  cuda)
    CUDA_ROOT=${CUDA_ROOT:-$(dirname "$(dirname "$(command -v nvcc || echo /usr/local/cuda/bin/nvcc)")")}
    [ -x "$CUDA_ROOT/bin/nvcc" ] || { echo "setup.sh: no nvcc under $CUDA_ROOT (set CUDA_ROOT)" >&2; exit 1; }
    export CUDA_ROOT PATH="$CUDA_ROOT/bin:$PATH"
    CSRC="$DEPS/src/kokkos-3.4.1-cuda"
    if [ ! -f "$CSRC/.patched" ]; then
      # Kokkos 3.4.1 predates CUDA 13: default arch sm_35, __half casts, cudaMemPrefetchAsync.
      rm -rf "$CSRC" && cp -r "$SRC" "$CSRC"
      patch -s -d "$CSRC" -p1 < "$ROOT/tools/kokkos-3.4.1-cuda13.patch"
      touch "$CSRC/.patched"
    fi
    build_kokkos "$DEPS/kokkos-cuda" "$CSRC" -DCMAKE_BUILD_TYPE=Release -DKokkos_ENABLE_CUDA=ON \
      -DKokkos_ENABLE_CUDA_LAMBDA=ON -DKokkos_ARCH_AMPERE80=ON \
      -DCMAKE_CXX_COMPILER="$CSRC/bin/nvcc_wrapper"
    KOKKOS="$DEPS/kokkos-cuda"; BUILD="$ROOT/build-cuda"
    EXTRA=(-DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER="$CSRC/bin/nvcc_wrapper") ;;
esac

# --- 3. drumseg ------------------------------------------------------------------
if [ ! -f "$BUILD/CMakeCache.txt" ]; then
  say "configuring drumseg in ${BUILD#$ROOT/}"
  cmake -S "$ROOT" -B "$BUILD" -DKokkos_ROOT="$KOKKOS" "${EXTRA[@]}"
fi
say "building drumseg in ${BUILD#$ROOT/}"
start=$(date +%s)
cmake --build "$BUILD" -j "$JOBS"
say "done: ${BUILD#$ROOT/}/drumseg ($(( $(date +%s) - start )) s)"
