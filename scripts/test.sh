#!/usr/bin/env bash
# Installs what is missing, builds etac and runs the whole test suite (unit
# tests, lit/FileCheck tests, ONNX conformance, end-to-end tiny model), then a
# fuzz smoke run: each libFuzzer target for ETAC_FUZZ_SECONDS (default 45;
# 0 skips it) from the corpora seeded with the test models; any crash fails.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}
fuzz_seconds=${ETAC_FUZZ_SECONDS:-45}

bash "$repo/scripts/install-deps.sh"
bash "$repo/scripts/build.sh"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)"
if [ "$fuzz_seconds" != 0 ]; then
  bash "$repo/scripts/fuzz.sh" "$fuzz_seconds"
fi
