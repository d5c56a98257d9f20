#!/usr/bin/env bash
# The trajectory scorer (paper §III-D, models/eta_vla.py TrajectoryScorer):
# tiny exported with --scorer (64 candidates plus the decoder's trajectory)
# at text lengths 24 and 41, dense and with ILSA (layer=2,prune=0.35); etac
# imports, fuses (its cross-attention layer becomes a decoder.layer block) and
# compiles it; every output of the SAME library (refined trajectory, decoder
# trajectory, scores, sub-scores) is within 1e-4 of PyTorch and the chosen
# candidate index is identical. The reference's best score must beat the
# runner-up by more than the tolerance, so that an identical index means
# something.
# usage: compile_scorer.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

for t in 24 41; do
  export_model "sc-t$t" --config tiny --scorer --text-len "$t"
  export_model "ilsa-t$t" --config tiny --scorer --text-len "$t" --ilsa layer=2,prune=0.35
done
for d in sc-t24 sc-t41 ilsa-t24 ilsa-t41; do
  "$py" - "$d/reference" <<'PY'
import sys
import numpy as np
s = np.sort(np.load(sys.argv[1] + "/scores.npy")[0])[::-1]
c = int(np.load(sys.argv[1] + "/chosen.npy")[0])
print(f"{sys.argv[1]}: chosen {c}, best score {s[0]:.6f}, runner-up {s[1]:.6f}")
if not (s[0] - s[1]) / s[0] > 1e-3:
    sys.exit(f"{sys.argv[1]}: the best score does not stand out (margin {(s[0] - s[1]) / s[0]:.2e})")
PY
done

run() {  # run LIB_RUNNER EXPORT OUT
  local inputs=()
  for f in "$2"/inputs/*.npy; do inputs+=(--input "$(basename "$f" .npy)=$f"); done
  "$1" "${inputs[@]}" --output-dir "$3" --repeat 1 >/dev/null
}

"$etac" compile sc-t24/model.onnx -o out --name tiny_scorer
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null
for t in 24 41; do
  run build/tiny_scorer_run "sc-t$t" "got-t$t"
  echo "tiny + scorer compiled, text_len=$t:"
  "$py" "$here/compare_npy.py" "sc-t$t/reference" "got-t$t" --tol 1e-4 --every-output
done

"$etac" compile ilsa-t24/model.onnx -o out-ilsa --name tiny_scorer_ilsa --ilsa layer=2,prune=0.35 --ilsa-kept-outputs
cmake -S out-ilsa -B build-ilsa -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build-ilsa >/dev/null
for t in 24 41; do
  run build-ilsa/tiny_scorer_ilsa_run "ilsa-t$t" "got-ilsa-t$t"
  echo "tiny + scorer compiled with ILSA layer=2,prune=0.35, text_len=$t:"
  "$py" "$here/compare_npy.py" "ilsa-t$t/reference" "got-ilsa-t$t" --tol 1e-4 --every-output
done
echo "compile_scorer: all ok"
