#!/usr/bin/env bash
# Configures and builds etac into ${ETAC_BUILD_DIR:-build}.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}
if [ ! -f "$build/build.ninja" ]; then
  cmake -S "$repo" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
fi
ninja -C "$build"
