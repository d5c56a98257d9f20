#!/usr/bin/env bash
# `etac compile --target A,B`: one library with every kernel compiled for
# each target, dispatching at construction on the CPU's features
# (codegen/library/CpuFeatures.inc). On tiny, fp32 with avx512_skylake and
# avx2 kernels (given worst first: the library orders them best first) and
# bf16 with avx512_sapphirerapids (vdpbf16ps) and avx512_skylake (widened)
# kernels:
# - the same library run with each variant forced (ETAC_VARIANT) that this
#   host can run (decided from /proc/cpuinfo, independently of the library)
#   matches tiny's PyTorch reference (fp32 1e-4, bf16 2e-2); a variant the
#   host cannot run is refused with exit 1 naming the missing features
#   (and said so here);
# - a variant the host lacks is simulated on any host with ETAC_CPU_LACKS
#   (features treated as absent): the library then picks the next variant,
#   or refuses a forced one, or refuses to construct when none runs, with
#   one line naming the missing features; a bogus ETAC_VARIANT names the
#   variants present;
# - the avx2 objects and the Halide runtime have no zmm register (the
#   avx512 objects do); the sapphirerapids objects have vdpbf16ps, the
#   skylake ones none;
# - manifest.json and the header list the variants; bad lists are one error
#   line each, nothing written;
# - where a cross compiler and qemu-user exist: arm64 + arm_dot_prod (HWCAP),
#   each forced under qemu's default CPU, and a cortex-a53 (no dot product)
#   choosing arm64 and refusing a forced arm_dot_prod.
# usage: compile_variants.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
fresh_work "$work"
export_model tiny --config tiny
inputs=()
for f in tiny/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done

fails() {  # fails EXPECTED_LINE CMD...: exit 1, one stderr line equal to EXPECTED_LINE
  local want=$1
  shift
  local rc=0
  "$@" >out.txt 2>err.txt || rc=$?
  [ "$rc" -eq 1 ] || { echo "FAIL: exit $rc (want 1): $*"; cat out.txt err.txt; exit 1; }
  [ "$(wc -l <err.txt)" -eq 1 ] && [ "$(cat err.txt)" = "$want" ] ||
    { echo "FAIL: $*"; echo "  want: $want"; echo "  got:  $(cat err.txt)"; exit 1; }
}

# Bad lists: one line, nothing written.
fails "etac: error: --target 'x86-64-linux-avx2,x86-64-linux-avx2-fma': x86-64-linux-avx2 and x86-64-linux-avx2-fma are both variant 'avx2' (name variants by their instruction set: avx2, avx512_skylake, ...)" \
  "$etac" compile tiny/model.onnx -o bad --target x86-64-linux-avx2,x86-64-linux-avx2-fma
fails "etac: error: --target 'x86-64-linux-avx2,arm-64-linux': x86-64-linux-avx2 and arm-64-linux are for different architectures or operating systems; one library is for one of each" \
  "$etac" compile tiny/model.onnx -o bad --target x86-64-linux-avx2,arm-64-linux
fails "etac: error: --target 'x86-64-linux-avx2,': an empty target in the list" \
  "$etac" compile tiny/model.onnx -o bad --target x86-64-linux-avx2,
fails "etac: error: --stream with several --target variants is not supported yet" \
  "$etac" compile tiny/model.onnx -o bad --stream --target x86-64-linux-avx2,x86-64-linux-avx512_skylake
[ ! -e bad ] || { echo "FAIL: a refused compile wrote bad/"; exit 1; }

build() {  # build OUT: cmake + ninja the library in OUT
  cmake -S "$1" -B "$1-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  ninja -C "$1-build" >/dev/null
}

# What this host can run, from /proc/cpuinfo (not from the library).
flags=" $(grep -m1 '^flags' /proc/cpuinfo | cut -d: -f2) "
has() { for f in "$@"; do [[ "$flags" == *" $f "* ]] || return 1; done; }
can_run() {  # can_run VARIANT
  case $1 in
    avx2) has avx2 fma bmi2 f16c movbe ;;
    avx512_skylake) has avx2 fma bmi2 avx512f avx512cd avx512bw avx512dq avx512vl ;;
    avx512_sapphirerapids) has avx2 fma bmi2 avx512f avx512cd avx512bw avx512dq avx512vl avx512_vnni avx512_bf16 ;;
    *) return 1 ;;
  esac
}

# check_variants LIB NAME TOL VARIANT...: each variant forced, then the default.
check_variants() {
  local lib=$1 name=$2 tol=$3
  shift 3
  local best=""
  for v in "$@"; do
    if can_run "$v"; then
      [ -n "$best" ] || best=$v
      ETAC_VARIANT=$v "$lib-build/${name}_run" "${inputs[@]}" --output-dir "got-$lib-$v" >out.txt
      grep -qx "variant: $v" out.txt || { echo "FAIL: ETAC_VARIANT=$v ran: $(cat out.txt)"; exit 1; }
      echo "$lib, ETAC_VARIANT=$v, against PyTorch:"
      "$py" "$here/compare_npy.py" tiny/reference "got-$lib-$v" --tol "$tol" --every-output
    else
      echo "$lib: this host cannot run variant $v: checking that forcing it is refused"
      local rc=0
      ETAC_VARIANT=$v "$lib-build/${name}_run" "${inputs[@]}" --output-dir x >out.txt 2>err.txt || rc=$?
      [ "$rc" -eq 1 ] && grep -q "^${name}_run: error: ETAC_VARIANT=$v: the CPU lacks " err.txt ||
        { echo "FAIL: ETAC_VARIANT=$v on a host that cannot run it: exit $rc"; cat err.txt; exit 1; }
    fi
  done
  if [ -n "$best" ]; then
    "$lib-build/${name}_run" "${inputs[@]}" --output-dir "got-$lib" >out.txt
    grep -qx "variant: $best" out.txt || { echo "FAIL: $lib chose $(cat out.txt), not $best"; exit 1; }
    echo "$lib without ETAC_VARIANT runs $best, the best this host has"
  fi
}

# fp32, avx512_skylake + avx2 (given worst first).
"$etac" compile tiny/model.onnx -o fp32 --name tiny --target x86-64-linux-avx2,x86-64-linux-avx512_skylake 2>/dev/null
"$py" - fp32/manifest.json <<'PYEOF'
import json, sys
m = json.load(open(sys.argv[1]))
names = [v["name"] for v in m["variants"]]
assert names == ["avx512_skylake", "avx2"], names
assert "avx512bw" in m["variants"][0]["needs"] and "avx512bw" not in m["variants"][1]["needs"], m["variants"]
assert all(k["function"].endswith("_avx512_skylake") for k in m["kernels"]), m["kernels"][0]
print("manifest variants:", names)
PYEOF
grep -q 'kNumVariants = 2;' fp32/include/tiny.h || { echo "FAIL: the header does not list 2 variants"; exit 1; }
build fp32
check_variants fp32 tiny 1e-4 avx512_skylake avx2

# The instructions: no zmm in the avx2 objects nor in the one runtime.
# (Counted, not grep -q: an early exit would fail the pipe under pipefail.)
count() { objdump -d --no-show-raw-insn "${@:2}" | grep -c "$1" || true; }
n512=$(count '%zmm' fp32/kernels/*_avx512_skylake.o)
n2=$(count '%zmm' fp32/kernels/*_avx2.o)
nrt=$(count '%zmm' fp32/kernels/halide_runtime.o)
echo "zmm uses: avx512_skylake objects $n512, avx2 objects $n2, halide_runtime.o $nrt"
[ "$n512" -gt 0 ] || { echo "FAIL: no zmm in the avx512_skylake objects (the check would be vacuous)"; exit 1; }
[ "$n2" -eq 0 ] && [ "$nrt" -eq 0 ] || { echo "FAIL: zmm in the avx2 objects or the runtime"; exit 1; }

# Any host: features masked off with ETAC_CPU_LACKS.
if can_run avx2; then
  ETAC_CPU_LACKS=avx512bw fp32-build/tiny_run "${inputs[@]}" --output-dir got-masked >out.txt
  grep -qx "variant: avx2" out.txt || { echo "FAIL: without avx512bw the library ran $(cat out.txt)"; exit 1; }
  "$py" "$here/compare_npy.py" tiny/reference got-masked --tol 1e-4 --every-output
  echo "ETAC_CPU_LACKS=avx512bw: the library falls back to avx2"
fi
fails "tiny_run: error: ETAC_VARIANT=avx512_skylake: the CPU lacks avx512bw, avx512dq, which variant avx512_skylake needs (variants: avx512_skylake, avx2)" \
  env ETAC_VARIANT=avx512_skylake ETAC_CPU_LACKS=avx512dq,avx512bw fp32-build/tiny_run "${inputs[@]}" --output-dir x
fails "tiny_run: error: ETAC_VARIANT=sse2 is not a variant of this library (variants: avx512_skylake, avx2)" \
  env ETAC_VARIANT=sse2 fp32-build/tiny_run "${inputs[@]}" --output-dir x
fails "tiny_run: error: this library's kernels need at least variant avx2 (variants: avx512_skylake, avx2); the CPU lacks avx2, fma" \
  env ETAC_CPU_LACKS=fma,avx2 fp32-build/tiny_run "${inputs[@]}" --output-dir x
[ ! -e x ] || { echo "FAIL: a refused run wrote outputs"; exit 1; }

# bf16, avx512_sapphirerapids (vdpbf16ps) + avx512_skylake (widened).
"$etac" compile tiny/model.onnx -o bf16 --name tiny --precision bf16 \
  --target x86-64-linux-avx512_sapphirerapids,x86-64-linux-avx512_skylake 2>/dev/null
build bf16
nsr=$(count vdpbf16ps bf16/kernels/*_avx512_sapphirerapids.o)
nsk=$(count vdpbf16ps bf16/kernels/*_avx512_skylake.o bf16/kernels/halide_runtime.o)
echo "vdpbf16ps: avx512_sapphirerapids objects $nsr, avx512_skylake objects and runtime $nsk"
[ "$nsr" -gt 0 ] && [ "$nsk" -eq 0 ] || { echo "FAIL: vdpbf16ps where it should not be, or missing"; exit 1; }
check_variants bf16 tiny 2e-2 avx512_sapphirerapids avx512_skylake
if can_run avx512_skylake; then
  ETAC_CPU_LACKS=avx512_bf16 bf16-build/tiny_run "${inputs[@]}" --output-dir got-bf16-masked >out.txt
  grep -qx "variant: avx512_skylake" out.txt || { echo "FAIL: without avx512_bf16: $(cat out.txt)"; exit 1; }
fi
# 64-bit ARM (HWCAP): arm64 + arm_dot_prod, cross-built and run under
# qemu-user, whose default CPU has the dot product and whose cortex-a53 has not.
if command -v aarch64-linux-gnu-g++ >/dev/null && command -v qemu-aarch64 >/dev/null; then
  "$etac" compile tiny/model.onnx -o arm --name tiny --target arm-64-linux,arm-64-linux-arm_dot_prod 2>/dev/null
  cmake -S arm -B arm-build -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_TOOLCHAIN_FILE="$PWD/arm/cmake/aarch64-linux-gnu.cmake" >/dev/null
  ninja -C arm-build >/dev/null
  qrun() {  # qrun [-cpu CPU] RUNNER_ARGS...: the arm runner under qemu-user
    local cpu=()
    if [ "$1" = -cpu ]; then
      cpu=(-cpu "$2")
      shift 2
    fi
    qemu-aarch64 "${cpu[@]}" -L /usr/aarch64-linux-gnu arm-build/tiny_run "${inputs[@]}" "$@"
  }
  for v in arm_dot_prod arm64; do
    ETAC_VARIANT=$v qrun --output-dir "got-arm-$v" >out.txt
    grep -qx "variant: $v" out.txt || { echo "FAIL: arm ETAC_VARIANT=$v ran: $(cat out.txt)"; exit 1; }
    echo "arm (qemu), ETAC_VARIANT=$v, against PyTorch:"
    "$py" "$here/compare_npy.py" tiny/reference "got-arm-$v" --tol 1e-4 --every-output
  done
  qrun --output-dir got-arm >out.txt
  grep -qx "variant: arm_dot_prod" out.txt || { echo "FAIL: qemu's default CPU ran $(cat out.txt)"; exit 1; }
  qrun -cpu cortex-a53 --output-dir got-arm-a53 >out.txt
  grep -qx "variant: arm64" out.txt || { echo "FAIL: a cortex-a53 ran $(cat out.txt)"; exit 1; }
  "$py" "$here/compare_npy.py" tiny/reference got-arm-a53 --tol 1e-4 --every-output
  fails "tiny_run: error: ETAC_VARIANT=arm_dot_prod: the CPU lacks asimddp, which variant arm_dot_prod needs (variants: arm_dot_prod, arm64)" \
    env ETAC_VARIANT=arm_dot_prod qemu-aarch64 -cpu cortex-a53 -L /usr/aarch64-linux-gnu arm-build/tiny_run \
    "${inputs[@]}" --output-dir x
  echo "arm: a cortex-a53 (no dot product) runs arm64 and refuses arm_dot_prod"
else
  echo "arm: skipped (no aarch64-linux-gnu-g++ or qemu-aarch64)"
fi
echo "compile_variants: all ok"
