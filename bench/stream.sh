#!/usr/bin/env bash
# The streaming benchmark (issue 15): one `etac compile --stream` library,
# dense and with ILSA; the median push_frame + step tick over 12 ticks of
# distinct random frames against the median run() of the dense library on the
# full window, beside `etac analyze --stream`'s FLOPs ratio. run() gets 2
# warm-ups and the median of --repeat runs; ticks and runs alternate over
# --rounds so both see the same machine load. Not a test: run it on a quiet
# machine.
# usage: bench/stream.sh [--model DIR] [--threads K] [--repeat N] [--rounds R] [--ilsa SPEC]
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
py=/usr/bin/python3
build=${ETAC_BUILD_DIR:-$repo/build}
work=${ETAC_BENCH_DIR:-$repo/models-out/bench-run}
etac=$build/bin/etac
model=$work/bench threads=$(nproc) repeat=8 rounds=2 ilsa="layer=2,prune=0.85"
while [ $# -gt 0 ]; do
  case $1 in
    --model) model=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --repeat) repeat=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --ilsa) ilsa=$2; shift 2 ;;
    *) echo "bench/stream.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -x "$etac" ] || bash "$repo/scripts/build.sh" >&2
[ -f "$model/model.onnx" ] || "$py" "$repo/models/export.py" --config bench -o "$model" >&2
text_len=$("$py" -c 'import sys, numpy; print(numpy.load(sys.argv[1]).shape[1])' "$model/inputs/text_ids.npy")

# The libraries, compiled again only when the model, the flags or etac change.
lib() {  # name, flags...
  local name=$1 out=$work/stream-$1 stamp
  shift
  stamp="$(realpath "$model/model.onnx") $(stat -c %Y "$model/model.onnx" "$etac" | tr '\n' ' ')$*"
  if [ ! -x "$out-build/${name}_run" ] || [ "$(cat "$out-build/etac-stamp" 2>/dev/null)" != "$stamp" ]; then
    "$etac" compile "$model/model.onnx" -o "$out" --name "$name" --stream --force "$@" >&2
    rm -rf "$out-build"
    cmake -S "$out" -B "$out-build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
    ninja -C "$out-build" >/dev/null
    echo "$stamp" >"$out-build/etac-stamp"
  fi
  echo "$out-build/${name}_run"
}
dense=$(lib sdense)
sparse=$(lib silsa --ilsa "$ilsa")

# 12 ticks of distinct random frames, each one tick's images [1, 1, C, 3, H, W].
ticks=$work/stream-ticks
"$py" - "$model/inputs/images.npy" "$ticks" <<'EOF'
import os, sys
import numpy as np
x = np.load(sys.argv[1])
os.makedirs(sys.argv[2], exist_ok=True)
rng = np.random.default_rng(0)
for t in range(12):
    np.save(os.path.join(sys.argv[2], f"tick_{t:03d}.npy"),
            rng.standard_normal((1, 1) + x.shape[2:]).astype(np.float32))
EOF

ratio() {  # config (dense or an ILSA spec): etac analyze --stream's "tick / dense full run"
  local args=()
  [ "$1" = dense ] || args=(--ilsa "$1")
  "$etac" analyze "$model/model.onnx" --dim "text_len=$text_len" --stream "${args[@]}" 2>/dev/null |
    awk '/^tick \/ dense full run/ { print $NF }'
}
r_dense=$(ratio dense) r_ilsa=$(ratio "$ilsa")

text=(--input "text_ids=$model/inputs/text_ids.npy")
cpu=$(lscpu | sed -n 's/^Model name: *//p')
echo "bench --stream on $(nproc) cores ($cpu), $threads threads; run(): 2 warm-ups, median of $repeat; tick: median of 12"
echo
echo "| round | run() dense ms | tick dense ms | tick / run() | FLOPs ratio | tick $ilsa ms | tick / dense run() | FLOPs ratio |"
echo "|---:|---:|---:|---:|---:|---:|---:|---:|"
for r in $(seq 1 "$rounds"); do
  run_ms=$("$dense" --input "images=$model/inputs/images.npy" "${text[@]}" --warmup 2 --repeat "$repeat" \
    --threads "$threads" --output-dir "$work/stream-out-run" | sed -n 's/^median_ms: //p')
  tick_ms=$("$dense" "${text[@]}" --stream-frames "$ticks" --threads "$threads" --output-dir "$work/stream-out-dense" |
    sed -n 's/^median_tick_ms: //p')
  ilsa_ms=$("$sparse" "${text[@]}" --stream-frames "$ticks" --threads "$threads" --output-dir "$work/stream-out-ilsa" |
    sed -n 's/^median_tick_ms: //p')
  "$py" -c 'import sys
r, t, i, rd, ri, n = sys.argv[1:]
r, t, i = float(r), float(t), float(i)
print(f"| {n} | {r:.1f} | {t:.1f} | {t / r:.3f} | {rd} | {i:.1f} | {i / r:.3f} | {ri} |")' \
    "$run_ms" "$tick_ms" "$ilsa_ms" "$r_dense" "$r_ilsa" "$r"
done

# The last tick's outputs against run() on the same window (ticks 9, 10, 11,
# oldest first), dense and ILSA: the streamed path computes the same model.
"$py" -c 'import os, sys
import numpy as np
np.save(sys.argv[2], np.concatenate([np.load(os.path.join(sys.argv[1], f"tick_{t:03d}.npy")) for t in (9, 10, 11)], 1))' \
  "$ticks" "$work/stream-window.npy"
echo
for lib in dense ilsa; do
  bin=$dense
  [ $lib = dense ] || bin=$sparse
  "$bin" --input "images=$work/stream-window.npy" "${text[@]}" --threads "$threads" \
    --output-dir "$work/stream-window-$lib" >/dev/null
  echo "check, $lib: the last tick against run() on its window:"
  "$py" "$repo/tests/e2e/compare_npy.py" "$work/stream-window-$lib" "$work/stream-out-$lib/tick_011" --tol 1e-6 \
    --every-output | sed 's/^/  /'
done
