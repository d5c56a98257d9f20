#!/usr/bin/env bash
# The end-to-end gain of `etac tune` over the default schedules: tunes the
# model's kernels (etac tune, --budget-seconds), compiles the model twice
# (defaults, and --schedules with the tuned database), and times the two
# generated runners in alternating rounds, so both see the same machine
# load: each round gives each runner 2 warm-ups and the median of --repeat
# runs. The tuned library's outputs are checked against the default one's
# (every output, 1e-6) before anything is reported. Prints a Markdown table
# and writes it to RESULTS/tune.md (and, for bench at the default budget, to
# bench/TUNE.md, committed). Not a test: run it on a quiet machine.
# usage: bench/tune.sh [--model DIR] [--config bench] [--budget-seconds N] [--threads K]
#                      [--repeat N] [--rounds R] [--results DIR]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
py=/usr/bin/python3
build=${ETAC_BUILD_DIR:-$repo/build}
work=${ETAC_BENCH_DIR:-$repo/models-out/bench-run}
results=${ETAC_BENCH_RESULTS:-$repo/bench/results}
etac=$build/bin/etac
config=bench model="" budget=600 threads=$(nproc) repeat=6 rounds=3
while [ $# -gt 0 ]; do
  case $1 in
    --model) model=$2; shift 2 ;;
    --config) config=$2; shift 2 ;;
    --budget-seconds) budget=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --results) results=$2; shift 2 ;;
    *) echo "bench/tune.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -x "$etac" ] || bash "$repo/scripts/build.sh" >&2
[ -n "$model" ] || model=$work/$config
[ -f "$model/model.onnx" ] || "$py" "$repo/models/export.py" --config "$config" -o "$model" >&2
mkdir -p "$results"
text_len=$("$py" -c 'import sys, numpy; print(numpy.load(sys.argv[1]).shape[1])' "$model/inputs/text_ids.npy")
db=$work/$config-schedules.json

echo "bench/tune.sh: etac tune (budget $budget s)" >&2
"$etac" tune "$model/model.onnx" -o "$db" --budget-seconds "$budget" --dim "text_len=$text_len" >&2

runner() {  # name, compile flags...
  local name=$1 out=$work/$config-tune-$1
  shift
  "$etac" compile "$model/model.onnx" -o "$out" --name "$name" --force "$@" >&2
  rm -rf "$out-build"
  cmake -S "$out" -B "$out-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  ninja -C "$out-build" >/dev/null
  echo "$out-build/${name}_run"
}
default=$(runner tdefault)
tuned=$(runner ttuned --schedules "$db")
inputs=(--input "images=$model/inputs/images.npy" --input "text_ids=$model/inputs/text_ids.npy")
median_of() {  # runner, output dir
  "$1" "${inputs[@]}" --warmup 2 --repeat "$repeat" --threads "$threads" --output-dir "$2" |
    sed -n 's/^median_ms: //p'
}

# The table is written beside its final place and moved there only once the
# outputs are checked: a failed check reports nothing.
table=$results/tune.md.partial
cpu=$(lscpu | sed -n 's/^Model name: *//p')
tried=$("$py" -c 'import json, sys; d = json.load(open(sys.argv[1])); print(len(d["kernels"]), d["kernels_in_model"])' "$db")
{
  echo "etac tune on $config ($(nproc) cores, $cpu), $threads threads, budget $budget s;" \
    "kernels tuned / in the model: ${tried/ / \/ }; each round: 2 warm-ups, then the median of $repeat runs"
  echo
  echo "| round | default ms | tuned ms | default / tuned |"
  echo "|---:|---:|---:|---:|"
} >"$table"
gains=()
for r in $(seq 1 "$rounds"); do
  if [ $((r % 2)) = 1 ]; then  # the order alternates too: neither always runs first
    d=$(median_of "$default" "$work/got-$config-tdefault")
    t=$(median_of "$tuned" "$work/got-$config-ttuned")
  else
    t=$(median_of "$tuned" "$work/got-$config-ttuned")
    d=$(median_of "$default" "$work/got-$config-tdefault")
  fi
  g=$(awk -v d="$d" -v t="$t" 'BEGIN { printf "%.3f", d / t }')
  gains+=("$g")
  echo "| $r | $d | $t | ${g}x |" >>"$table"
done
# Knobs change loop structure only, never the arithmetic: 1e-6.
if ! "$py" "$repo/tests/e2e/compare_npy.py" "$work/got-$config-tdefault" "$work/got-$config-ttuned" --tol 1e-6 \
  --every-output >"$work/tune-check.txt" 2>&1; then
  cat "$work/tune-check.txt" >&2
  rm -f "$table"
  echo "bench/tune.sh: the tuned library's outputs differ from the default one's; nothing is reported" >&2
  exit 1
fi
median=$(printf '%s\n' "${gains[@]}" | sort -n |
  awk '{ v[NR] = $1 } END { printf "%.3f", NR % 2 ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }')
{
  echo
  echo "Median gain of the tuned schedules over the defaults: ${median}x. Outputs checked (tuned vs default, 1e-6):"
  echo
  echo '```'
  cat "$work/tune-check.txt"
  echo '```'
} >>"$table"
mv "$table" "$results/tune.md"
cat "$results/tune.md"
# The published record, as bench/run.sh writes bench/RESULTS.md: only a run
# on bench with the default budget and at least 3 rounds.
if [ "$config" = bench ] && [ "$budget" = 600 ] && [ "$rounds" -ge 3 ]; then
  features=$(grep -m1 -o -w -E 'avx2|avx512f|avx512_bf16|avx512_fp16|amx_bf16|amx_tile|asimd|bf16' /proc/cpuinfo |
    sort -u | tr '\n' ' ' | sed 's/ $//')
  { echo "# bench/TUNE.md"
    echo
    echo "Written by \`bash bench/tune.sh\` on $(date -u +%Y-%m-%d) (UTC) at $(git -C "$repo" rev-parse --short HEAD):" \
      "$cpu, $(nproc) cores, features: $features. Do not edit: rerun the script."
    echo
    cat "$results/tune.md"; } >"$repo/bench/TUNE.md"
  echo "bench/tune.sh: wrote bench/TUNE.md" >&2
fi
