#!/usr/bin/env bash
# What the benchmark needs beyond scripts/install-deps.sh (which builds and
# tests etac): Node.js and onnxruntime-node for ONNX Runtime, GNU time for
# peak RSS, matplotlib for the plot. Not part of CI. Idempotent.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
# By command, not by package: some nodejs builds bring npm themselves and
# conflict with Debian's npm package.
missing=()
command -v node >/dev/null || missing+=(nodejs)
command -v npm >/dev/null || missing+=(npm)
[ -x /usr/bin/time ] || missing+=(time)
/usr/bin/python3 -c 'import matplotlib' 2>/dev/null || missing+=(python3-matplotlib)
if [ ${#missing[@]} -gt 0 ]; then
  echo "bench/setup.sh: installing ${missing[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
# onnxruntime-node bundles the CPU runtime; its install script only fetches
# GPU add-ons, hence --ignore-scripts. Kept in bench/node_modules (gitignored).
if [ ! -d "$here/node_modules/onnxruntime-node" ]; then
  (cd "$here" && npm install --ignore-scripts --no-audit --no-fund --no-save onnxruntime-node)
fi
