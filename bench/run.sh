#!/usr/bin/env bash
# The benchmark: etac's generated library (dense, --ilsa layer=4 at 35 % and
# 85 %) against ONNX Runtime and PyTorch eager on the same `bench` export,
# same inputs, same thread count, on this machine; prints a Markdown table
# (median latency, ratio to ONNX Runtime, peak RSS). Not a test: run it by
# hand on a quiet machine.
# usage: bench/run.sh [--threads K] [--repeat N] [--config bench]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
threads=$(nproc) repeat=10 config=bench
while [ $# -gt 0 ]; do
  case $1 in
    --threads) threads=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --config) config=$2; shift 2 ;;
    *) echo "bench/run.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
py=/usr/bin/python3
build=${ETAC_BUILD_DIR:-$repo/build}
work=${ETAC_BENCH_DIR:-$repo/models-out/bench-run}
etac=$build/bin/etac
mkdir -p "$work"
[ -x "$etac" ] || bash "$repo/scripts/build.sh" >&2
if [ ! -d "$repo/bench/node_modules/onnxruntime-node" ]; then
  (cd "$repo/bench" && npm install --ignore-scripts --no-audit --no-fund --no-save onnxruntime-node >&2)
fi
model=$work/$config
[ -f "$model/model.onnx" ] || "$py" "$repo/models/export.py" --config "$config" -o "$model" >&2
inputs=(--input "images=$model/inputs/images.npy" --input "text_ids=$model/inputs/text_ids.npy")

field() { sed -n "s/^$1: //p"; }
rss() { sed -n 's/^maxrss_kb: //p' | awk '{printf "%.0f", $1 / 1024}'; }
rows=()
run_etac() {  # name, extra compile flags...
  local name=$1; shift
  local out=$work/etac-$name
  if [ ! -x "$out-build/${name}_run" ]; then
    "$etac" compile "$model/model.onnx" -o "$out" --name "$name" --force "$@" >&2
    cmake -S "$out" -B "$out-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
    ninja -C "$out-build" >/dev/null
  fi
  local log
  log=$(/usr/bin/time -f "maxrss_kb: %M" "$out-build/${name}_run" "${inputs[@]}" --output-dir "$work/got-$name" \
        --repeat "$repeat" --threads "$threads" 2>&1)
  rows+=("etac $* |$(echo "$log" | field median_ms)|$(echo "$log" | rss)")
}
ort=$(NODE_PATH="$repo/bench/node_modules" /usr/bin/time -f "maxrss_kb: %M" node "$repo/bench/ort_run.js" \
      "$model/model.onnx" "${inputs[@]}" --output-dir "$work/got-ort" --repeat "$repeat" --threads "$threads" 2>&1)
ort_ms=$(echo "$ort" | field median_ms)
rows+=("ONNX Runtime $(echo "$ort" | field ort_version) |$ort_ms|$(echo "$ort" | rss)")
torch=$(/usr/bin/time -f "maxrss_kb: %M" "$py" "$repo/bench/torch_run.py" --config "$config" --inputs "$model/inputs" \
        --threads "$threads" --repeat "$repeat" 2>&1)
rows+=("PyTorch eager $(echo "$torch" | field torch_version) |$(echo "$torch" | field median_ms)|$(echo "$torch" | rss)")
run_etac dense
run_etac ilsa35 --ilsa layer=4,prune=0.35
run_etac ilsa85 --ilsa layer=4,prune=0.85
"$py" "$repo/tests/e2e/compare_npy.py" "$work/got-ort" "$work/got-dense" --tol 1e-3 --only trajectory >&2

echo "$config on $(nproc) cores ($(lscpu | sed -n 's/^Model name: *//p')), $threads threads, median of $repeat runs:"
echo
echo "| runtime | median ms | ONNX Runtime / this | peak RSS MiB |"
echo "|---|---:|---:|---:|"
for r in "${rows[@]}"; do
  IFS='|' read -r name ms mem <<<"$r"
  ratio=$(awk -v a="$ort_ms" -v b="$ms" 'BEGIN { printf "%.2f", a / b }')
  echo "| $name | $ms | ${ratio}x | $mem |"
done
