#!/usr/bin/env bash
# ILSA end to end on the tiny model: for each configuration, the PyTorch ILSA
# reference (models/export.py --ilsa) against `etac run --interpret --ilsa`
# (default pipeline + insert-ilsa): the trajectory within 1e-4 relative and
# the kept-index sets of every ILSA layer identical.
# usage: tiny_ilsa.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"

# text_len|spec[ spec...]
configs=(
  "24|layer=2,prune=0.35"
  "41|layer=2,prune=0.35"
  "24|layer=4,prune=0.6"
  "33|layer=2,prune=0.35 layer=4,prune=0.6"
  "24|layer=3,prune=0.5,strategy=topk-only"
  "24|layer=3,prune=0.5,strategy=random,seed=7"
  "24|layer=3,prune=0.35,strategy=per-view"
  "24|layer=3,prune=0.6,strategy=fastv"
  "24|layer=1,prune=0.6,strategy=fastv"
  "24|layer=2,prune=0.35 layer=3,prune=0.5,strategy=fastv"
  "24|layer=6,prune=0.85,recycle=0.3"
  "24|layer=5,prune=0"
)
n=0
for c in "${configs[@]}"; do
  text_len=${c%%|*}
  specs=(${c#*|})
  n=$((n + 1))
  dir=$work/ilsa-$n
  rm -rf "$dir"
  export_args=() run_args=() kept=()
  for s in "${specs[@]}"; do
    export_args+=(--ilsa "$s")
    run_args+=(--ilsa "$s")
    layer=${s#layer=}; layer=${layer%%,*}
    kept+=("ilsa_kept_layer$layer")
  done
  export_model "$dir" --config tiny --text-len "$text_len" "${export_args[@]}"
  "$etac" run "$dir/model.onnx" --interpret --input images="$dir/inputs/images.npy" \
    --input text_ids="$dir/inputs/text_ids.npy" --output-dir "$dir/etac" "${run_args[@]}" >/dev/null
  echo "tiny, text_len=$text_len, ${specs[*]}:"
  "$py" "$here/compare_npy.py" "$dir/reference" "$dir/etac" --tol 1e-4 --every-output --only trajectory "${kept[@]}"
done

# One optimised graph, two text lengths: the shrunk length is symbolic, so the
# same IR (no re-import, no re-optimisation) serves both.
"$etac" opt "$work/ilsa-1/model.onnx" --ilsa layer=2,prune=0.35 --ilsa-kept-outputs -o "$work/ilsa-once.etair" 2>/dev/null
for n in 1 2; do
  dir=$work/ilsa-$n
  "$etac" run "$work/ilsa-once.etair" --interpret --input images="$dir/inputs/images.npy" \
    --input text_ids="$dir/inputs/text_ids.npy" --output-dir "$dir/etac-once" >/dev/null
  echo "tiny, one graph for all text lengths, $(basename "$dir") (layer=2,prune=0.35):"
  "$py" "$here/compare_npy.py" "$dir/reference" "$dir/etac-once" --tol 1e-4 --every-output --only trajectory ilsa_kept_layer2
done
