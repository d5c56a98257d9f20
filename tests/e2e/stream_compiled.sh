#!/usr/bin/env bash
# The streaming form compiled (etac compile --stream-part frame|rest), tiny,
# dense and with ILSA (layer=2,prune=0.35): the per-frame library encodes each
# of 10 ticks of distinct random frames, tests/e2e/stream_drive.py keeps the
# ring of F encodings and runs the rest's library on the window; every output
# of every step is within 1e-6 of the full library's run() on the same window
# of images (ILSA kept indices identical).
# usage: stream_compiled.sh ETAC_BINARY WORK_DIR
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
rng = np.random.default_rng(3)
for t in range(10):
    np.save(f"ticks/tick_{t:03d}.npy", rng.standard_normal((1, 1, 6, 3, 32, 32)).astype(np.float32))
PY

lib() {  # lib NAME ARGS...: compile tiny into NAME and build it
  local name=$1
  shift
  "$etac" compile tiny/model.onnx -o "$name" --name "$name" "$@" 2>/dev/null
  cmake -S "$name" -B "$name-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  ninja -C "$name-build" >/dev/null
}
lib frame --stream-part frame
for mode in dense ilsa; do
  flags=()
  [ "$mode" = ilsa ] && flags=(--ilsa layer=2,prune=0.35 --ilsa-kept-outputs)
  lib "rest_$mode" --stream-part rest "${flags[@]}"
  lib "full_$mode" "${flags[@]}"
  echo "tiny $mode, compiled parts:"
  "$py" "$here/stream_drive.py" --frame-run frame-build/frame_run --rest-run "rest_$mode-build/rest_${mode}_run" \
    --full-run "full_$mode-build/full_${mode}_run" --ticks ticks --input text_ids=tiny/inputs/text_ids.npy \
    --work "drive-$mode"
done
echo "stream_compiled: all ok"
