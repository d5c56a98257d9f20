#!/usr/bin/env bash
# The main job on the built-in tiny model, from a fresh machine: install what
# is missing, build etac, export ETA-VLA `tiny` from PyTorch, import it into
# etac's IR, run the pass pipeline, evaluate with the reference evaluator and
# compare with PyTorch's trajectory, the same with ILSA token pruning, the
# FLOPs analysis, then compile tiny to a C++ library and run the example apps
# (vla_demo; driving_loop, the streaming API tick by tick).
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
head -n 8 "$out/model.etair" | cut -c1-160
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

echo "== ILSA: prune 35 % of the visual tokens at LLM layer 2 (PyTorch ILSA reference vs etac)"
/usr/bin/python3 "$repo/models/export.py" --config tiny -o "$out-ilsa" --ilsa layer=2,prune=0.35 >/dev/null
"$etac" run "$out-ilsa/model.onnx" --interpret "${inputs[@]}" --output-dir "$out-ilsa/etac" --ilsa layer=2,prune=0.35
/usr/bin/python3 "$repo/tests/e2e/compare_npy.py" "$out-ilsa/reference" "$out-ilsa/etac" --tol 1e-4 \
  --only trajectory ilsa_kept_layer2

echo "== etac analyze: FLOPs dense vs ILSA"
"$etac" analyze "$out/model.onnx" --dim text_len=24 --sweep "layer=2,prune=0.35" --sweep "layer=4,prune=0.6" | head -n 10

echo "== compile tiny to a standalone C++ library (etac compile)"
"$etac" compile "$out/model.onnx" -o "$out/lib" --name tiny --force

echo "== the example application (examples/vla_demo): compiles tiny as a build step, links the library"
cmake -S "$repo/examples/vla_demo" -B "$out/vla_demo" -G Ninja -DETAC="$etac" >/dev/null
cmake --build "$out/vla_demo"
"$out/vla_demo/vla_demo"

echo "== the driving loop (examples/driving_loop): tiny with the scorer, etac compile --stream, a camera stream tick by tick"
cmake -S "$repo/examples/driving_loop" -B "$out/driving_loop" -G Ninja -DETAC="$etac" >/dev/null
cmake --build "$out/driving_loop"
"$out/driving_loop/driving_loop"
