#!/usr/bin/env bash
# One independently written ETA-VLA variant (models/variants/NAME.py) through
# the whole compiler, as issue 12's "Done when" asks:
#  1. `etac opt` (default pipeline) leaves no Softmax outside an Attention and
#     forms one llm.layer block per LLM layer (the export's export.json says
#     how many the model has);
#  2. `etac compile` once, build with CMake, run the SAME library on the
#     exports at text lengths 24 and 41, every output within 1e-4 of PyTorch;
#  3. compiled with ILSA at layer=2,prune=0.35,recycle=0.1 and at
#     layer=1,prune=0.6: one library each, both text lengths, the trajectory
#     within 1e-4 of the PyTorch ILSA reference and the kept-index set identical.
# The exports carry no etac.* metadata: etac sees a third-party model.
# usage: variants_compile.sh VARIANT ETAC_BINARY WORK_DIR
set -euo pipefail
variant=$1
etac=$2
work=$3/$variant-compile
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

export_variant() {  # DIR TEXT_LEN [--ilsa SPEC]
  local dir=$1 text_len=$2
  shift 2
  export_model "$dir" --variant "$variant" --text-len "$text_len" "$@"
}

run_inputs() {  # DIR -> --input NAME=FILE ...
  for f in "$1"/inputs/*.npy; do printf -- '--input\n%s=%s\n' "$(basename "$f" .npy)" "$f"; done
}

specs=("layer=2,prune=0.35,recycle=0.1" "layer=1,prune=0.6")
for t in 24 41; do
  export_variant "dense-t$t" "$t"
  export_variant "ilsa0-t$t" "$t" --ilsa "${specs[0]}"
  export_variant "ilsa1-t$t" "$t" --ilsa "${specs[1]}"
done

# 1. Fusion and block formation.
"$etac" opt dense-t24/model.onnx -o opt.etair 2>opt.log || { cat opt.log; exit 1; }
layers=$("$py" -c "import json; print(json.load(open('dense-t24/export.json'))['variant']['llm_layers'])")
softmax=$(grep -c '= Softmax(' opt.etair || true)
blocks=$(grep -c 'block = "llm.layer"' opt.etair || true)
attention=$(grep -c '= Attention(' opt.etair || true)
echo "$variant: $(tail -1 opt.log); Attention $attention, Softmax left $softmax, llm.layer blocks $blocks of $layers"
[ "$softmax" = 0 ] || { echo "FAIL: $softmax Softmax outside an Attention"; grep '= Softmax(' opt.etair; exit 1; }
[ "$blocks" = "$layers" ] || { echo "FAIL: $blocks llm.layer blocks, the model has $layers LLM layers"; exit 1; }

# 2. One dense library, two text lengths, every output.
"$etac" compile dense-t24/model.onnx -o out --name "$variant" >compile.log 2>&1 || { cat compile.log; exit 1; }
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null
for t in 24 41; do
  mapfile -t inputs < <(run_inputs "dense-t$t")
  "build/${variant}_run" "${inputs[@]}" --output-dir "got-t$t" >/dev/null
  echo "$variant compiled, text_len=$t:"
  "$py" "$here/compare_npy.py" "dense-t$t/reference" "got-t$t" --tol 1e-4 --every-output
done

# 3. ILSA: one library per setting, two text lengths, kept sets identical.
for i in 0 1; do
  spec=${specs[$i]}
  layer=${spec#layer=}
  layer=${layer%%,*}
  "$etac" compile "ilsa$i-t24/model.onnx" -o "out-ilsa$i" --name "${variant}_ilsa$i" --ilsa "$spec" \
    --ilsa-kept-outputs >"compile-ilsa$i.log" 2>&1 || { cat "compile-ilsa$i.log"; exit 1; }
  cmake -S "out-ilsa$i" -B "build-ilsa$i" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  ninja -C "build-ilsa$i" >/dev/null
  for t in 24 41; do
    mapfile -t inputs < <(run_inputs "ilsa$i-t$t")
    "build-ilsa$i/${variant}_ilsa${i}_run" "${inputs[@]}" --output-dir "got-ilsa$i-t$t" >/dev/null
    echo "$variant compiled with ILSA $spec, text_len=$t:"
    "$py" "$here/compare_npy.py" "ilsa$i-t$t/reference" "got-ilsa$i-t$t" --tol 1e-4 \
      --only trajectory "ilsa_kept_layer$layer"
  done
done
echo "variants_compile $variant: all ok"
