#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ (clang-14, ASan + UBSan) into
# ${ETAC_FUZZ_BUILD_DIR:-build-fuzz}, generates their seed corpora from the
# test models (fuzz/make_corpus.py) and runs each target for SECONDS
# (default 60). A crash stops that target and leaves crash-* in
# $build/fuzz-out/TARGET/; the script then exits non-zero.
#   usage: bash scripts/fuzz.sh [seconds-per-target] [target ...]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_FUZZ_BUILD_DIR:-$repo/build-fuzz}
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(onnx_import_fuzzer etair_parse_fuzzer npy_read_fuzzer)
jobs=${ETAC_JOBS:-$(nproc)}

bash "$repo/scripts/install-deps.sh"
if [ ! -f "$build/build.ninja" ]; then
  CC=${CC:-clang-14} CXX=${CXX:-clang++-14} cmake -S "$repo" -B "$build" -G Ninja \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DETAC_SANITIZE=address,undefined -DETAC_FUZZ=ON
fi
ninja -C "$build" -j "$jobs" "${targets[@]}"

out=$build/fuzz-out
/usr/bin/python3 "$repo/fuzz/make_corpus.py" "$out/seeds"
status=0
for t in "${targets[@]}"; do
  mkdir -p "$out/$t/corpus"
  echo "== $t: $seconds s"
  # The corpus folder grows across runs; the seeds are read but not written.
  # -rss_limit_mb: the importer may legitimately map large files, but a
  # fuzz input must not make it allocate gigabytes.
  if ! (cd "$out/$t" && ASAN_OPTIONS=detect_leaks=1 "$build/fuzz/$t" \
          -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=20 -print_final_stats=1 \
          corpus "$out/seeds/$t" 2>&1 | tail -n 25); then
    status=1
  fi
  [ -z "$(ls "$out/$t" | grep -E '^(crash|leak|timeout|oom)-' || true)" ] || status=1
done
exit $status
