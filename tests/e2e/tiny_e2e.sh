#!/usr/bin/env bash
# End to end on the tiny model: export with PyTorch at two text lengths,
# import and evaluate with `etac run --interpret`, compare every output with
# PyTorch's (max relative error <= 1e-4); the same for the graph optimised by
# the default pipeline (`etac opt`), so fused ops are checked against PyTorch.
# usage: tiny_e2e.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"

for text_len in 24 41; do
  dir=$work/tiny-t$text_len
  rm -rf "$dir"
  export_model "$dir" --config tiny --text-len "$text_len"
  inputs=()
  for f in "$dir"/inputs/*.npy; do
    inputs+=(--input "$(basename "$f" .npy)=$f")
  done
  "$etac" run "$dir/model.onnx" --interpret "${inputs[@]}" --output-dir "$dir/etac" >/dev/null
  echo "tiny, text_len=$text_len:"
  "$py" "$here/compare_npy.py" "$dir/reference" "$dir/etac" --tol 1e-4 --every-output --only trajectory
  "$etac" opt "$dir/model.onnx" -o "$dir/opt.etair" 2>/dev/null
  "$etac" run "$dir/opt.etair" --interpret "${inputs[@]}" --output-dir "$dir/etac-opt" >/dev/null
  echo "tiny optimised, text_len=$text_len:"
  "$py" "$here/compare_npy.py" "$dir/reference" "$dir/etac-opt" --tol 1e-4 --every-output --only trajectory
done
