#!/usr/bin/env bash
# Installs every Debian package etac needs to build, test and export its models.
# Idempotent: packages already present are skipped, so a second run costs a few seconds.
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config
  libhalide14-0-dev
  libonnx-dev python3-onnx libonnx-testdata
  libprotobuf-dev protobuf-compiler
  libeigen3-dev
  llvm-14-dev llvm-14-tools
  python3-torch python3-numpy libopenblas0-pthread
  googletest libgtest-dev
  # scripts/fuzz.sh and scripts/test-asan.sh: clang with libFuzzer, ASan, UBSan
  clang-14 libclang-rt-14-dev
  # .ci/run: the tree is checked with clang-format-14 (scripts/format.sh)
  clang-format-14
  # tests/e2e/compile_cross.sh: etac compile --target arm-64-linux, built with
  # the aarch64 cross compiler and run under qemu-aarch64 (qemu-user)
  g++-aarch64-linux-gnu qemu-user
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
