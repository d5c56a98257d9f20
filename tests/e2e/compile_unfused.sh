#!/usr/bin/env bash
# `etac compile` of an attention graph no fusion has touched: a PyTorch
# module written the way HF-style code spells it (q/k/v projections, heads by
# view/transpose, grouped-query heads repeated by expand + reshape, a causal
# mask from triu + masked_fill, softmax in float32 with casts, batched
# MatMul), exported to ONNX at test time with a dynamic sequence length. The
# graph is compiled with no passes at all (so every MatMul, Softmax, Where,
# Expand, Trilu, Cast, ... gets its own kernel), built, run at two lengths
# from one library, and compared with PyTorch and the reference evaluator.
# usage: compile_unfused.sh ETAC_BINARY WORK_DIR
set -euo pipefail
etac=$1
work=$2
source "$(dirname "$0")/lib.sh"
fresh_work "$work"

"$py" - <<'PY'
import math, numpy as np, torch
torch.manual_seed(0)

class Attn(torch.nn.Module):
    def __init__(s, d=32, heads=4, kv_heads=2):
        super().__init__()
        s.h, s.kv, s.hd = heads, kv_heads, d // heads
        s.q_proj = torch.nn.Linear(d, heads * s.hd)
        s.k_proj = torch.nn.Linear(d, kv_heads * s.hd, bias=False)
        s.v_proj = torch.nn.Linear(d, kv_heads * s.hd, bias=False)
        s.o_proj = torch.nn.Linear(heads * s.hd, d, bias=False)

    def forward(s, x):
        b, n, _ = x.shape
        q = s.q_proj(x).view(b, n, s.h, s.hd).transpose(1, 2)
        k = s.k_proj(x).view(b, n, s.kv, s.hd).transpose(1, 2)
        v = s.v_proj(x).view(b, n, s.kv, s.hd).transpose(1, 2)
        rep = s.h // s.kv  # repeat_kv: expand + reshape
        k = k[:, :, None].expand(b, s.kv, rep, n, s.hd).reshape(b, s.h, n, s.hd)
        v = v[:, :, None].expand(b, s.kv, rep, n, s.hd).reshape(b, s.h, n, s.hd)
        scores = torch.matmul(q, k.transpose(2, 3)) / math.sqrt(s.hd)
        causal = torch.triu(torch.ones(n, n, dtype=torch.bool), diagonal=1)
        scores = scores.masked_fill(causal, float("-inf"))
        p = torch.softmax(scores.float(), dim=-1).to(q.dtype)
        y = torch.matmul(p, v).transpose(1, 2).reshape(b, n, s.h * s.hd)
        return s.o_proj(y), p.max(dim=-1).values

m = Attn().eval()
x = torch.randn(1, 7, 32)
torch.onnx.export(m, (x,), "attn.onnx", input_names=["x"], output_names=["y", "pmax"], opset_version=14,
                  dynamic_axes={"x": {1: "seq"}, "y": {1: "seq"}, "pmax": {2: "seq"}})
for n in (5, 12):
    x = torch.randn(1, n, 32)
    np.save(f"x{n}.npy", x.numpy())
    with torch.no_grad():
        y, pmax = m(x)
    import os
    os.makedirs(f"torch{n}", exist_ok=True)
    np.save(f"torch{n}/y.npy", y.numpy())
    np.save(f"torch{n}/pmax.npy", pmax.numpy())
PY

# The unfused graph: which op kinds it has (the test is only worth its name
# while they are there).
"$etac" compile attn.onnx --passes= --plan-only 2>plan.txt || { cat plan.txt; exit 1; }
"$etac" opt attn.onnx --passes= > attn.etair
for kind in MatMul Softmax Where Expand Trilu Cast; do
  grep -q "= $kind(" attn.etair || { echo "FAIL: the exported graph has no $kind"; exit 1; }
done

"$etac" compile attn.onnx --passes= -o out --name attn --max-dim seq=16
cmake -S out -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
ninja -C build >/dev/null
for n in 5 12; do
  "$etac" run attn.onnx --interpret --input x=x$n.npy --output-dir ref$n >/dev/null
  build/attn_run --input x=x$n.npy --output-dir got$n
  echo "unfused attention, seq=$n, vs the evaluator:"
  "$py" "$here/compare_npy.py" ref$n got$n --tol 1e-5
  echo "unfused attention, seq=$n, vs PyTorch:"
  "$py" "$here/compare_npy.py" torch$n got$n --tol 1e-4
done
echo "PASS"
