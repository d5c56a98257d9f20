#!/usr/bin/env bash
# One library with the streaming API (etac compile --stream), tiny, dense and
# with ILSA (layer=2,prune=0.35): tests/e2e/stream_api/stream_api_test.cpp
# pushes 12 ticks of distinct random frames and checks every step() against
# the same library's run() on that tick's window (float outputs within 1e-6
# of their scale, integer ones bitwise), step() before push_frame() and after
# reset(), a refused push, no heap call, and the C API; then the runner's
# --stream-frames mode runs the same ticks.
# usage: stream_library.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
py=/usr/bin/python3
rm -rf "$work"
mkdir -p "$work"
cd "$work"

"$py" "$repo/models/export.py" --config tiny -o tiny >/dev/null
"$py" - <<'PY'
import os
import numpy as np
os.makedirs("ticks")
rng = np.random.default_rng(5)
for t in range(12):
    np.save(f"ticks/tick_{t:03d}.npy", rng.standard_normal((1, 1, 6, 3, 32, 32)).astype(np.float32))
PY

for mode in dense ilsa; do
  flags=()
  [ "$mode" = ilsa ] && flags=(--ilsa layer=2,prune=0.35)
  "$etac" compile tiny/model.onnx -o "lib-$mode" --name tiny --stream "${flags[@]}" 2>/dev/null
  grep -q "kRingBytes" "lib-$mode/include/tiny.h"
  cmake -S "$here/stream_api" -B "build-$mode" -G Ninja -DCMAKE_BUILD_TYPE=Release -DETAC_LIB="$work/lib-$mode" >/dev/null
  ninja -C "build-$mode" >/dev/null
  echo "tiny $mode:"
  "build-$mode/stream_api_test" "lib-$mode/weights.bin" ticks tiny/inputs/text_ids.npy 1e-6
  "build-$mode/tiny/tiny_run" --weights "lib-$mode/weights.bin" --stream-frames ticks \
    --input text_ids=tiny/inputs/text_ids.npy --output-dir "ticks-$mode" | tee "runner-$mode.txt"
  grep -q "^ticks: 12$" "runner-$mode.txt"
  [ -f "ticks-$mode/tick_011/trajectory.npy" ]
done
echo "stream_library: all ok"
