#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ (clang-14, ASan + UBSan) into
# ${ETAC_FUZZ_BUILD_DIR:-build-fuzz}, generates their seed corpora from the
# test models (fuzz/make_corpus.py) and runs each target for SECONDS
# (default 60). A crash stops that target and leaves crash-* in
# $build/fuzz-out/TARGET/ (gitignored with the build folder); the script then
# exits non-zero. Prints the executions reached per target at the end.
# scripts/test.sh runs it as CI's fuzz smoke (ETAC_FUZZ_SECONDS, default 45).
#   usage: bash scripts/fuzz.sh [seconds-per-target] [target ...]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_FUZZ_BUILD_DIR:-$repo/build-fuzz}
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(onnx_import_fuzzer etair_parse_fuzzer npy_read_fuzzer)
jobs=${ETAC_JOBS:-$(nproc)}
# 0 would mean "forever" to libFuzzer.
case $seconds in
  '' | *[!0-9]* | 0 | 00*) echo "fuzz.sh: seconds-per-target must be a positive integer, got '$seconds'" >&2; exit 2 ;;
esac

bash "$repo/scripts/install-deps.sh"
if [ ! -f "$build/build.ninja" ]; then
  # ccache, where installed, makes a rebuild of the sanitized libraries cheap.
  launcher=()
  if command -v ccache >/dev/null; then
    launcher=(-DCMAKE_C_COMPILER_LAUNCHER=ccache -DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
  fi
  CC=${CC:-clang-14} CXX=${CXX:-clang++-14} cmake -S "$repo" -B "$build" -G Ninja \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DETAC_SANITIZE=address,undefined -DETAC_FUZZ=ON "${launcher[@]}"
fi
ninja -C "$build" -j "$jobs" "${targets[@]}"

out=$build/fuzz-out
/usr/bin/python3 "$repo/fuzz/make_corpus.py" "$out/seeds"
status=0
summary=()
for t in "${targets[@]}"; do
  mkdir -p "$out/$t/corpus"
  echo "== $t: $seconds s"
  # The corpus folder grows across runs; the seeds are read but not written.
  # -rss_limit_mb: the importer may legitimately map large files, but a
  # fuzz input must not make it allocate gigabytes. -artifact_prefix keeps
  # crash-*, leak-*, timeout-* and oom-* files in the target's folder.
  log=$out/$t/last-run.log
  if ! (cd "$out/$t" && ASAN_OPTIONS=detect_leaks=1 "$build/fuzz/$t" \
          -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=20 -print_final_stats=1 \
          -artifact_prefix="$out/$t/" corpus "$out/seeds/$t" >"$log" 2>&1); then
    status=1
  fi
  tail -n 25 "$log"
  artifacts=$(ls "$out/$t" | grep -E '^(crash|leak|timeout|oom)-' || true)
  [ -z "$artifacts" ] || status=1
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
  summary+=("$t: ${execs:-?} executions in $seconds s, corpus $(ls "$out/$t/corpus" | wc -l) files${artifacts:+, FOUND: $(echo $artifacts)}")
done
echo "== fuzz summary"
printf '  %s\n' "${summary[@]}"
[ $status -eq 0 ] || echo "fuzz.sh: FAILED; reproduce with $build/fuzz/TARGET $out/TARGET/crash-..." >&2
exit $status
