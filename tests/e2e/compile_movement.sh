#!/usr/bin/env bash
# `etac compile` end to end on a graph of data-movement ops only (Gather,
# Concat, Transpose, Slice, Positions, a Reshape view), which runtime
# fallbacks implement without kernels: compile, build OUT with CMake, run the
# runner at two text lengths and compare with `etac run --interpret` exactly;
# the runner links no Halide/ONNX/protobuf/LLVM library; input errors are
# statuses; an OUT not written by etac is refused; --embed-weights works;
# the installed package is usable through find_package.
# usage: compile_movement.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
model=$here/movement.etair
fresh_work "$work"

"$etac" compile "$model" -o out --name movement --max-dim text_len=64
test -f out/manifest.json -a -f out/weights.bin -a -f out/include/movement.h -a -f out/include/movement_c.h
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null

for n in 7 64; do
  "$py" -c "
import numpy as np
rng = np.random.default_rng($n)
np.save('x$n.npy', rng.random((1, $n, 4), dtype=np.float32))
np.save('ids$n.npy', rng.integers(-5, 5, size=(1, $n)).astype(np.int64))"
  "$etac" run "$model" --interpret --input x=x$n.npy --input ids=ids$n.npy --output-dir ref$n >/dev/null
  build/movement_run --input x=x$n.npy --input ids=ids$n.npy --output-dir got$n --repeat 3
  echo "movement, text_len=$n:"
  "$py" "$here/compare_npy.py" ref$n got$n --tol 0
done

echo "== the runner links only the system toolchain"
bad=$(ldd build/movement_run | grep -Ei 'halide|onnx|protobuf|llvm' || true)
undef=$(nm -uC build/movement_run | grep -Ei 'onnx|protobuf|llvm|Halide::' || true)
if [ -n "$bad$undef" ]; then echo "FAIL: runner depends on compiler libraries:"; echo "$bad$undef"; exit 1; fi
echo ok

echo "== input errors are reported, not undefined behaviour"
expect_error() {  # expect_error PATTERN ARGS...
  local pattern=$1; shift
  if build/movement_run "$@" --output-dir bad >out.txt 2>&1; then echo "FAIL: accepted $*"; exit 1; fi
  grep -q "$pattern" out.txt || { echo "FAIL: expected '$pattern', got:"; cat out.txt; exit 1; }
}
"$py" -c "
import numpy as np
np.save('x65.npy', np.zeros((1, 65, 4), np.float32)); np.save('ids65.npy', np.zeros((1, 65), np.int64))
np.save('x7d.npy', np.zeros((1, 7, 4), np.float64)); np.save('ids8.npy', np.zeros((1, 8), np.int64))
np.save('ids7big.npy', np.full((1, 7), 5, np.int64))"
expect_error "outside \[1, 64\]" --input x=x65.npy --input ids=ids65.npy
expect_error "dtype f64, expected f32" --input x=x7d.npy --input ids=ids7.npy
expect_error "input 'ids' has dim 1 = 8, expected text_len = 7" --input x=x7.npy --input ids=ids8.npy
expect_error "Gather index 5 out of range" --input x=x7.npy --input ids=ids7big.npy
expect_error "input 'ids'.* is not given" --input x=x7.npy
echo ok

echo "== OUT is refused unless etac wrote it; recompiling replaces it"
mkdir -p notours && touch notours/precious
if "$etac" compile "$model" -o notours 2>err.txt; then echo "FAIL: overwrote a foreign folder"; exit 1; fi
grep -q "not written by etac; pass --force" err.txt || { echo "FAIL: wrong message: $(cat err.txt)"; exit 1; }
test -f notours/precious || { echo "FAIL: the foreign folder's file is gone"; exit 1; }
"$etac" compile "$model" -o out --name movement --max-dim text_len=64 2>/dev/null
if ls -d out.tmp-* 2>/dev/null; then echo "FAIL: temporary folder left"; exit 1; fi
if "$etac" compile "$model" -o out2 --max-dim nosuch=3 2>err.txt; then echo "FAIL: accepted --max-dim nosuch"; exit 1; fi
grep -q "no dynamic dim of that name" err.txt || { echo "FAIL: wrong message: $(cat err.txt)"; exit 1; }
test ! -e out2 || { echo "FAIL: out2 written"; exit 1; }
echo ok

echo "== --embed-weights"
"$etac" compile "$model" -o emb --name movement --max-dim text_len=64 --embed-weights 2>/dev/null
test ! -e emb/weights.bin
cmake -S emb -B emb-build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C emb-build >/dev/null
emb-build/movement_run --input x=x7.npy --input ids=ids7.npy --output-dir emb7 >/dev/null
"$py" "$here/compare_npy.py" ref7 emb7 --tol 0

echo "== installed package: find_package and the C API"
cmake --install build --prefix "$work/prefix" >/dev/null
mkdir -p consumer
cat > consumer/CMakeLists.txt <<'CMAKE'
cmake_minimum_required(VERSION 3.16)
project(consumer CXX)
find_package(movement REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE movement::movement)
target_compile_definitions(consumer PRIVATE WEIGHTS="${movement_WEIGHTS}")
CMAKE
cat > consumer/main.cpp <<'CPP'
#include <cstdio>
#include "movement_c.h"
int main() {
  movement_model *m = movement_create(WEIGHTS);
  if (*movement_error(m)) { std::printf("error: %s\n", movement_error(m)); return 1; }
  float x[1 * 2 * 4] = {1, 2, 3, 4, 5, 6, 7, 8};
  int64_t ids[2] = {1, 0};
  int64_t xs[] = {1, 2, 4}, is[] = {1, 2};
  const void *in[] = {x, ids};
  const int64_t *shapes[] = {xs, is};
  const void *out[4];
  int64_t oshapes[4][8];
  if (movement_run(m, in, shapes, out, oshapes)) { std::printf("error: %s\n", movement_error(m)); return 1; }
  const float *emb = static_cast<const float *>(out[3]);
  std::printf("emb[0] = %g %g %g %g, pos has %lld\n", emb[0], emb[1], emb[2], emb[3], (long long)oshapes[1][0]);
  bool ok = emb[0] == 10 && oshapes[1][0] == 2;  // read before destroy: outputs live in the arena
  movement_destroy(m);
  return ok ? 0 : 1;
}
CPP
cmake -S consumer -B consumer-build -G Ninja -DCMAKE_PREFIX_PATH="$work/prefix" >/dev/null
ninja -C consumer-build >/dev/null
consumer-build/consumer
echo "compile_movement: all ok"
