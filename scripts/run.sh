#!/usr/bin/env bash
# README command 1: set-up, build, then the product as a user meets it, on the bundled sample:
# the server on its embedded defaults (loopback, local data dir), the sample sent through the CLI
# client, the levels downloaded, and the viewer's URL printed. On a terminal the server keeps
# serving until Ctrl-C; otherwise (CI, pipes) it is stopped at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
BUILD_DIR="${PDEMESH_BUILD_DIR:-build}"
SAMPLE="tests/data/torus.glb"
OUT="out/torus"

echo "== pdemesh info $SAMPLE"
"$BUILD_DIR/pdemesh" info "$SAMPLE"

if [ ! -x "$BUILD_DIR/pdemesh-server" ]; then
  echo "== pdemesh remesh $SAMPLE -o $OUT (local run)"
  "$BUILD_DIR/pdemesh" remesh "$SAMPLE" -o "$OUT" --levels 4
  exit 0
fi

LOG="out/server.log"
mkdir -p out
# The server on its embedded defaults (127.0.0.1:8080, ./pdemesh-data, the viewer from web/);
# only when 8080 is taken does it fall back to a free port.
LISTEN_ARGS=()
if (exec 3<>/dev/tcp/127.0.0.1/8080) 2>/dev/null; then
  echo "== port 8080 is in use: starting on a free port instead"
  LISTEN_ARGS=(--listen 127.0.0.1:0)
fi
"$BUILD_DIR/pdemesh-server" "${LISTEN_ARGS[@]+"${LISTEN_ARGS[@]}"}" 2>"$LOG" &
SERVER_PID=$!
trap 'kill "$SERVER_PID" 2>/dev/null || true' EXIT
URL=""
for _ in $(seq 1 100); do
  URL=$(grep -o 'listening on http://[0-9.:]*' "$LOG" | head -1 | sed 's/listening on //') || true
  [ -n "$URL" ] && break
  kill -0 "$SERVER_PID" 2>/dev/null || { cat "$LOG" >&2; exit 1; }
  sleep 0.1
done
[ -n "$URL" ] || { echo "server did not start" >&2; cat "$LOG" >&2; exit 1; }
echo "== pdemesh-server running at $URL (jobs in ./pdemesh-data, log in $LOG)"

echo "== pdemesh submit $SAMPLE --wait -o $OUT"
JOB_JSON=$("$BUILD_DIR/pdemesh" submit "$SAMPLE" --server "$URL" --levels 4 --wait -o "$OUT" --json)
JOB_ID=$(printf '%s' "$JOB_JSON" | sed -n 's/.*"id": *"\([0-9a-f]*\)".*/\1/p' | head -1)
echo "== downloaded levels:"
ls -l "$OUT"
echo
echo "Viewer: $URL/viewer/?job=$JOB_ID"
if [ -t 0 ] && [ -t 1 ]; then
  echo "(serving; press Ctrl-C to stop)"
  wait "$SERVER_PID"
fi
