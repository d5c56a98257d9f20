#!/usr/bin/env bash
# `etac compile --precision bf16 --check-accuracy INPUTS_DIR` on tiny: the
# figures it prints are checked against an independent measurement of the
# same library: built here and run on the same inputs, its outputs compared
# with fp32 PyTorch (compare_npy.py's max|got-ref| / max|ref|; the check
# compares with etac's fp32 evaluator, which is within ~1e-6 of PyTorch), and,
# with ILSA, the Jaccard index of its kept set with PyTorch's (the
# evaluator's fp32 kept set is PyTorch's: tiny_ilsa). Bad inputs are one
# error line, nothing written.
# usage: check_accuracy.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
fresh_work "$work"
export_model tiny --config tiny --text-len 24
export_model ilsa --config tiny --text-len 24 --ilsa layer=2,prune=0.35

fails() {  # fails EXPECTED_LINE CMD...: exit 1, one stderr line equal to EXPECTED_LINE, nothing written
  local want=$1
  shift
  local rc=0
  "$@" >out.txt 2>err.txt || rc=$?
  [ "$rc" -eq 1 ] && [ "$(wc -l <err.txt)" -eq 1 ] && [ "$(cat err.txt)" = "$want" ] ||
    { echo "FAIL: exit $rc: $*"; echo "  want: $want"; echo "  got:  $(cat err.txt)"; exit 1; }
  [ ! -e bad ] || { echo "FAIL: $* wrote bad/"; exit 1; }
}
fails "etac: error: --check-accuracy: nowhere is not a folder (the inputs/ of an export)" \
  "$etac" compile tiny/model.onnx -o bad --precision bf16 --check-accuracy nowhere
mkdir -p partial && cp tiny/inputs/images.npy partial/
fails "etac: error: --check-accuracy: partial/text_ids.npy does not exist (input 'text_ids' of the model)" \
  "$etac" compile tiny/model.onnx -o bad --precision bf16 --check-accuracy partial
fails "etac: error: --check-accuracy with --ilsa needs --ilsa-kept-outputs: the kept sets are compared" \
  "$etac" compile ilsa/model.onnx -o bad --precision bf16 --ilsa layer=2,prune=0.35 --check-accuracy ilsa/inputs

build() {  # build OUT: cmake + ninja the library in OUT
  cmake -S "$1" -B "$1-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  ninja -C "$1-build" >/dev/null
}
run() {  # run RUNNER EXPORT_DIR GOT_DIR
  local inputs=()
  for f in "$2"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
  "$1" "${inputs[@]}" --output-dir "$3" >/dev/null
}

# Dense: the printed error is the library's error against fp32.
"$etac" compile tiny/model.onnx -o bf16 --name tiny --precision bf16 --check-accuracy tiny/inputs \
  2>/dev/null >check.txt
cat check.txt
printed=$(sed -n 's/^check-accuracy: max relative error \([^ ]*\) (trajectory)$/\1/p' check.txt)
[ -n "$printed" ] || { echo "FAIL: no summary line"; exit 1; }
[ -z "$(ls -d bf16.check-* 2>/dev/null)" ] || { echo "FAIL: the check's build folder was left behind"; exit 1; }
build bf16
run bf16-build/tiny_run tiny got
measured=$("$py" "$here/compare_npy.py" tiny/reference got --tol 2e-2 --only trajectory |
  sed -n 's/.*max_rel_err=\([^ ]*\) .*/\1/p')
echo "printed $printed, measured against PyTorch $measured"
"$py" -c "import sys; p, m = $printed, $measured; sys.exit(0 if abs(p - m) <= 5e-5 and 1e-4 < p <= 2e-2 else 1)" ||
  { echo "FAIL: the printed error $printed is not the library's ($measured against PyTorch)"; exit 1; }

# ILSA: the printed Jaccard index is the library's kept set against fp32's.
"$etac" compile ilsa/model.onnx -o bf16-ilsa --name tiny_ilsa --precision bf16 --ilsa layer=2,prune=0.35 \
  --ilsa-kept-outputs --check-accuracy ilsa/inputs 2>/dev/null >check-ilsa.txt
cat check-ilsa.txt
jprinted=$(sed -n 's/^  ilsa_kept_layer2: kept-set Jaccard index \([^ ]*\) .*/\1/p' check-ilsa.txt)
grep -q "^check-accuracy: max relative error .* (trajectory); ILSA kept-set Jaccard $jprinted$" check-ilsa.txt ||
  { echo "FAIL: no ILSA summary line"; exit 1; }
build bf16-ilsa
run bf16-ilsa-build/tiny_ilsa_run ilsa got-ilsa
"$py" - ilsa/reference/ilsa_kept_layer2.npy got-ilsa/ilsa_kept_layer2.npy "$jprinted" <<'PYEOF'
import sys
import numpy as np
ref, got = np.atleast_2d(np.load(sys.argv[1])), np.atleast_2d(np.load(sys.argv[2]))
js = [len(set(a.tolist()) & set(b.tolist())) / len(set(a.tolist()) | set(b.tolist())) for a, b in zip(ref, got)]
print(f"Jaccard against PyTorch's kept set: {min(js):.3f}, printed {sys.argv[3]}")
sys.exit(0 if f"{min(js):.3f}" == sys.argv[3] and min(js) >= 0.9 else 1)
PYEOF
echo "check_accuracy: all ok"
