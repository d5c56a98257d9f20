#!/usr/bin/env python3
"""Hand count of ETA-VLA FLOPs from the config alone, to check `etac analyze`.

Usage: hand_count.py ANALYZE.json --config NAME --text-len N [--ilsa layer=L,prune=P ...]

Counts the model's arithmetic layer by layer from the hyperparameters (models/eta_vla.py
CONFIGS), with the conventions of `etac analyze` (README.md): a multiply-add is 2 FLOPs,
attention over the full score matrix, per-element costs GELU 8, SiLU 4, RMSNorm 4,
LayerNorm 8, softmax 5, RoPE 3, other element-wise ops and reductions 1, data movement 0.
The first decoder layer's self-attention sublayer and its cross-attention query projection
read only the learned queries, so etac folds them at compile time and they are not counted. With --ilsa (strategy ilsa), the layers after an ILSA
layer run on text + kept tokens, and the ILSA layer adds its scoring: anchors, anchor-row
attention (every text position counted as an anchor, an upper bound) and diversity. Fails (exit 1) if etac's total FLOPs or MACs differ by more than 1e-5 relative.
With --stream, also checks `etac analyze --stream`: the frame-separable prefix is the ViT
(patch Conv, position embedding, blocks, final LN) of one frame's C images, and a
streaming tick costs the full run minus (F - 1) frames of it.
"""
import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "models"))
from eta_vla import CONFIGS, IlsaSpec, ilsa_budget  # noqa: E402


class Count:
    def __init__(self):
        self.macs = 0.0
        self.other = 0.0

    def linear(self, m, k, n, bias=True):
        self.macs += m * k * n
        if bias:
            self.other += m * n

    def elementwise(self, n, cost=1.0):
        self.other += cost * n

    @property
    def flops(self):
        return 2 * self.macs + self.other


def attention(c, batch, lq, lk, width, heads, rope=False):
    """q/k/v/o projections are counted by the caller; this is softmax(QK^T)V."""
    c.macs += 2 * batch * lq * lk * width          # QK^T and PV, all heads
    c.elementwise(batch * heads * lq * lk, 5)      # softmax
    if rope:
        c.elementwise(batch * (lq + lk) * width, 3)


def pre_ln_block(c, n, t, w, heads, mlp):
    c.elementwise(n * t * w, 8)                    # ln1
    for _ in range(4):
        c.linear(n * t, w, w)                      # q, k, v, o
    attention(c, n, t, t, w, heads)
    c.elementwise(n * t * w)                       # residual
    c.elementwise(n * t * w, 8)                    # ln2
    c.linear(n * t, w, mlp)
    c.elementwise(n * t * mlp, 8)                  # GELU
    c.linear(n * t, mlp, w)
    c.elementwise(n * t * w)                       # residual


def count(cfg, text_len, specs):
    c = Count()
    n_img, t0, w = cfg.frames * cfg.cameras, cfg.tokens_per_image, cfg.vit_width
    # ViT
    c.linear(n_img * t0, 3 * cfg.patch ** 2, w)    # patch Conv (with bias)
    c.elementwise(n_img * t0 * w)                  # + position embedding
    for _ in range(cfg.vit_layers):
        pre_ln_block(c, n_img, t0, w, cfg.vit_heads, cfg.vit_mlp)
    c.elementwise(n_img * t0 * w, 8)               # final LN
    vision = c.flops                               # per image: the frame-separable prefix
    # TFM: C*T0 sequences of length F
    s, f = cfg.cameras * t0, cfg.frames
    c.elementwise(s * f * w)                       # + time embedding
    for _ in range(cfg.tfm_layers):
        pre_ln_block(c, s, f, w, cfg.tfm_heads, cfg.tfm_mlp)
    c.elementwise(s * f * w)                       # * w_f
    c.elementwise(s * f * w)                       # sum over frames
    c.elementwise(s * w)                           # / sum w
    if cfg.pool > 1:
        c.elementwise(s * w)                       # mean pooling (per input element)
    # projector and adapter
    v, d = cfg.visual_tokens, cfg.llm_width
    c.linear(v, w, d)
    c.elementwise(v * d, 8)
    c.linear(v, d, d)
    c.linear(v, d, cfg.adapter_bottleneck)
    c.elementwise(v * cfg.adapter_bottleneck, 8)
    c.linear(v, cfg.adapter_bottleneck, d)
    c.elementwise(v * d)                           # residual
    # LLM
    by_layer = {sp.layer: sp for sp in specs}
    n_vis, seq = v, text_len + v
    seq_after = []
    for layer in range(1, cfg.llm_layers + 1):
        c.elementwise(seq * d, 4)                  # attn RMSNorm
        for _ in range(4):
            c.linear(seq, d, d, bias=False)
        attention(c, 1, seq, seq, d, cfg.llm_heads, rope=True)
        c.elementwise(seq * d)                     # residual
        c.elementwise(seq * d, 4)                  # mlp RMSNorm
        c.linear(seq, d, 3 * cfg.llm_ffn, bias=False)  # gate, up, down
        c.elementwise(seq * cfg.llm_ffn, 5)        # SiLU and gating
        c.elementwise(seq * d)                     # residual
        if layer in by_layer:
            text = seq - n_vis
            # scoring (ilsa strategies): anchors S = softmax(H_V H_T^T), then the anchor rows'
            # attention over all keys, every text position counted as an anchor (an upper
            # bound); selection: diversity over the visual rows
            c.macs += n_vis * text * d + text * seq * d
            c.elementwise(n_vis * text, 5)
            c.elementwise(n_vis)
            c.elementwise(cfg.llm_heads * text * seq, 5)
            c.elementwise(n_vis * d, 4)           # ILSASelect: diversity of the present visual rows
            kept = ilsa_budget(by_layer[layer].prune, by_layer[layer].recycle, n_vis)[0]
            seq, n_vis = seq - n_vis + kept, kept
        seq_after.append(seq)
    c.elementwise(seq * d, 4)                      # final RMSNorm
    # action decoder over the final sequence
    dd, tr = cfg.dec_width, cfg.traj_len
    c.linear(seq, d, dd)                           # mem_proj
    for i in range(cfg.dec_layers):
        if i > 0:                                  # layer 1's self-attention is folded
            for _ in range(4):
                c.linear(tr, dd, dd)
            attention(c, 1, tr, tr, dd, cfg.dec_heads)
            c.elementwise(tr * dd)
            c.elementwise(tr * dd, 8)
        if i > 0:                                  # layer 1: q of constant queries, folded
            c.linear(tr, dd, dd)                   # cross q
        c.linear(seq, dd, dd)                      # cross k
        c.linear(seq, dd, dd)                      # cross v
        attention(c, 1, tr, seq, dd, cfg.dec_heads)
        c.linear(tr, dd, dd)                       # cross o
        c.elementwise(tr * dd)
        c.elementwise(tr * dd, 8)
        c.linear(tr, dd, cfg.dec_ffn)
        c.elementwise(tr * cfg.dec_ffn, 8)
        c.linear(tr, cfg.dec_ffn, dd)
        c.elementwise(tr * dd)
        c.elementwise(tr * dd, 8)
    c.linear(tr, dd, 3)                            # head
    c.vision = vision
    return c, seq_after


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("analysis")
    ap.add_argument("--config", required=True)
    ap.add_argument("--text-len", type=int, required=True)
    ap.add_argument("--ilsa", action="append", default=[])
    ap.add_argument("--stream", action="store_true")
    a = ap.parse_args()
    cfg = CONFIGS[a.config]
    specs = [IlsaSpec.parse(s) for s in a.ilsa]
    hand, seq_after = count(cfg, a.text_len, specs)
    report = json.load(open(a.analysis))
    name = "dense" if not specs else None
    cfgs = report["configs"]
    got = cfgs[0] if name == "dense" else cfgs[-1]
    ok = True
    for what, h, e in (("FLOPs", hand.flops, got["flops"]), ("MACs", hand.macs, got["macs"])):
        rel = abs(e - h) / h
        print(f"{got['name']}: {what}: hand count {h:.6g}, etac {e:.6g}, difference {100 * rel:.3f} %")
        # docs/passes.md claims the counts agree to 0.000 %: hold that (1e-5 leaves
        # room only for float formatting of very large counts).
        ok &= rel <= 1e-5
    if a.stream:
        frame = hand.vision / cfg.frames
        tick = hand.flops - (cfg.frames - 1) * frame
        st = got["stream"] or {}
        for what, h, e in (("prefix FLOPs of one frame", frame, st.get("prefix_flops_one_frame", 0)),
                           ("tick FLOPs", tick, st.get("tick_flops", 0)),
                           ("tick / full run", tick / hand.flops, st.get("tick_ratio", 0))):
            rel = abs(e - h) / h
            print(f"{got['name']}: {what}: hand count {h:.6g}, etac {e:.6g}, difference {100 * rel:.3f} %")
            ok &= rel <= 1e-5
    if got.get("seq_len_after_layer") and got["seq_len_after_layer"] != seq_after:
        print(f"sequence lengths differ: hand {seq_after}, etac {got['seq_len_after_layer']}")
        ok = False
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
