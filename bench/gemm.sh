#!/usr/bin/env bash
# The GEMM microbenchmark: etac's Linear kernel (JIT from the kernel library,
# weights packed as in a compiled model) against OpenBLAS sgemm at the
# Linear shapes of the `bench` model, with the machine's peak GFLOP/s and,
# given the model and its measured latency, the whole model's GFLOP/s.
# Not a test: run it on a quiet machine.
# usage: bench/gemm.sh [--threads K] [--repeat N] [--shapes "[Bx]M,K,N swiglu:M,K,F ..."]
#                      [--model MODEL.onnx --model-ms MS [--dim text_len=64]]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}
threads=$(nproc) repeat=10 model="" model_ms="" dims=()
# sgemm 2048^3 first (the machine's GEMM rate the whole model is compared
# with below), then bench's largest Linear shapes at text_len=64 (M = rows, from the kernel
# keys in manifest.json): the ViT over 18 images x 256 patches (q/k/v/out,
# MLP up, MLP down; BxM: x is [18, 256, K] as in the model, whose kernel tiles
# the rows per image; the TFM over 1536 x 3 frames has the same products
# over 4608 rows, tiled flat as 3 frames are fewer than a tile), the
# adapter over 384 visual tokens, the LLM over 448 tokens (q/k/v/o; SwiGLU's
# gate and up, and down, are the same products inside one kernel; the last
# shape times that whole kernel against three sgemm and the SiLU product);
# then the attention of the ViT (18 images x 256 patches, 4 heads of 64) and
# of the LLM (448 tokens, 16 heads of 64, causal; without RoPE here) against
# per-head sgemm + softmax + sgemm.
shapes="2048,2048,2048 18x256,256,256 18x256,256,1024 18x256,1024,256 384,1024,1024 448,1024,1024 448,1024,2816 448,2816,1024
        swiglu:448,1024,2816 attn:18,256,4,64 attn:1,448,16,64,causal"
while [ $# -gt 0 ]; do
  case $1 in
    --threads) threads=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --shapes) shapes=$2; shift 2 ;;
    --model) model=$2; shift 2 ;;
    --model-ms) model_ms=$2; shift 2 ;;
    --dim) dims+=(--dim "$2"); shift 2 ;;
    *) echo "bench/gemm.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -f "$build/build.ninja" ] || { echo "bench/gemm.sh: no build in $build (run scripts/build.sh)" >&2; exit 1; }
ninja -C "$build" etac_gemm_bench >&2

# Peak: measured, not derived from a clock (a VM may report its base clock,
# not the one it runs at): independent FMA chains on every thread, the best
# of 20 runs (etac_gemm_bench --peak).
peak=$("$build/bench/gemm/etac_gemm_bench" --threads "$threads" --repeat 20 --peak | sed -n 's/^peak //p')
[ -n "$peak" ] || { echo "bench/gemm.sh: etac_gemm_bench --peak printed no peak" >&2; exit 1; }
echo "$(lscpu | sed -n 's/^Model name: *//p'), $threads threads; peak $peak GFLOP/s" \
     "(f32 FMA chains on $threads threads, measured by etac_gemm_bench --peak); median of $repeat runs:"
echo
# One untimed pass over the shapes first: run right after bench/run.sh's
# model runs (ONNX Runtime and PyTorch free hundreds of MiB), the first rows
# of the table ran at half speed, etac and OpenBLAS alike (twice on the Zen
# 5 host: 18x256x256 at 219-221 GFLOP/s, 422-427 alone), and only those.
# shellcheck disable=SC2086
"$build/bench/gemm/etac_gemm_bench" --threads "$threads" --repeat 2 $shapes >/dev/null
# shellcheck disable=SC2086
table=$("$build/bench/gemm/etac_gemm_bench" --threads "$threads" --repeat "$repeat" $shapes) || { echo "$table"; exit 1; }
echo "$table"
# OpenBLAS's median GFLOP/s at 2048^3 in this table (empty if --shapes left it out).
blas2048=$(echo "$table" | awk -F'|' '{ for (i = 2; i <= 4; i++) gsub(/ /, "", $i) }
  $2 == "2048" && $3 == "2048" && $4 == "2048" { split($8, a, "("); gsub(/ /, "", a[1]); print a[1] }')

if [ -n "$model" ]; then
  [ -n "$model_ms" ] || { echo "bench/gemm.sh: --model needs --model-ms (the measured latency)" >&2; exit 2; }
  flops=$("$build/bin/etac" analyze "$model" --json "${dims[@]}" | /usr/bin/python3 -c \
          'import json, sys; print(json.load(sys.stdin)["configs"][0]["flops"])')
  awk -v f="$flops" -v ms="$model_ms" -v p="$peak" -v b="$blas2048" 'BEGIN {
    g = f / ms / 1e6
    printf "\nwhole model: %.2f GFLOP in %.1f ms = %.1f GFLOP/s, %.0f%% of the %.1f GFLOP/s peak", f / 1e9, ms, g, 100 * g / p, p
    if (b != "") printf "; %.2fx OpenBLAS sgemm 2048^3 (%.1f GFLOP/s in the table)", g / b, b
    printf "\n" }'
fi
