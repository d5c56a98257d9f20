#!/usr/bin/env bash
# The GEMM microbenchmark: etac's Linear kernel (JIT from the kernel library,
# weights packed as in a compiled model) against OpenBLAS sgemm at the
# Linear shapes of the `bench` model, with the machine's peak GFLOP/s and,
# given the model and its measured latency, the whole model's GFLOP/s.
# Not a test: run it on a quiet machine.
# usage: bench/gemm.sh [--threads K] [--repeat N] [--shapes "M,K,N swiglu:M,K,F ..."]
#                      [--model MODEL.onnx --model-ms MS [--dim text_len=64]]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
build=${ETAC_BUILD_DIR:-$repo/build}
threads=$(nproc) repeat=10 model="" model_ms="" dims=()
# bench's largest Linear shapes at text_len=64 (M = rows, from the kernel
# keys in manifest.json): the ViT over 18 images x 256 patches (q/k/v/out,
# MLP up, MLP down; the TFM over 1536 x 3 frames has the same shapes), the
# adapter over 384 visual tokens, the LLM over 448 tokens (q/k/v/o; SwiGLU's
# gate and up, and down, are the same products inside one kernel; the last
# shape times that whole kernel against three sgemm and the SiLU product);
# then the attention of the ViT (18 images x 256 patches, 4 heads of 64) and
# of the LLM (448 tokens, 16 heads of 64, causal; without RoPE here) against
# per-head sgemm + softmax + sgemm.
shapes="4608,256,256 4608,256,1024 4608,1024,256 384,1024,1024 448,1024,1024 448,1024,2816 448,2816,1024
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

# Peak: cores x FMA units per core x f32 lanes x 2 FLOPs per FMA x clock.
# Lanes from the CPU flags (AVX-512: 16, AVX2: 8); 2 FMA units per core is
# what Xeon Scalable parts with AVX-512 have (an assumption: it is not
# visible from inside a VM); clock: lscpu's max MHz, else the nominal MHz.
lanes=4
grep -qw avx2 /proc/cpuinfo && lanes=8
grep -qw avx512f /proc/cpuinfo && lanes=16
mhz=$(lscpu | sed -n 's/^CPU max MHz: *//p' | head -1)
[ -n "$mhz" ] || mhz=$(sed -n 's/^cpu MHz[^:]*: *//p' /proc/cpuinfo | head -1)
fma=2
peak=$(awk -v c="$threads" -v f="$fma" -v l="$lanes" -v m="$mhz" 'BEGIN { printf "%.1f", c * f * l * 2 * m / 1000 }')
echo "$(lscpu | sed -n 's/^Model name: *//p'), $threads threads; peak $peak GFLOP/s" \
     "= $threads cores x $fma FMA units x $lanes f32 lanes x 2 x ${mhz} MHz; median of $repeat runs:"
echo
# shellcheck disable=SC2086
"$build/bench/gemm/etac_gemm_bench" --threads "$threads" --repeat "$repeat" $shapes

if [ -n "$model" ]; then
  [ -n "$model_ms" ] || { echo "bench/gemm.sh: --model needs --model-ms (the measured latency)" >&2; exit 2; }
  flops=$("$build/bin/etac" analyze "$model" --json "${dims[@]}" | /usr/bin/python3 -c \
          'import json, sys; print(json.load(sys.stdin)["configs"][0]["flops"])')
  awk -v f="$flops" -v ms="$model_ms" -v p="$peak" 'BEGIN {
    g = f / ms / 1e6
    printf "\nwhole model: %.2f GFLOP in %.1f ms = %.1f GFLOP/s, %.0f%% of the %.1f GFLOP/s peak\n", f / 1e9, ms, g, 100 * g / p, p }'
fi
