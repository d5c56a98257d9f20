#!/usr/bin/env bash
# Configures and builds etac into ${ETAC_BUILD_DIR:-build}.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}
# ETAC_WERROR=1 (CI) makes every compiler warning an error.
werror=()
[ "${ETAC_WERROR:-0}" = 1 ] && werror=(-DCMAKE_COMPILE_WARNING_AS_ERROR=ON)
if [ ! -f "$build/build.ninja" ]; then
  cmake -S "$repo" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "${werror[@]}"
fi
ninja -C "$build"
