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
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

export_model tiny --config tiny
export_model hf_llama --variant hf_llama
make_ticks tiny ticks-tiny 12 1
make_ticks hf_llama ticks-hf 12 2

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
