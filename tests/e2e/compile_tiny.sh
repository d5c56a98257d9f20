#!/usr/bin/env bash
# `etac compile` on the tiny model: export at text lengths 24 and 41, compile
# the first export once, build OUT with CMake, feed both exports' inputs to
# the SAME library and compare the trajectory with PyTorch's (tol 1e-4);
# check that the runner links no Halide/ONNX/protobuf/LLVM library. Then the
# same with ILSA (--ilsa layer=2,prune=0.35): one library for both text
# lengths, the trajectory within 1e-4 of the PyTorch ILSA reference and the
# kept-index set identical. Also builds and runs the library's contract test
# (tests/e2e/contract/contract_test.cpp) against the dense library.
# usage: compile_tiny.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

for t in 24 41; do
  export_model "tiny-t$t" --config tiny --text-len "$t"
  export_model "ilsa-t$t" --config tiny --text-len "$t" --ilsa layer=2,prune=0.35
done

"$etac" compile tiny-t24/model.onnx -o out --name tiny
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null

for t in 24 41; do
  inputs=()
  for f in "tiny-t$t"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
  build/tiny_run "${inputs[@]}" --output-dir "got-t$t" --repeat 3
  echo "tiny compiled, text_len=$t:"
  "$py" "$here/compare_npy.py" "tiny-t$t/reference" "got-t$t" --tol 1e-4 --every-output --only trajectory
done

# The library's contract: bad calls and bad weights refused, no heap use in
# run(), separate models on several threads (tests/e2e/contract/).
cmake -S "$here/contract" -B build-contract -G Ninja -DCMAKE_BUILD_TYPE=Release -DETAC_LIB="$work/out" >/dev/null
ninja -C build-contract >/dev/null
build-contract/contract_test out/weights.bin tiny-t24 tiny-t41 "$work"

bad=$(ldd build/tiny_run | grep -Ei 'halide|onnx|protobuf|llvm' || true)
undef=$(nm -uC build/tiny_run | grep -Ei 'onnx|protobuf|llvm|Halide::' || true)
if [ -n "$bad$undef" ]; then echo "FAIL: tiny_run depends on compiler libraries:"; echo "$bad$undef"; exit 1; fi
# ILSA: one compiled library, two text lengths.
"$etac" compile ilsa-t24/model.onnx -o out-ilsa --name tiny_ilsa --ilsa layer=2,prune=0.35 --ilsa-kept-outputs
cmake -S out-ilsa -B build-ilsa -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build-ilsa >/dev/null
for t in 24 41; do
  inputs=()
  for f in "ilsa-t$t"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
  build-ilsa/tiny_ilsa_run "${inputs[@]}" --output-dir "got-ilsa-t$t" --repeat 3
  echo "tiny compiled with ILSA layer=2,prune=0.35, text_len=$t:"
  "$py" "$here/compare_npy.py" "ilsa-t$t/reference" "got-ilsa-t$t" --tol 1e-4 --every-output --only trajectory ilsa_kept_layer2
done
echo "compile_tiny: all ok"
