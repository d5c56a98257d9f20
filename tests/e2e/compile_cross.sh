#!/usr/bin/env bash
# Cross-compilation: `etac compile --target arm-64-linux` on tiny, built with
# Debian's aarch64-linux-gnu-g++ through the toolchain file the package ships
# (cmake/aarch64-linux-gnu.cmake), the runner run under qemu-aarch64. Its
# trajectory must match the same model compiled for this (x86) host and run
# natively, and PyTorch's reference, within 1e-4; the same with ILSA
# (layer=2,prune=0.35) against the PyTorch ILSA reference, kept indices
# identical. Also: the arm package configured without the toolchain file is
# refused at configure time with a message naming the file.
# usage: compile_cross.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
sysroot=/usr/aarch64-linux-gnu
for tool in aarch64-linux-gnu-g++ qemu-aarch64; do
  command -v "$tool" >/dev/null || { echo "FAIL: $tool not found (scripts/install-deps.sh installs it)"; exit 1; }
done
fresh_work "$work"

export_model tiny --config tiny --text-len 24
export_model tiny-ilsa --config tiny --text-len 24 --ilsa layer=2,prune=0.35
inputs=()
for f in tiny/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done

# The host build: the outputs the arm build must reproduce.
"$etac" compile tiny/model.onnx -o out-host --name tiny
cmake -S out-host -B build-host -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build-host >/dev/null
build-host/tiny_run "${inputs[@]}" --output-dir got-host --repeat 1

"$etac" compile tiny/model.onnx -o out-arm --name tiny --target arm-64-linux
# A host build of arm kernels stops at configure time, naming the toolchain file.
if cmake -S out-arm -B build-wrong -G Ninja >wrong.log 2>&1; then
  echo "FAIL: configuring the arm-64-linux package for the host succeeded"
  exit 1
fi
grep -q "cmake/aarch64-linux-gnu.cmake" wrong.log || { echo "FAIL: unexpected configure error:"; cat wrong.log; exit 1; }

# The cross builds take no flags from the environment: scripts/test-asan.sh
# sets sanitizer flags for this machine's compiler, which the aarch64
# toolchain has no runtime for (and qemu would not run).
cross_cmake() { env -u CXXFLAGS -u CFLAGS -u LDFLAGS cmake "$@"; }
cross_cmake -S out-arm -B build-arm -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_TOOLCHAIN_FILE="$PWD/out-arm/cmake/aarch64-linux-gnu.cmake" >/dev/null
ninja -C build-arm >/dev/null
machine=$(readelf -h build-arm/tiny_run | sed -n 's/^ *Machine: *//p')
[ "$machine" = AArch64 ] || { echo "FAIL: build-arm/tiny_run is for '$machine', not AArch64"; exit 1; }
# 2 threads: the kernels' thread pool runs under qemu as well.
qemu-aarch64 -L "$sysroot" build-arm/tiny_run "${inputs[@]}" --output-dir got-arm --repeat 1 --threads 2
echo "arm-64-linux under qemu vs the x86 host build:"
"$py" "$here/compare_npy.py" got-host got-arm --tol 1e-4 --every-output --only trajectory
echo "arm-64-linux under qemu vs PyTorch:"
"$py" "$here/compare_npy.py" tiny/reference got-arm --tol 1e-4 --every-output --only trajectory

# ILSA: the runtime's scoring and selection, compiled for arm.
"$etac" compile tiny-ilsa/model.onnx -o out-arm-ilsa --name tiny_ilsa --target arm-64-linux \
  --ilsa layer=2,prune=0.35 --ilsa-kept-outputs
cross_cmake -S out-arm-ilsa -B build-arm-ilsa -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_TOOLCHAIN_FILE="$PWD/out-arm-ilsa/cmake/aarch64-linux-gnu.cmake" >/dev/null
ninja -C build-arm-ilsa >/dev/null
qemu-aarch64 -L "$sysroot" build-arm-ilsa/tiny_ilsa_run "${inputs[@]}" --output-dir got-arm-ilsa --repeat 1
echo "arm-64-linux with ILSA layer=2,prune=0.35 under qemu vs the PyTorch ILSA reference:"
"$py" "$here/compare_npy.py" tiny-ilsa/reference got-arm-ilsa --tol 1e-4 --every-output --only trajectory ilsa_kept_layer2
echo "compile_cross: all ok"
