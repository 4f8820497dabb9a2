#!/usr/bin/env bash
# Build BLASFEO + HPIPM (shared libraries) for the optional `hpipm` backend of qpmpc.
#
# Usage: scripts/build_hpipm.sh [SRC_DIR]
#   SRC_DIR   a folder holding blasfeo-*.tar.gz and hpipm-*.tar.gz (default ../shared/vendor);
#             when it has no archives, the upstream git repositories are cloned instead.
# Environment:
#   HPIPM_PREFIX          install prefix (default .venv) -> $PREFIX/lib/libhpipm.so, libblasfeo.so
#   BLASFEO_TARGET        BLASFEO kernel target (default X64_INTEL_HASWELL: AVX2 + FMA)
#   HPIPM_TARGET          HPIPM target (default AVX)
#   HPIPM_FORCE=1         rebuild even when the libraries are already installed
#   JOBS                  parallel build jobs (default 2)
#
# Idempotent: exits at once when $PREFIX/lib/libhpipm.so and libblasfeo.so exist.
# The qpmpc package never needs these libraries; the `hpipm` backend is registered only when they load.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
SRC_DIR=${1:-../shared/vendor}
PREFIX=${HPIPM_PREFIX:-.venv}
mkdir -p "$PREFIX"
PREFIX=$(cd "$PREFIX" && pwd)
BLASFEO_TARGET=${BLASFEO_TARGET:-X64_INTEL_HASWELL}
HPIPM_TARGET=${HPIPM_TARGET:-AVX}
JOBS=${JOBS:-2}

if [ -z "${HPIPM_FORCE:-}" ] && [ -f "$PREFIX/lib/libhpipm.so" ] && [ -f "$PREFIX/lib/libblasfeo.so" ]; then
    echo "build_hpipm: already built in $PREFIX/lib (set HPIPM_FORCE=1 to rebuild)"
    exit 0
fi
for tool in cc cmake make; do
    command -v "$tool" >/dev/null || { echo "build_hpipm: '$tool' not found" >&2; exit 2; }
done

WORK=$(mktemp -d "${TMPDIR:-/tmp}/build_hpipm.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

fetch() {  # fetch NAME URL: unpack $SRC_DIR/NAME-*.tar.gz into $WORK/NAME, else git clone URL
    local name=$1 url=$2 archive
    archive=$(ls "$SRC_DIR"/"$name"-*.tar.gz 2>/dev/null | head -n 1 || true)
    if [ -n "$archive" ]; then
        echo "build_hpipm: $name from $archive"
        mkdir -p "$WORK/$name"
        tar xzf "$archive" -C "$WORK/$name"
        # archives with a single top folder: step into it
        local entries
        entries=$(ls -A "$WORK/$name")
        if [ "$(echo "$entries" | wc -l)" = 1 ] && [ -d "$WORK/$name/$entries" ] && \
           [ ! -f "$WORK/$name/CMakeLists.txt" ]; then
            mv "$WORK/$name/$entries" "$WORK/$name.src" && rmdir "$WORK/$name" && mv "$WORK/$name.src" "$WORK/$name"
        fi
    elif command -v git >/dev/null && git clone --quiet --depth 1 "$url" "$WORK/$name"; then
        echo "build_hpipm: $name from $url"
    else
        echo "build_hpipm: no $name sources (no $SRC_DIR/$name-*.tar.gz and $url not reachable)" >&2
        exit 3
    fi
}

fetch blasfeo https://github.com/giaf/blasfeo.git
fetch hpipm https://github.com/giaf/hpipm.git

# BLASFEO: with its BLAS API on, the shared library misses a symbol (kernel_sgemv_n_4_vs_libc).
cmake -S "$WORK/blasfeo" -B "$WORK/blasfeo/build" -DTARGET="$BLASFEO_TARGET" -DBUILD_SHARED_LIBS=ON \
      -DBLAS_API=OFF -DBLASFEO_EXAMPLES=OFF -DCMAKE_BUILD_TYPE=Release -DCMAKE_INSTALL_PREFIX="$PREFIX" >/dev/null
cmake --build "$WORK/blasfeo/build" -j"$JOBS" >/dev/null
cmake --install "$WORK/blasfeo/build" >/dev/null

cmake -S "$WORK/hpipm" -B "$WORK/hpipm/build" -DTARGET="$HPIPM_TARGET" -DBUILD_SHARED_LIBS=ON \
      -DHPIPM_TESTING=OFF -DBLASFEO_PATH="$PREFIX" -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_INSTALL_PREFIX="$PREFIX" >/dev/null
cmake --build "$WORK/hpipm/build" -j"$JOBS" >/dev/null
cmake --install "$WORK/hpipm/build" >/dev/null

for lib in libblasfeo.so libhpipm.so; do
    [ -f "$PREFIX/lib/$lib" ] || { echo "build_hpipm: $PREFIX/lib/$lib missing after the build" >&2; exit 4; }
done
echo "build_hpipm: built $PREFIX/lib/libblasfeo.so and $PREFIX/lib/libhpipm.so"
cd "$ROOT"
