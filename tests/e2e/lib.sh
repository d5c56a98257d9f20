# shellcheck shell=bash
# The prelude of the end-to-end scripts (tests/e2e/*.sh), sourced after
# their `set -euo pipefail`:
#   source "$(dirname "$0")/lib.sh"
# It sets
#   here   this folder (compare_npy.py, the test programs' projects);
#   repo   the checkout;
#   py     the Python with torch, onnx and numpy (Debian's);
# and defines
#   fresh_work DIR               empties DIR (made if missing) and enters it;
#   export_model DIR ARGS...     models/export.py ARGS -o DIR, its output in
#                                DIR.log, shown (and exit 1) if it fails;
#   make_ticks EXPORT DIR N SEED N distinct random frames DIR/tick_NNN.npy,
#                                each one tick of EXPORT's images input
#                                ([1, 1, cameras, 3, H, W]), from SEED.
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../.." && pwd)
py=/usr/bin/python3

fresh_work() {
  rm -rf "$1"
  mkdir -p "$1"
  cd "$1"
}

export_model() {
  local dir=$1
  shift
  mkdir -p "$(dirname "$dir")"
  if ! "$py" "$repo/models/export.py" "$@" -o "$dir" >"$dir.log" 2>&1; then
    cat "$dir.log"
    echo "FAIL: models/export.py $* -o $dir"
    exit 1
  fi
}

make_ticks() {
  "$py" - "$@" <<'PY'
import os, sys
import numpy as np
exp, out, n, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
shape = np.load(os.path.join(exp, "inputs", "images.npy")).shape
os.makedirs(out)
rng = np.random.default_rng(seed)
for t in range(n):
    np.save(os.path.join(out, f"tick_{t:03d}.npy"), rng.standard_normal((1, 1) + shape[2:]).astype(np.float32))
PY
}
