#!/usr/bin/env bash
# One library with the streaming API (etac compile --stream), dense and with
# ILSA (layer=2,prune=0.35), of tiny or of an independently written variant
# (models/variants): tests/e2e/stream_api/stream_api_test.cpp pushes 12 ticks
# of distinct random frames (shaped like one tick of the export's images) and
# checks every step() against the same library's run() on that tick's window
# (float outputs within 1e-6 of their scale, integer ones bitwise), step()
# before push_frame() and after reset(), a refused push, no heap call, and the
# C API; then the runner's --stream-frames mode runs the same ticks. Both are
# compiled with --max-dim text_len=64 (each part takes the dims it has).
# usage: stream_library.sh ETAC_BINARY WORK_DIR [VARIANT]
set -euo pipefail
etac=$1
work=$2
variant=${3:-}
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

name=${variant:-tiny}
which=(--config tiny)
[ -n "$variant" ] && which=(--variant "$variant")
export_model "$name" "${which[@]}"
make_ticks "$name" ticks 12 5

for mode in dense ilsa; do
  flags=(--max-dim text_len=64)
  [ "$mode" = ilsa ] && flags+=(--ilsa layer=2,prune=0.35)
  "$etac" compile "$name/model.onnx" -o "lib-$mode" --name "$name" --stream "${flags[@]}" 2>/dev/null
  grep -q "kRingBytes" "lib-$mode/include/$name.h"
  cmake -S "$here/stream_api" -B "build-$mode" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DETAC_LIB="$work/lib-$mode" -DETAC_NAME="$name" >/dev/null
  ninja -C "build-$mode" >/dev/null
  echo "$name $mode:"
  "build-$mode/stream_api_test" "lib-$mode/weights.bin" ticks "$name/inputs/text_ids.npy" 1e-6
  "build-$mode/$name/${name}_run" --weights "lib-$mode/weights.bin" --stream-frames ticks \
    --input text_ids="$name/inputs/text_ids.npy" --output-dir "ticks-$mode" | tee "runner-$mode.txt"
  grep -q "^ticks: 12$" "runner-$mode.txt"
  [ -f "ticks-$mode/tick_011/trajectory.npy" ]
done
echo "stream_library $name: all ok"
