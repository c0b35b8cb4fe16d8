#!/usr/bin/env bash
# README command 2: set-up, build, and the whole test suite (GoogleTest + JavaScript checks via CTest),
# then 30 s of libFuzzer per fuzz target (scripts/fuzz.sh --quick: its own clang build in build-fuzz/;
# skipped with a message when clang is missing).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
BUILD_DIR="${PDEMESH_BUILD_DIR:-build}"
ctest --test-dir "$BUILD_DIR" --output-on-failure -j 2 --timeout 900
scripts/fuzz.sh --quick
