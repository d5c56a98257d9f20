#!/usr/bin/env bash
# The benchmark: etac's generated library against ONNX Runtime and PyTorch
# eager on the same export, same inputs, same thread count, on this machine.
# etac and PyTorch run dense and with ILSA at each layer of --layers over the
# prune rates of --prunes; ONNX Runtime runs the dense ONNX file (it has no
# ILSA). Every runtime gets the same warm-up (2 untimed runs) and the same
# median (the mean of the two middle values for an even count), and every
# row's output is checked against its reference in the same run (checks.txt;
# a mismatch stops the run before anything is reported). Beside each peak RSS
# stands the runtime's idle baseline: the same process with its library
# loaded and no model. Each ILSA row shows its FLOPs bound on the speedup
# over etac dense (`etac analyze`) against the measured one.
#
# Writes to RESULTS (default bench/results/, gitignored): results.md,
# latency_vs_prune.png, results.tsv (the raw numbers), checks.txt, and
# prints results.md. A full run (not --smoke, the default sweep) also writes
# bench/RESULTS.md: results.md under a line naming the date, the CPU model
# and its vector features, which the README links verbatim. Not a test: run
# it by hand on a quiet machine. Setup (Debian packages, onnxruntime-node
# from npm): bench/setup.sh, which this script runs first.
#
# usage: bench/run.sh [--threads K] [--repeat N] [--rounds R] [--config bench] [--model DIR]
#                     [--layers "2 4"] [--prunes "0.35 0.6 0.85"] [--no-torch]
#                     [--results DIR] [--smoke] [--prepare]
#   --model DIR  an existing export of --config (models/export.py) instead of exporting one
#   --prepare    export and compile everything a run needs, then stop (nothing is timed):
#                compiling can share the machine, the timed run that follows cannot
#   --rounds R   ONNX Runtime and etac take turns R times (default 3); each row: the median of its rounds
#   --no-torch   PyTorch is not timed (it still gives the ILSA rows' reference outputs)
#   --smoke      a few seconds once compiled: tiny, ONNX Runtime + etac dense, 1 run each
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
threads=$(nproc) repeat=10 rounds="" warmup=2 config=bench model="" layers="2 4" prunes="0.35 0.6 0.85" torch=1 smoke=0
prepare=0
default_sweep="$layers|$prunes"
results=${ETAC_BENCH_RESULTS:-$repo/bench/results}
while [ $# -gt 0 ]; do
  case $1 in
    --threads) threads=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --config) config=$2; shift 2 ;;
    --model) model=$2; shift 2 ;;
    --layers) layers=$2; shift 2 ;;
    --layer) layers=$2; shift 2 ;;  # one layer, as before
    --prunes) prunes=$2; shift 2 ;;
    --no-torch) torch=0; shift ;;
    --results) results=$2; shift 2 ;;
    --smoke) smoke=1; shift ;;
    --prepare) prepare=1; shift ;;
    *) echo "bench/run.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [ $smoke = 1 ]; then
  rounds=${rounds:-1}
  config=tiny repeat=1 warmup=0 prunes="" torch=0 results=$results/smoke
fi
rounds=${rounds:-3}
[[ $rounds =~ ^[1-9][0-9]*$ ]] || { echo "bench/run.sh: --rounds $rounds: expected a positive count" >&2; exit 2; }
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
text_len=$("$py" -c 'import sys, numpy; print(numpy.load(sys.argv[1]).shape[1])' "$model/inputs/text_ids.npy")

# The configurations: "dense", then "layer=L,prune=P" for each of the sweep.
configs=(dense)
for l in $layers; do
  for p in $prunes; do configs+=("layer=$l,prune=$p"); done
done
slug() { [ "$1" = dense ] && echo dense || echo "$1" | tr -d '.' | sed 's/layer=/l/; s/,prune=/_p/'; }

# One measurement: runs CMD under GNU time, whose report goes to a file of its
# own (-o): mixed into the command's output it could be confused with it.
# Appends "runtime<TAB>config<TAB>median_ms<TAB>peak_rss_mib" to results.tsv.
tsv=$results/results.tsv
[ $prepare = 1 ] || : >"$tsv"  # --prepare keeps the last run's results
measure() {  # runtime-label, config, command...
  local label=$1 cfg=$2
  shift 2
  local log=$results/log-${label// /_}-$(slug "$cfg").txt rssfile
  rssfile=$(mktemp)
  if ! /usr/bin/time -o "$rssfile" -f "%M" "$@" >"$log" 2>&1; then
    echo "bench/run.sh: $label ($cfg) failed:" >&2
    tail -n 20 "$log" >&2
    rm -f "$rssfile"
    exit 1
  fi
  local ms mib
  ms=$(sed -n 's/^median_ms: //p' "$log" | tail -n 1)
  mib=$(awk '{ v = $1 } END { printf "%.0f", v / 1024 }' "$rssfile")
  rm -f "$rssfile"
  [ -n "$ms" ] || { echo "bench/run.sh: $label printed no median_ms (log: $log)" >&2; exit 1; }
  printf '%s\t%s\t%s\t%s\n' "$label" "$cfg" "$ms" "$mib" >>"$tsv"
  echo "bench: $label, $cfg: $ms ms, peak RSS $mib MiB" >&2
}

# A runtime's idle baseline: the peak RSS of CMD, a process of that runtime
# with its library loaded and no model (its exit status does not matter).
baselines=$results/baselines.tsv
[ $prepare = 1 ] || : >"$baselines"
baseline() {  # runtime-label, command...
  local label=$1 rssfile
  shift
  rssfile=$(mktemp)
  /usr/bin/time -o "$rssfile" -f "%M" "$@" >/dev/null 2>&1 || true
  printf '%s\t%s\n' "$label" "$(awk '/^[0-9]+$/ { v = $1 } END { printf "%.0f", v / 1024 }' "$rssfile")" \
    >>"$baselines"
  rm -f "$rssfile"
}

# etac: compile once per configuration and keep it in WORK; it is compiled
# again when the model, the flags or the etac binary differ from last time
# (the stamp file), then run the generated runner.
etac_run=()
build_etac() {  # config [bf16]
  local cfg=$1 name flags=()
  name=$(slug "$cfg")
  [ "$cfg" = dense ] || flags=(--ilsa "$cfg" --ilsa-kept-outputs)
  if [ "${2:-}" = bf16 ]; then
    name=${name}_bf16
    flags+=(--precision bf16)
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
  etac_run=("$out-build/${name}_run")
}

if [ $prepare = 1 ]; then
  for cfg in "${configs[@]}"; do build_etac "$cfg"; done
  [ $smoke = 1 ] || build_etac dense bf16
  echo "bench: prepared ${#configs[@]} etac configurations (and dense bf16) in $work; now run the same command without --prepare" >&2
  exit 0
fi

ort_version=$(node -p "require('$repo/bench/node_modules/onnxruntime-node/package.json').version")
export NODE_PATH="$repo/bench/node_modules"
baseline "ONNX Runtime" node -e "require('onnxruntime-node')"
torch_version=$("$py" -c 'import torch; print(torch.__version__)')
for cfg in "${configs[@]}"; do
  ilsa=()
  [ "$cfg" = dense ] || ilsa=(--ilsa "$cfg")
  torch_run=("$py" "$repo/bench/torch_run.py" --config "$config" --inputs "$model/inputs" --threads "$threads"
    --output-dir "$work/got-$config-torch-$(slug "$cfg")" "${ilsa[@]}")
  if [ $torch = 1 ]; then
    measure "PyTorch eager" "$cfg" "${torch_run[@]}" --warmup "$warmup" --repeat "$repeat"
  elif [ "$cfg" != dense ]; then  # not timed: the reference the etac ILSA row is checked against
    "${torch_run[@]}" --warmup 0 --repeat 1 >/dev/null
  fi
done
[ $torch = 1 ] && baseline "PyTorch eager" "$py" -c "import sys; sys.path.insert(0, '$repo/models'); import torch, eta_vla"
# ONNX Runtime and etac (every configuration, and bf16) take turns, --rounds
# times: the VM's speed drifts over minutes (ONNX Runtime's median moved
# 408-466 ms between runs on the Zen 5 host), so that each sees the same
# drift, and report.py gives each row the median of its rounds' medians.
for round in $(seq "$rounds"); do
  [ "$rounds" = 1 ] || echo "bench: round $round of $rounds" >&2
  measure "ONNX Runtime" dense node "$repo/bench/ort_run.js" "$model/model.onnx" \
    "${inputs[@]}" --output-dir "$work/got-$config-ort" --warmup "$warmup" --repeat "$repeat" --threads "$threads"
  for cfg in "${configs[@]}"; do
    build_etac "$cfg"
    measure etac "$cfg" "${etac_run[@]}" "${inputs[@]}" --output-dir "$work/got-$config-etac-$(slug "$cfg")" \
      --warmup "$warmup" --repeat "$repeat" --threads "$threads"
  done
  # etac with bf16 products (--precision bf16), dense, against the same fp32 runtimes.
  if [ $smoke = 0 ]; then
    build_etac dense bf16
    measure "etac bf16" dense "${etac_run[@]}" "${inputs[@]}" --output-dir "$work/got-$config-etac-dense_bf16" \
      --warmup "$warmup" --repeat "$repeat" --threads "$threads"
  fi
done
build_etac dense
baseline etac "${etac_run[@]}"  # the library linked, no input: exits before constructing a model
if [ $smoke = 0 ]; then
  build_etac dense bf16
  baseline "etac bf16" "${etac_run[@]}"
fi

# Every row's output, checked in this run (max |got - ref| / max |ref|):
# etac dense against ONNX Runtime (every output), PyTorch dense against ONNX
# Runtime, each etac ILSA row against PyTorch's ILSA reference of the same
# spec (the trajectory, and the kept sets identical).
checks=$results/checks.txt
: >"$checks"
check() {  # what, compare_npy arguments...
  local what=$1
  shift
  if ! "$py" "$repo/tests/e2e/compare_npy.py" "$@" >"$checks.tmp" 2>&1; then
    cat "$checks.tmp" >&2
    echo "bench/run.sh: $what: outputs differ; no results are reported" >&2
    exit 1
  fi
  { echo "$what:"; sed 's/^/  /' "$checks.tmp"; } >>"$checks"
}
check "etac dense vs ONNX Runtime" "$work/got-$config-ort" "$work/got-$config-etac-dense" --tol 1e-3 --every-output
# bf16 against fp32: the trajectory within issue 16's 2e-2 (docs/precision.md).
[ $smoke = 1 ] || check "etac bf16 dense vs ONNX Runtime (fp32)" "$work/got-$config-ort" \
  "$work/got-$config-etac-dense_bf16" --tol 2e-2 --only trajectory
if [ $torch = 1 ]; then
  check "PyTorch dense vs ONNX Runtime" "$work/got-$config-ort" "$work/got-$config-torch-dense" \
    --tol 1e-3 --only trajectory
fi
for cfg in "${configs[@]:1}"; do
  check "etac ILSA $cfg vs PyTorch ILSA" "$work/got-$config-torch-$(slug "$cfg")" \
    "$work/got-$config-etac-$(slug "$cfg")" --tol 1e-3 --every-output
done
rm -f "$checks.tmp"

# The FLOPs bound of each ILSA configuration on the speedup over dense:
# dense FLOPs / its FLOPs, from etac analyze at the export's text length.
bounds=$results/bounds.tsv
: >"$bounds"
if [ ${#configs[@]} -gt 1 ]; then
  analyze=()
  for cfg in "${configs[@]:1}"; do analyze+=(--sweep "$cfg"); done
  "$etac" analyze "$model/model.onnx" --dim "text_len=$text_len" "${analyze[@]}" --json |
    "$py" -c 'import json, sys
c = json.load(sys.stdin)["configs"]
for x in c[1:]: print(x["name"] + "\t" + format(c[0]["flops"] / x["flops"], ".4f"))' >"$bounds"
fi

cpu=$(lscpu | sed -n 's/^Model name: *//p')
features=$(grep -m1 -o -w -E 'avx2|avx512f|avx512_bf16|avx512_fp16|amx_bf16|amx_tile|asimd|bf16' /proc/cpuinfo |
  sort -u | tr '\n' ' ' | sed 's/ $//')
"$py" "$repo/bench/report.py" "$tsv" --out "$results" --bounds "$bounds" --baselines "$baselines" \
  --title "$config on $(nproc) cores ($cpu), $threads threads, $warmup warm-up runs then the median of $repeat$([ "$rounds" = 1 ] || echo ", ONNX Runtime and etac in $rounds alternating rounds (each row: the median of its rounds' medians)")" \
  --checks "$checks" --versions "ONNX Runtime=$ort_version" "PyTorch eager=$torch_version"

# ---- hook: GEMM microbenchmark ------------------------------------------------
# bench/gemm.sh (etac's Linear kernel vs OpenBLAS sgemm at the model's shapes,
# and the whole model's GFLOP/s from etac dense's latency) is another script's
# job; when it exists it is called with the thread count, the model, etac
# dense's median and the export's text length, and its stdout (Markdown) is
# appended to results.md and printed. A failure there is reported but does
# not lose the results above.
if [ $smoke = 0 ] && [ -f "$repo/bench/gemm.sh" ]; then
  dense_ms=$(awk -F '\t' '$1 == "etac" && $2 == "dense" { print $3 }' "$results/medians.tsv")
  gemm_args=(--threads "$threads" --model "$model/model.onnx" --model-ms "$dense_ms" --dim "text_len=$text_len")
  echo "bench: bench/gemm.sh ${gemm_args[*]}" >&2
  if gemm=$(bash "$repo/bench/gemm.sh" "${gemm_args[@]}"); then
    printf '\n%s\n' "$gemm" | tee -a "$results/results.md"
  else
    echo "bench/run.sh: bench/gemm.sh failed; results.md has no GEMM section" >&2
  fi
fi
# ---- end of hook ----------------------------------------------------------------

# The published record: only a full run of the default sweep on bench.
if [ $smoke = 0 ] && [ "$config" = bench ] && [ $torch = 1 ] && [ "$layers|$prunes" = "$default_sweep" ]; then
  { echo "# bench/RESULTS.md"
    echo
    echo "Written by \`bash bench/run.sh\` on $(date -u +%Y-%m-%d) (UTC): $cpu, $(nproc) cores," \
      "features: $features. Do not edit: rerun the script."
    echo
    cat "$results/results.md"; } >"$repo/bench/RESULTS.md"
  echo "bench: wrote bench/RESULTS.md" >&2
fi
