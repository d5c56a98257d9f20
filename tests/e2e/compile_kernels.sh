#!/usr/bin/env bash
# The kernel half of generated code: compile kernel_add.etair with a test
# Add kernel (tests/codegen/CompileWithTestKernels.cpp; 3 calls, 1 distinct
# kernel), build OUT, run at two text lengths, compare with the evaluator.
# usage: compile_kernels.sh COMPILER ETAC_BINARY WORK_DIR
set -euo pipefail
compiler=$1
etac=$2
work=$3
here=$(cd "$(dirname "$0")" && pwd)
py=/usr/bin/python3
model=$here/kernel_add.etair
rm -rf "$work"
mkdir -p "$work"
cd "$work"
"$compiler" "$model" out kadd 2>&1 | tee compile.log
grep -q "1 kernels, 3 kernel calls, 2 fallback calls" compile.log
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null
for n in 5 200; do
  "$py" -c "
import numpy as np
rng = np.random.default_rng($n)
np.save('x$n.npy', rng.random((1, $n, 4), dtype=np.float32))
np.save('y$n.npy', rng.random((1, $n, 4), dtype=np.float32))"
  "$etac" run "$model" --interpret --input x=x$n.npy --input y=y$n.npy --output-dir ref$n >/dev/null
  build/kadd_run --input x=x$n.npy --input y=y$n.npy --output-dir got$n --threads 2
  "$py" "$here/compare_npy.py" ref$n got$n --tol 0
done
echo "compile_kernels: all ok"
