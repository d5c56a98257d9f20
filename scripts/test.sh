#!/usr/bin/env bash
# Installs what is missing, builds etac and runs the whole test suite (unit
# tests, lit/FileCheck tests, ONNX conformance, end-to-end tiny model).
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}

bash "$repo/scripts/install-deps.sh"
bash "$repo/scripts/build.sh"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)"
