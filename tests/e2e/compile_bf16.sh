#!/usr/bin/env bash
# `etac compile --precision bf16` on tiny against fp32 PyTorch: one library
# (compiled at text_len 24) run on the exports at text lengths 24 and 41,
# every output within 2e-2 of PyTorch's (max|got-ref| / max|ref|, as
# compare_npy.py measures); weights.bin 0.45-0.55 of the fp32 compile's (the
# products' weights are almost all of it); manifest.json and the header say
# bf16. On a host with avx512_bf16 (/proc/cpuinfo) the host library's products
# use vdpbf16ps (objdump) and no kernel has an AVX512-FP16 or AMX instruction
# the CPU may lack; the widening kernels (--target x86-64-linux-avx2) are
# checked for the same accuracy and have no vdpbf16ps. With ILSA
# (layer=2,prune=0.35), bf16 may legitimately flip a near-tie of the token
# scores, and one token kept instead of another moves the trajectory by about
# 2e-2 on tiny: the Jaccard index of the kept set with PyTorch's is printed
# and must be >= 0.9, the trajectory within 5e-2. A bad --precision is one
# error line.
# usage: compile_bf16.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
tol=2e-2
fresh_work "$work"

for t in 24 41; do
  export_model "tiny-t$t" --config tiny --text-len "$t"
done
export_model ilsa --config tiny --text-len 24 --ilsa layer=2,prune=0.35

# A precision that is not one: one line, exit 1, nothing written.
if "$etac" compile tiny-t24/model.onnx -o bad --precision fp16 2>err.txt; then
  echo "FAIL: --precision fp16 was accepted"; exit 1
fi
grep -q "^etac: error: --precision 'fp16' is not a precision (fp32, bf16)$" err.txt ||
  { echo "FAIL: unexpected error:"; cat err.txt; exit 1; }
[ "$(wc -l <err.txt)" -eq 1 ] && [ ! -e bad ] || { echo "FAIL: not one line, or OUT written"; exit 1; }

build() {  # build NAME OUT: cmake + ninja the library in OUT
  cmake -S "$2" -B "$2-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  ninja -C "$2-build" >/dev/null
}
run() {  # run RUNNER EXPORT_DIR GOT_DIR [args]: the runner on an export's inputs
  local runner=$1 dir=$2 got=$3
  shift 3
  local inputs=()
  for f in "$dir"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
  "$runner" "${inputs[@]}" --output-dir "$got" --repeat 3 "$@"
}

"$etac" compile tiny-t24/model.onnx -o fp32 --name tiny 2>/dev/null
"$etac" compile tiny-t24/model.onnx -o bf16 --name tiny --precision bf16
build tiny bf16
for t in 24 41; do
  run bf16-build/tiny_run "tiny-t$t" "got-t$t"
  echo "tiny --precision bf16, text_len=$t, against fp32 PyTorch:"
  "$py" "$here/compare_npy.py" "tiny-t$t/reference" "got-t$t" --tol "$tol" --every-output
done

grep -q '"precision": "bf16"' bf16/manifest.json || { echo "FAIL: manifest.json does not say bf16"; exit 1; }
grep -q '"precision": "fp32"' fp32/manifest.json || { echo "FAIL: manifest.json does not say fp32"; exit 1; }
grep -q 'kPrecision = "bf16"' bf16/include/tiny.h || { echo "FAIL: the header does not say bf16"; exit 1; }

w32=$(stat -c %s fp32/weights.bin)
w16=$(stat -c %s bf16/weights.bin)
echo "weights.bin: fp32 $w32 bytes, bf16 $w16 bytes"
"$py" -c "import sys; r = $w16 / $w32; print(f'bf16/fp32 = {r:.3f}'); sys.exit(0 if 0.45 <= r <= 0.55 else 1)" ||
  { echo "FAIL: bf16 weights.bin is not about half of fp32's"; exit 1; }

# The instructions: vdpbf16ps where the CPU has it, nothing it lacks.
# (Counted, not grep -q: an early exit would fail the pipe under pipefail.)
ops() { objdump -d --no-show-raw-insn "$@" | awk -F'\t' 'NF >= 2 {split($NF, a, " "); print a[1]}'; }
count() { ops "${@:2}" | grep -c "$1" || true; }
if grep -qw avx512_bf16 /proc/cpuinfo; then
  n=$(count '^vdpbf16ps$' bf16/kernels/*Linear*.o bf16/kernels/*SwiGLU*.o)
  echo "vdpbf16ps in the Linear and SwiGLU kernels: $n"
  [ "$n" -gt 0 ] || { echo "FAIL: no vdpbf16ps on a host with avx512_bf16"; exit 1; }
  for f in bf16/kernels/*Linear*.o bf16/kernels/*SwiGLU*.o; do
    [ "$(count '^vdpbf16ps$' "$f")" -gt 0 ] || { echo "FAIL: $f has no vdpbf16ps"; exit 1; }
  done
  lacks=""
  grep -qw avx512_fp16 /proc/cpuinfo || lacks="^v[a-z0-9]*(ph|sh)$|^vmovw$|^vcvt[a-z0-9]*(sh|phx)"
  grep -qw amx_tile /proc/cpuinfo || lacks="${lacks:+$lacks|}^tile|^tdp|^ldtilecfg|^sttilecfg"
  if [ -n "$lacks" ]; then
    bad=$(ops bf16/kernels/*.o fp32/kernels/*.o | grep -E "$lacks" | grep -vE '^vcvt(ph2ps|ps2ph)$' | sort -u || true)
    [ -z "$bad" ] || { echo "FAIL: instructions this CPU lacks: $bad"; exit 1; }
  fi
fi

# Without bf16 dot products: the bf16 weights widened in the kernel.
"$etac" compile tiny-t24/model.onnx -o widen --name tiny --precision bf16 --target x86-64-linux-avx2 2>/dev/null
build tiny widen
[ "$(count '^vdpbf16ps$' widen/kernels/*.o)" -eq 0 ] || { echo "FAIL: vdpbf16ps in an avx2 library"; exit 1; }
[ "$(stat -c %s widen/weights.bin)" -eq "$w16" ] || { echo "FAIL: avx2 bf16 weights differ in size"; exit 1; }
run widen-build/tiny_run tiny-t41 got-widen
echo "tiny --precision bf16 --target x86-64-linux-avx2 (widened), text_len=41:"
"$py" "$here/compare_npy.py" tiny-t41/reference got-widen --tol "$tol" --every-output

# ILSA: the trajectory, and how much of the kept set survives bf16.
"$etac" compile ilsa/model.onnx -o bf16-ilsa --name tiny_ilsa --precision bf16 --ilsa layer=2,prune=0.35 \
  --ilsa-kept-outputs 2>/dev/null
build tiny_ilsa bf16-ilsa
run bf16-ilsa-build/tiny_ilsa_run ilsa got-ilsa
echo "tiny --precision bf16 with ILSA layer=2,prune=0.35:"
"$py" "$here/compare_npy.py" ilsa/reference got-ilsa --tol 5e-2 --only trajectory
"$py" - ilsa/reference/ilsa_kept_layer2.npy got-ilsa/ilsa_kept_layer2.npy <<'EOF'
import sys
import numpy as np
ref, got = np.atleast_2d(np.load(sys.argv[1])), np.atleast_2d(np.load(sys.argv[2]))
assert ref.shape[0] == got.shape[0], (ref.shape, got.shape)
js = [len(set(a.tolist()) & set(b.tolist())) / len(set(a.tolist()) | set(b.tolist())) for a, b in zip(ref, got)]
print(f"ILSA kept-set Jaccard vs fp32 PyTorch (layer 2): min {min(js):.3f} over {len(js)} batch row(s)")
sys.exit(0 if min(js) >= 0.9 else 1)
EOF
echo "compile_bf16: all ok"
