#!/usr/bin/env bash
# Builds the whole project with AddressSanitizer + UndefinedBehaviorSanitizer
# into ${ETAC_BUILD_DIR:-build-asan} and runs the full test suite (unit, lit,
# conformance, end to end, and the generated libraries the end-to-end tests
# build) in it. Any sanitizer report aborts the process, so
# the test that triggered it fails. Slow (the build most of all); not in CI.
#   ETAC_JOBS=N      parallel compile jobs (default: all cores)
#   CXX=clang++-14   compiler (default clang++-14; g++ works too)
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build-asan}
jobs=${ETAC_JOBS:-$(nproc)}

bash "$repo/scripts/install-deps.sh"
if [ ! -f "$build/build.ninja" ]; then
  # -O1: sanitized code at -O2 compiles slowly and gains little; line tables
  # are enough for symbolized reports.
  CC=${CC:-clang-14} CXX=${CXX:-clang++-14} cmake -S "$repo" -B "$build" -G Ninja \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -gline-tables-only -DNDEBUG" \
    -DETAC_SANITIZE=address,undefined
fi
ninja -C "$build" -j "$jobs"

# The libraries the end-to-end tests generate and build (`cmake -S OUT`,
# contract_test) are sanitized too: CMake takes a new build's initial
# compiler and flags from these.
export CC=${CC:-clang-14} CXX=${CXX:-clang++-14}
export CXXFLAGS="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer"
export LDFLAGS="-fsanitize=address,undefined"
# The suite's Python scripts run etac as a subprocess; these reach it through
# the environment. Leaks are reported too (LeakSanitizer, part of ASan).
# Halide's own reference cycles are not leaks of ours (tests/lsan.supp).
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$repo/tests/lsan.supp:print_suppressions=0}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
ctest --test-dir "$build" --output-on-failure -j "$jobs"
