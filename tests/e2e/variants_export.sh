#!/usr/bin/env bash
# One independently written ETA-VLA variant (models/variants/NAME.py) end to end:
# export at two text lengths, dense and with the two ILSA settings of issue 12
# (layer=2,prune=0.35,recycle=0.1 and layer=1,prune=0.6), then import and
# evaluate the dense exports with `etac run --interpret`, as imported and after
# `etac opt` (default pipeline), and compare every output with PyTorch's (max
# relative error <= 1e-4). The exports carry no
# etac.* metadata: etac sees them as a third-party model.
# usage: variants_export.sh VARIANT ETAC_BINARY WORK_DIR
set -euo pipefail
variant=$1
etac=$2
work=$3/$variant
source "$(dirname "$0")/lib.sh"

export_variant() {  # DIR TEXT_LEN [--ilsa SPEC]
  local dir=$1 text_len=$2
  shift 2
  rm -rf "$dir"
  export_model "$dir" --variant "$variant" --text-len "$text_len" "$@"
}

mkdir -p "$work"
for text_len in 24 41; do
  export_variant "$work/ilsa-a-t$text_len" "$text_len" --ilsa layer=2,prune=0.35,recycle=0.1
  export_variant "$work/ilsa-b-t$text_len" "$text_len" --ilsa layer=1,prune=0.6
  for f in "$work/ilsa-a-t$text_len/reference/ilsa_kept_layer2.npy" \
           "$work/ilsa-b-t$text_len/reference/ilsa_kept_layer1.npy"; do
    [ -s "$f" ] || { echo "missing ILSA reference $f"; exit 1; }
  done
  dir=$work/dense-t$text_len
  export_variant "$dir" "$text_len"
  "$etac" run "$dir/model.onnx" --interpret --input images="$dir/inputs/images.npy" \
    --input text_ids="$dir/inputs/text_ids.npy" --output-dir "$dir/etac" >/dev/null
  echo "$variant, text_len=$text_len, etac run --interpret:"
  "$py" "$here/compare_npy.py" "$dir/reference" "$dir/etac" --tol 1e-4 --every-output
  # the default pipeline's rewrites must not change the numbers either
  "$etac" opt "$dir/model.onnx" -o "$dir/opt.etair" 2>"$dir/opt.log" || { cat "$dir/opt.log"; exit 1; }
  "$etac" run "$dir/opt.etair" --interpret --input images="$dir/inputs/images.npy" \
    --input text_ids="$dir/inputs/text_ids.npy" --output-dir "$dir/etac-opt" >/dev/null
  echo "$variant, text_len=$text_len, etac opt + run --interpret:"
  "$py" "$here/compare_npy.py" "$dir/reference" "$dir/etac-opt" --tol 1e-4 --every-output
done
