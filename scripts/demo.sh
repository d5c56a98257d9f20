#!/usr/bin/env bash
# The main job on the built-in tiny model, from a fresh machine: install what
# is missing, build etac, export ETA-VLA `tiny` from PyTorch, import it into
# etac's IR, run the pass pipeline, evaluate with the reference evaluator and
# compare with PyTorch's trajectory.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}
out=$repo/models-out/tiny

bash "$repo/scripts/install-deps.sh"
bash "$repo/scripts/build.sh"
etac=$build/bin/etac

echo "== export tiny (PyTorch, random weights, seed 0)"
/usr/bin/python3 "$repo/models/export.py" --config tiny -o "$out"

echo "== import: etac IR of $out/model.onnx (first lines)"
"$etac" import "$out/model.onnx" > "$out/model.etair"
head -n 8 "$out/model.etair"
echo "   ... $(grep -c '^  %' "$out/model.etair") ops (constants included); full IR in $out/model.etair"

echo "== optimise with the default pass pipeline"
"$etac" opt "$out/model.onnx" -o "$out/model.opt.etair" --time-passes

echo "== evaluate with the reference evaluator"
inputs=()
for f in "$out"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
"$etac" run "$out/model.onnx" --interpret "${inputs[@]}" --output-dir "$out/etac"

echo "== compare with PyTorch"
/usr/bin/python3 "$repo/tests/e2e/compare_npy.py" "$out/reference" "$out/etac" --tol 1e-4 --only trajectory
/usr/bin/python3 -c "import numpy as np; print('trajectory (x, y, heading):'); print(np.load('$out/etac/trajectory.npy')[0])"
