#!/usr/bin/env bash
# The streaming form of a model (etac/passes/FrameSeparable.h: the per-frame
# prefix into a ring of F slots, the rest on the window) run with the
# reference evaluator over 12 ticks of distinct random frames: each step
# equals run() of the same graph on the same window (etac run --stream-check,
# 1e-6; measured bitwise) and PyTorch on a window built independently from
# the tick files (tests/e2e/stream_reference.py, 1e-4). tiny dense and with
# ILSA (layer=2,prune=0.35), and the hf_llama variant (frames flattened with
# the cameras, a class token concatenated per image).
# usage: stream_interpret.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
py=/usr/bin/python3
rm -rf "$work"
mkdir -p "$work"
cd "$work"

ticks() {  # ticks EXPORT DIR N SEED: N distinct random frames shaped like one tick of EXPORT
  "$py" - "$1" "$2" "$3" "$4" <<'PY'
import os, sys
import numpy as np
exp, out, n, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
shape = np.load(os.path.join(exp, "inputs", "images.npy")).shape
os.makedirs(out)
rng = np.random.default_rng(seed)
for t in range(n):
    np.save(os.path.join(out, f"tick_{t:03d}.npy"), rng.standard_normal((1, 1) + shape[2:]).astype(np.float32))
PY
}

"$py" "$repo/models/export.py" --config tiny -o tiny >/dev/null
"$py" "$repo/models/export.py" --variant hf_llama -o hf_llama >/dev/null
ticks tiny ticks-tiny 12 1
ticks hf_llama ticks-hf 12 2

echo "tiny, dense:"
"$etac" run tiny/model.onnx --interpret --stream-frames ticks-tiny --stream-check \
  --input text_ids=tiny/inputs/text_ids.npy --output-dir got-dense | tail -n 1
"$py" "$here/stream_reference.py" --config tiny --text-ids tiny/inputs/text_ids.npy --ticks ticks-tiny --got got-dense

echo "tiny, ILSA layer=2,prune=0.35:"
"$etac" run tiny/model.onnx --interpret --ilsa layer=2,prune=0.35 --stream-frames ticks-tiny --stream-check \
  --input text_ids=tiny/inputs/text_ids.npy --output-dir got-ilsa | tail -n 1
"$py" "$here/stream_reference.py" --config tiny --text-ids tiny/inputs/text_ids.npy --ticks ticks-tiny --got got-ilsa \
  --ilsa layer=2,prune=0.35

echo "hf_llama, dense:"
"$etac" run hf_llama/model.onnx --interpret --stream-frames ticks-hf --stream-check \
  --input text_ids=hf_llama/inputs/text_ids.npy --output-dir got-hf | tail -n 1
"$py" "$here/stream_reference.py" --variant hf_llama --text-ids hf_llama/inputs/text_ids.npy --ticks ticks-hf --got got-hf
echo "stream_interpret: all ok"
