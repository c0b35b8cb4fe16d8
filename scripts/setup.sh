#!/usr/bin/env bash
# Installs everything pdemesh needs to build, run and test on Debian 12: Debian packages and the
# npm packages of web/ (three.js for the viewer; validators and the browser driver for the tests).
# Idempotent and fast when everything is present: it asks apt and npm only for what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(
  build-essential cmake ninja-build pkg-config
  libcpp-httplib-dev nlohmann-json3-dev libtinygltf-dev libdraco-dev libopenmesh-dev
  libeigen3-dev libgtest-dev libgmock-dev
  libcgal-dev            # exact-geodesic reference in tests and benchmarks only
  clang-format           # the code format (.clang-format), checked by the test suite (format_check)
  clang libclang-rt-14-dev  # libFuzzer with ASan and UBSan for the fuzz targets (scripts/fuzz.sh)
  libspng-dev libturbojpeg0-dev  # PNG and JPEG textures, decoded from memory with header-checked limits
  libhiredis-dev         # the server's cluster mode (--redis): job state, queue and events in Redis
  redis-server           # the cluster tests start their own (tests/server_redis_test.cpp); skipped without
  nodejs npm chromium     # npm checkers (gltf-validator, draco3d) and the viewer's browser test
)

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
# Node and npm may come from outside Debian on some machines: accept any working node + npm.
if command -v node >/dev/null && command -v npm >/dev/null; then
  filtered=()
  for p in "${missing[@]}"; do [[ "$p" == nodejs || "$p" == npm ]] || filtered+=("$p"); done
  missing=("${filtered[@]+"${filtered[@]}"}")
fi
if ((${#missing[@]})); then
  echo "setup: installing Debian packages: ${missing[*]}" >&2
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# npm packages live in web/node_modules (the server serves three.js from there).
if [ ! -f web/node_modules/.pdemesh-installed ] || [ web/package.json -nt web/node_modules/.pdemesh-installed ]; then
  echo "setup: installing npm packages into web/node_modules" >&2
  (cd web && npm install --no-audit --no-fund --loglevel=error >/dev/null)
  touch web/node_modules/.pdemesh-installed
fi
