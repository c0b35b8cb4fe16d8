#!/usr/bin/env bash
# Configures and builds pdemesh into build/ (Release with debug info, warnings as errors).
# Extra CMake arguments pass through, e.g. scripts/build.sh -DPDEMESH_SANITIZE=ON.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR="${PDEMESH_BUILD_DIR:-build}"
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPDEMESH_WERROR=ON "$@" >/dev/null
cmake --build "$BUILD_DIR" -j "$(nproc)"
