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

echo "== compile tiny to a standalone C++ library (etac compile)"
if ! "$etac" compile "$out/model.onnx" -o "$out/lib" --name tiny 2>"$out/compile.log"; then
  cat "$out/compile.log"
  if grep -q "no kernel or runtime fallback" "$out/compile.log"; then
    echo "   (the kernel library does not cover these ops yet: skipping the compiled example)"
    exit 0
  fi
  exit 1
fi
cat "$out/compile.log"

echo "== the example application (examples/vla_demo): compiles tiny as a build step, links the library"
cmake -S "$repo/examples/vla_demo" -B "$out/vla_demo" -G Ninja -DETAC="$etac" >/dev/null
cmake --build "$out/vla_demo"
"$out/vla_demo/vla_demo"
