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
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

export_model tiny --config tiny
make_ticks tiny ticks 10 3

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
