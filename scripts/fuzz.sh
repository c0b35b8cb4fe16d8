#!/usr/bin/env bash
# libFuzzer runs of tests/fuzz (docs/decisions/fuzzing.md). Builds the fuzz targets with clang,
# ASan and UBSan in a build folder of their own (build-fuzz/; the gcc build is not touched).
#   scripts/fuzz.sh --quick           every target for 30 s, two at a time (the test command's stage)
#   scripts/fuzz.sh TARGET SECONDS    one target for a long run, e.g. scripts/fuzz.sh glb 600; its
#                                     corpus is kept in build-fuzz/corpus/TARGET and grows run to run
#   scripts/fuzz.sh --build           build only
#   scripts/fuzz.sh --list            the target names
# Any crash, leak, UB report, timeout (> 10 s for one input) or OOM (> 1 GiB RSS, or one allocation
# over 1 GiB) fails the run; the input is left in build-fuzz/artifacts/TARGET/ and the report
# printed. Seeds: tests/fuzz/seeds, tests/fuzz/regressions (inputs that once failed), tests/data and
# PDEMESH_SHARED_DATA (default ../shared/data; skipped when absent). Exit 0 with SKIP when clang or
# its libFuzzer runtime is missing (scripts/setup.sh installs both).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BUILD_DIR="${PDEMESH_FUZZ_BUILD_DIR:-build-fuzz}"
SHARED="${PDEMESH_SHARED_DATA:-$ROOT/../shared/data}"
JOBS="${PDEMESH_FUZZ_JOBS:-2}"
QUICK_SECONDS="${PDEMESH_FUZZ_QUICK_SECONDS:-30}"
CXX_FUZZ="${PDEMESH_FUZZ_CXX:-clang++}"

TARGETS=(gltf glb gltf_draco drc obj ply off stl image job_options pipeline)

usage() { sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }

# Inputs are cut to this many bytes: room for every small seed, while keeping one execution short.
max_len() {
  case "$1" in
    glb) echo 131072 ;;
    stl | pipeline) echo 16384 ;;
    job_options) echo 2048 ;;
    *) echo 65536 ;;
  esac
}
dict() {
  case "$1" in
    gltf | glb) echo tests/fuzz/gltf.dict ;;
    obj | pipeline) echo tests/fuzz/obj.dict ;;
    ply) echo tests/fuzz/ply.dict ;;
    job_options) echo tests/fuzz/job_options.dict ;;
    *) echo "" ;;
  esac
}

# Seed files for a target: committed seeds and regressions come in as corpus folders; these are
# the test and shared files, found by pattern (up to 4 MiB each: longer ones only add their head).
seed_files() {
  local t=$1 td=tests/data
  {
    case "$t" in
      gltf) find "$SHARED/gltf" -name '*.gltf' ;;
      glb) find "$td" -name '*.glb'; find "$SHARED" -name '*.glb' -size -160k ;;
      gltf_draco | drc) find "$SHARED/drc" -name '*.drc' ;;
      obj) find "$SHARED/original" "$SHARED/dirty" -name '*.obj' ;;
      ply) find "$SHARED/original" -name '*.ply' ;;
      off) find "$SHARED/original" -name '*.off' ;;
      image) find "$SHARED" \( -name '*.png' -o -name '*.jpg' -o -name '*.jpeg' \) ;;
      pipeline) find "$SHARED/original" "$SHARED/dirty" -name '*.obj' -size -16k ;;
    esac
  } 2>/dev/null | while read -r f; do [ -f "$f" ] && [ "$(stat -c %s "$f")" -le 4194304 ] && echo "$f"; done
}

have_clang() {
  command -v "$CXX_FUZZ" >/dev/null || { echo "SKIP fuzz: $CXX_FUZZ is not installed (scripts/setup.sh installs clang)"; return 1; }
  local probe
  probe=$(mktemp -d)
  echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' >"$probe/p.cpp"
  if ! "$CXX_FUZZ" -fsanitize=fuzzer,address,undefined "$probe/p.cpp" -o "$probe/p" 2>/dev/null; then
    rm -rf "$probe"
    echo "SKIP fuzz: $CXX_FUZZ cannot link -fsanitize=fuzzer (libclang-rt-14-dev missing?)"
    return 1
  fi
  rm -rf "$probe"
}

build() {
  local launcher=()
  command -v ccache >/dev/null && launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
  # -O2 with debug info and without NDEBUG: fast enough to run many inputs, and asserts stay on.
  cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_CXX_COMPILER="$CXX_FUZZ" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g" -DPDEMESH_FUZZ=ON -DPDEMESH_BUILD_TESTS=OFF \
    -DPDEMESH_WERROR=ON "${launcher[@]}" >/dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS" --target fuzz
}

# run_target TARGET SECONDS CORPUS_DIR [SEED]: one libFuzzer run; prints one summary line; 0 = no
# finding. A fixed SEED makes the run replay the same mutations (the test command's quick runs: a
# failure there is reproducible, and the stage does not turn red at random on a known, unguardable
# library bug; see docs/decisions/fuzzing.md).
run_target() {
  local t=$1 secs=$2 corpus=$3 seed=${4:-}
  local bin="$BUILD_DIR/tests/fuzz/fuzz_$t" log="$BUILD_DIR/logs/$t.log"
  local seeds="$BUILD_DIR/seeds/$t" artifacts="$BUILD_DIR/artifacts/$t/"
  rm -rf "$seeds"
  mkdir -p "$corpus" "$seeds" "$artifacts" "$BUILD_DIR/logs"
  [ -x "$bin" ] || { echo "FAIL fuzz_$t: $bin was not built"; return 1; }
  local n=0 f
  while read -r f; do n=$((n + 1)); ln -s "$(readlink -f "$f")" "$seeds/$n-$(basename "$f")"; done < <(seed_files "$t")
  local dirs=("$corpus" "$seeds")
  [ -d "tests/fuzz/seeds/$t" ] && dirs+=("tests/fuzz/seeds/$t")
  [ -d "tests/fuzz/regressions/$t" ] && dirs+=("tests/fuzz/regressions/$t")
  # The Draco readers get more room for the whole process, not for any one allocation: libdraco
  # 1.5.5's deprecated tex-coord prediction allocates up to 512 MiB for a few hundred bytes (the
  # known issue in docs/decisions/fuzzing.md, unguardable from outside), and on top of libFuzzer's
  # ~450 MB (corpus, ASan shadow and quarantine) that alone crossed 1 GiB on a fast run. Any single
  # allocation over 1 GiB still fails (-malloc_limit_mb). The same scheme's worst case is one 2^32
  # loop (7 s alone, more on a loaded machine), so they get 30 s per input instead of 10.
  local rss_limit=1024 timeout=10
  case $t in drc | gltf_draco) rss_limit=2048 timeout=30 ;; esac
  local args=(-max_total_time="$secs" -timeout="$timeout" -rss_limit_mb="$rss_limit" -malloc_limit_mb=1024
              -max_len="$(max_len "$t")" -print_final_stats=1 -artifact_prefix="$artifacts")
  local d
  d=$(dict "$t")
  [ -n "$d" ] && args+=(-dict="$d")
  [ -n "$seed" ] && args+=(-seed="$seed")
  local rc=0
  ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:allocator_may_return_null=0}" \
    UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}" \
    "$bin" "${args[@]}" "${dirs[@]}" >"$log" 2>&1 || rc=$?
  local execs rate rss units
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  rss=$(sed -n 's/^stat::peak_rss_mb: *//p' "$log" | tail -1)
  units=$(find "$corpus" -type f | wc -l)
  if [ $rc -ne 0 ]; then
    echo "FAIL fuzz_$t (exit $rc) after ${execs:-?} executions; report and input below ($log)"
    grep -E "^(==[0-9]+==ERROR|SUMMARY|.*runtime error|.*fuzz invariant|artifact_prefix|Test unit written|ALARM|.*out-of-memory)" "$log" | head -20
    grep -A40 -m1 -E "==ERROR|runtime error|fuzz invariant|ALARM|out-of-memory" "$log" | head -60
    return 1
  fi
  printf 'PASS fuzz_%-12s %4ss  %10s execs  %7s exec/s  peak RSS %5s MB  corpus %s\n' "$t" "$secs" \
    "${execs:-?}" "${rate:-?}" "${rss:-?}" "$units"
}

case "${1:-}" in
  --list) printf '%s\n' "${TARGETS[@]}"; exit 0 ;;
  --build) have_clang || exit 0; build; exit 0 ;;
  --quick)
    have_clang || exit 0
    build
    [ -d "$SHARED" ] || echo "fuzz: no shared data at $SHARED; seeds from tests/ only"
    echo "fuzz: ${#TARGETS[@]} targets, ${QUICK_SECONDS} s each, $JOBS at a time"
    rm -rf "$BUILD_DIR/corpus-quick" "$BUILD_DIR/artifacts"
    rm -f "$BUILD_DIR"/logs/*.rc
    for t in "${TARGETS[@]}"; do
      while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n || true; done
      (
        rc=0
        run_target "$t" "$QUICK_SECONDS" "$BUILD_DIR/corpus-quick/$t" "${PDEMESH_FUZZ_SEED:-1}" || rc=$?
        echo $rc >"$BUILD_DIR/logs/$t.rc"
      ) &
    done
    wait
    failed=0
    for t in "${TARGETS[@]}"; do [ "$(cat "$BUILD_DIR/logs/$t.rc" 2>/dev/null)" = 0 ] || failed=1; done
    [ $failed = 0 ] && echo "PASS fuzz: no crash, leak, UB, timeout or OOM in ${#TARGETS[@]} targets" ||
      echo "FAIL fuzz: see the reports above"
    exit $failed
    ;;
  "" | -h | --help) usage ;;
  *)
    t=$1
    secs=${2:-600}
    [[ " ${TARGETS[*]} " == *" $t "* ]] || { echo "fuzz: unknown target '$t' (scripts/fuzz.sh --list)"; exit 2; }
    have_clang || exit 0
    # PDEMESH_FUZZ_SKIP_BUILD=1: two long runs at once share one build (two builds would collide).
    [ -n "${PDEMESH_FUZZ_SKIP_BUILD:-}" ] || build
    run_target "$t" "$secs" "$BUILD_DIR/corpus/$t"
    ;;
esac
