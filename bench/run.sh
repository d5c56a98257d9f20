#!/usr/bin/env bash
# The benchmark: etac's generated library against ONNX Runtime and PyTorch
# eager on the same export, same inputs, same thread count, on this machine.
# etac and PyTorch run dense and with ILSA at layer L over a sweep of prune
# rates; ONNX Runtime runs the dense ONNX file (it has no ILSA). Writes to
# RESULTS (default bench/results/, gitignored): results.md (median latency,
# ratios pair by pair, peak RSS), latency_vs_prune.png, results.tsv (the raw
# numbers), and prints results.md. Not a test: run it by hand on a quiet
# machine. Setup (Debian packages, onnxruntime-node from npm): bench/setup.sh,
# which this script runs first.
#
# usage: bench/run.sh [--threads K] [--repeat N] [--config bench] [--model DIR]
#                     [--layer 4] [--prunes "0.35 0.5 0.7 0.85"] [--no-torch]
#                     [--results DIR] [--smoke]
#   --model DIR  an existing export of --config (models/export.py) instead of exporting one
#   --smoke      a few seconds once compiled: tiny, ONNX Runtime + etac dense, 1 run each
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
threads=$(nproc) repeat=10 config=bench model="" layer=4 prunes="0.35 0.5 0.7 0.85" torch=1 smoke=0
results=${ETAC_BENCH_RESULTS:-$repo/bench/results}
while [ $# -gt 0 ]; do
  case $1 in
    --threads) threads=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --config) config=$2; shift 2 ;;
    --model) model=$2; shift 2 ;;
    --layer) layer=$2; shift 2 ;;
    --prunes) prunes=$2; shift 2 ;;
    --no-torch) torch=0; shift ;;
    --results) results=$2; shift 2 ;;
    --smoke) smoke=1; shift ;;
    *) echo "bench/run.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [ $smoke = 1 ]; then
  config=tiny repeat=1 prunes="" torch=0 results=$results/smoke
fi
py=/usr/bin/python3
build=${ETAC_BUILD_DIR:-$repo/build}
work=${ETAC_BENCH_DIR:-$repo/models-out/bench-run}
etac=$build/bin/etac
mkdir -p "$work" "$results"

bash "$repo/bench/setup.sh" >&2
[ -x "$etac" ] || bash "$repo/scripts/build.sh" >&2
if [ -z "$model" ]; then
  model=$work/$config
  [ -f "$model/model.onnx" ] || "$py" "$repo/models/export.py" --config "$config" -o "$model" >&2
fi
inputs=(--input "images=$model/inputs/images.npy" --input "text_ids=$model/inputs/text_ids.npy")

# One measurement: runs CMD under GNU time, whose report goes to a file of its
# own (-o): mixed into the command's output it could be confused with it.
# Appends "runtime<TAB>prune<TAB>median_ms<TAB>peak_rss_mib" to results.tsv.
tsv=$results/results.tsv
: >"$tsv"
measure() {  # runtime-label, prune, command...
  local label=$1 prune=$2
  shift 2
  local log=$results/log-${label// /_}-$prune.txt rssfile
  rssfile=$(mktemp)
  if ! /usr/bin/time -o "$rssfile" -f "%M" "$@" >"$log" 2>&1; then
    echo "bench/run.sh: $label (prune $prune) failed:" >&2
    tail -n 20 "$log" >&2
    rm -f "$rssfile"
    exit 1
  fi
  local ms mib
  ms=$(sed -n 's/^median_ms: //p' "$log" | tail -n 1)
  mib=$(awk '{ v = $1 } END { printf "%.0f", v / 1024 }' "$rssfile")
  rm -f "$rssfile"
  [ -n "$ms" ] || { echo "bench/run.sh: $label printed no median_ms (log: $log)" >&2; exit 1; }
  printf '%s\t%s\t%s\t%s\n' "$label" "$prune" "$ms" "$mib" >>"$tsv"
  echo "bench: $label, prune $prune: $ms ms, peak RSS $mib MiB" >&2
}

# etac: compile once per configuration and keep it in WORK; it is compiled
# again when the model, the flags or the etac binary differ from last time
# (the stamp file), then run the generated runner.
run_etac() {  # prune (0 = dense)
  local prune=$1 name flags=()
  if [ "$prune" = 0 ]; then
    name=dense
  else
    name=ilsa_l${layer}_p${prune//./}
    flags=(--ilsa "layer=$layer,prune=$prune")
  fi
  local out=$work/$config-etac-$name stamp
  stamp="$(realpath "$model/model.onnx") $(stat -c %Y "$model/model.onnx" "$etac" | tr '\n' ' ')${flags[*]}"
  if [ ! -x "$out-build/${name}_run" ] || [ "$(cat "$out-build/etac-stamp" 2>/dev/null)" != "$stamp" ]; then
    "$etac" compile "$model/model.onnx" -o "$out" --name "$name" --force "${flags[@]}" >&2
    rm -rf "$out-build"
    cmake -S "$out" -B "$out-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
    ninja -C "$out-build" >/dev/null
    echo "$stamp" >"$out-build/etac-stamp"
  fi
  measure etac "$prune" "$out-build/${name}_run" "${inputs[@]}" --output-dir "$work/got-$config-$name" \
    --repeat "$repeat" --threads "$threads"
}

ort_version=$(node -p "require('$repo/bench/node_modules/onnxruntime-node/package.json').version")
NODE_PATH="$repo/bench/node_modules" measure "ONNX Runtime" 0 node "$repo/bench/ort_run.js" "$model/model.onnx" \
  "${inputs[@]}" --output-dir "$work/got-$config-ort" --repeat "$repeat" --threads "$threads"
torch_version=""
if [ $torch = 1 ]; then
  torch_version=$("$py" -c 'import torch; print(torch.__version__)')
  for p in 0 $prunes; do
    ilsa=()
    [ "$p" = 0 ] || ilsa=(--ilsa "layer=$layer,prune=$p")
    measure "PyTorch eager" "$p" "$py" "$repo/bench/torch_run.py" --config "$config" --inputs "$model/inputs" \
      --threads "$threads" --repeat "$repeat" "${ilsa[@]}"
  done
fi
for p in 0 $prunes; do run_etac "$p"; done
# Same model, same inputs: etac dense must agree with ONNX Runtime.
"$py" "$repo/tests/e2e/compare_npy.py" "$work/got-$config-ort" "$work/got-$config-dense" --tol 1e-3 \
  --only trajectory >&2

cpu=$(lscpu | sed -n 's/^Model name: *//p')
"$py" "$repo/bench/report.py" "$tsv" --out "$results" --layer "$layer" \
  --title "$config on $(nproc) cores ($cpu), $threads threads, median of $repeat runs" \
  --versions "ONNX Runtime=$ort_version" "PyTorch eager=$torch_version"

# ---- hook: GEMM microbenchmark ------------------------------------------------
# bench/gemm.sh (etac's Linear kernel vs OpenBLAS sgemm at the model's shapes,
# and the whole model's GFLOP/s from etac dense's latency) is another script's
# job; when it exists it is called with the thread count, the model, etac
# dense's median and the export's text length, and its stdout (Markdown) is
# appended to results.md and printed. A failure there is reported but does
# not lose the results above.
if [ $smoke = 0 ] && [ -f "$repo/bench/gemm.sh" ]; then
  dense_ms=$(awk -F '\t' '$1 == "etac" && $2 == 0 { print $3 }' "$tsv")
  text_len=$("$py" -c 'import sys, numpy; print(numpy.load(sys.argv[1]).shape[1])' "$model/inputs/text_ids.npy")
  gemm_args=(--threads "$threads" --model "$model/model.onnx" --model-ms "$dense_ms" --dim "text_len=$text_len")
  echo "bench: bench/gemm.sh ${gemm_args[*]}" >&2
  if gemm=$(bash "$repo/bench/gemm.sh" "${gemm_args[@]}"); then
    printf '\n%s\n' "$gemm" | tee -a "$results/results.md"
  else
    echo "bench/run.sh: bench/gemm.sh failed; results.md has no GEMM section" >&2
  fi
fi
# ---- end of hook ----------------------------------------------------------------
