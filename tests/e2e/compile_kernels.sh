#!/usr/bin/env bash
# The kernel half of generated code: compile kernel_add.etair with a test
# Add kernel (tests/codegen/CompileWithTestKernels.cpp; 3 calls, 1 distinct
# kernel), build OUT, run at two text lengths, compare with the evaluator;
# then the same with --profile, checking the runner's profile report.
# usage: compile_kernels.sh COMPILER ETAC_BINARY WORK_DIR
set -euo pipefail
compiler=$1
etac=$2
work=$3
source "$(dirname "$0")/lib.sh"
model=$here/kernel_add.etair
fresh_work "$work"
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
# --profile: same outputs, and a report of the 5 steps over the 2 runs after
# the first, the Add kernel's 3 calls with their FLOPs from the cost model
# at text_len = 200 (3 Adds x 1 x 200 x 4 elements = 2400 FLOPs).
"$compiler" "$model" outp kaddp --profile >/dev/null 2>&1
cmake -S outp -B buildp -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C buildp >/dev/null
buildp/kaddp_run --input x=x200.npy --input y=y200.npy --output-dir gotp --threads 2 --repeat 3 | tee profile.log
"$py" "$here/compare_npy.py" ref200 gotp --tol 0
grep -q "^profile: 2 runs, .* in the 5 steps; 2.4e-06 GFLOP per run counted" profile.log
grep -Eq "^ +[0-9.]+ +[0-9.]+% +[0-9.]+ +3  etac_k0_Add: unscheduled \(test kernel\)$" profile.log
grep -Eq "^ +[0-9.]+ +[0-9.]+% +0\.0 +2  runtime Transpose: plain C\+\+$" profile.log  # data movement: 0 FLOPs
grep -q "%c = Add(%b, %b) : f32\[1,4,text_len\] \[etac_k0_Add\]" profile.log
grep -q '"profile": true' outp/manifest.json
# Without --profile the runner prints the median only.
build/kadd_run --input x=x200.npy --input y=y200.npy --output-dir got200 --repeat 2 | tee noprofile.log
[ "$(wc -l < noprofile.log)" -eq 1 ]
echo "compile_kernels: all ok"
