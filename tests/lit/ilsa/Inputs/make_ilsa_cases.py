"""Writes ILSA test cases from the PyTorch reference (models/eta_vla.py).

For each case, OUT/<case>/ gets graph.etair (RMSNorm + q/k Linears of a random
LlamaLayer, then the ILSA ops: anchors, scores, probe score and one ILSASelect
per strategy), inputs/*.npy and expected/*.npy. The expected outputs come from
the reference's own functions: text_anchors, semantic_scores, ilsa_select (each
strategy), and for the fastv probe row the reference LlamaAttention with RoPE
from LLM.rope and causal_mask. Cases:
  tiny    tiny's layout (4 prefix, 6 views x (2 tags + 16 visual), instruction),
          symbolic text_len, text_len = 24
  second  a second ILSA layer on tiny: the positions kept by ilsa P=0.35 (63
          visual survivors, gathered, non-contiguous position ids)
  odd     views of different sizes (7, 12, 1, 5; one view with a single token)
  tail    visual tokens after the text of dynamic length: end-relative
          visual_segments (the hf_llama variant's layout), symbolic text_len
  tail_second  a second ILSA layer on tail's survivors
  ties    ILSASelect on a given score with many equal values (the tie rule:
          lower sequence index first), reference with that score substituted
  randperm  strategy=random on 2200 visual tokens with several seeds

usage: make_ilsa_cases.py OUT
"""
import math
import os
import sys
import types

import numpy as np
import torch

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", "..", ".."))
sys.path.insert(0, os.path.join(REPO, "models"))
import eta_vla as ev  # noqa: E402


class Layout:
    """Segments in sequence order: ("text", n) or ("visual", n); n may be text_len-dependent."""

    def __init__(self, parts, end_relative=False):
        """end_relative: the visual tokens follow text of dynamic length, so
        visual_segments gives their offsets from the end (offset - L < 0)."""
        self.parts = parts
        self.view_ids, self.segments, off, view = [], [], 0, 0
        for kind, n in parts:
            if kind == "visual":
                self.segments += [off, n, view]
                self.view_ids += [view] * n
                view += 1
            else:
                self.view_ids += [-1] * n
            off += n
        self.L = off
        self.V = sum(n for k, n in parts if k == "visual")
        if end_relative:
            self.segments = [x - off if i % 3 == 0 else x for i, x in enumerate(self.segments)]


def tiny_layout(text_len):
    parts = [("text", 4)]
    for _ in range(6):
        parts += [("text", 2), ("visual", 16)]
    return Layout(parts + [("text", text_len - 16)])


def make_layer(D, H, seed):
    cfg = types.SimpleNamespace(llm_width=D, llm_heads=H, llm_layers=2, rms_eps=1e-6, llm_ffn=2 * D)
    torch.manual_seed(seed)
    layer = ev.LlamaLayer(cfg)
    for m in layer.modules():
        if hasattr(m, "reset_parameters"):
            m.reset_parameters()
    return layer


def dim(L, sym_base):
    """A sequence dim as IR text: `text_len+N` when symbolic, else the number."""
    if sym_base is None:
        return str(L)
    n = L - sym_base
    return "text_len" + (f"+{n}" if n > 0 else f"{n}" if n < 0 else "")


def ints(v):
    return "[" + ", ".join(str(int(x)) for x in v) + "]"


def save(d, name, a):
    os.makedirs(d, exist_ok=True)
    np.save(os.path.join(d, name + ".npy"), a)


def select_attrs(segments, V, spec):
    a = (f"visual_segments = {ints(segments)}, visual = {V}, prune = {spec.prune!r}, "
         f"recycle = {spec.recycle!r}, strategy = \"{spec.strategy}\"")
    return a + (f", seed = {spec.seed}" if spec.strategy == "random" else "")


def write_case(out, name, layout, positions, view_ids, D, H, specs, seed, text_len=None):
    """positions/view_ids: the current sequence (original position ids and their views)."""
    d = os.path.join(out, name)
    g = torch.Generator().manual_seed(seed)
    L = len(positions)
    sym_base = None if text_len is None else text_len  # dims as text_len + (L - text_len)
    Ld = dim(L, sym_base)
    layer = make_layer(D, H, seed)
    hd = D // H
    pos = torch.tensor(positions, dtype=torch.int64)
    views = torch.tensor(view_ids, dtype=torch.int64)
    h = torch.randn(L, D, generator=g)
    inv_freq = 1.0 / (10000.0 ** (torch.arange(0, hd, 2, dtype=torch.float32)[None, :] / hd))

    with torch.no_grad():
        vis = torch.nonzero(views >= 0)[:, 0]
        txt = torch.nonzero(views < 0)[:, 0]
        anchors = ev.text_anchors(h, vis, txt)
        score = ev.semantic_scores(layer, h, anchors)
        # fastv's row: the layer's causal RoPE'd attention at the last text position.
        cos, sin = ev.LLM.rope(types.SimpleNamespace(rope_inv_freq=inv_freq), pos)
        _, probe = layer.attn(layer.attn_norm(h[None]), cos, sin, ev.causal_mask(pos), ev.last_text_index(views))
        anchor_mask = torch.zeros(L, dtype=torch.bool)
        anchor_mask[anchors] = True
        exp = os.path.join(d, "expected")
        save(exp, "anchors", anchor_mask.numpy())
        save(exp, "score", score.numpy().astype(np.float32))
        save(exp, "probe", probe.numpy().astype(np.float32))
        kept = {}
        for key, spec in specs.items():
            kept[key] = ev.ilsa_select(spec, layer, h, views, probe)
            save(exp, key, kept[key].numpy().astype(np.int64))

    inp = os.path.join(d, "inputs")
    save(inp, "h", h[None].numpy())
    save(inp, "positions", pos.numpy())
    save(inp, "norm_w", layer.attn_norm.weight.detach().numpy())
    save(inp, "wq", layer.attn.q_proj.weight.detach().numpy())
    save(inp, "wk", layer.attn.k_proj.weight.detach().numpy())
    save(inp, "inv_freq", inv_freq.numpy())

    V = int((views >= 0).sum())
    scale = 1 / math.sqrt(hd)
    segs = layout.segments
    lines = [
        f"graph @ilsa_{name}(%h: f32[1,{Ld},{D}], %positions: i64[{Ld}], %norm_w: f32[{D}], "
        f"%wq: f32[{D},{D}], %wk: f32[{D},{D}], %inv_freq: f32[1,{hd // 2}]) {{",
        f"  %x = RMSNorm(%h, %norm_w) {{epsilon = 1e-06}} : f32[1,{Ld},{D}]",
        f"  %q = Linear(%x, %wq) : f32[1,{Ld},{D}]",
        f"  %k = Linear(%x, %wk) : f32[1,{Ld},{D}]",
        f"  %anchors = ILSAAnchors(%h, %positions) {{visual_segments = {ints(segs)}, visual = {V}}} : bool[{Ld}]",
        f"  %score = ILSAScore(%q, %k, %anchors) {{heads = {H}, scale = {scale!r}}} : f32[{Ld}]",
        f"  %probe = ILSAProbeScore(%q, %k, %positions, %inv_freq) "
        f"{{heads = {H}, scale = {scale!r}, visual_segments = {ints(segs)}, visual = {V}}} : f32[{Ld}]",
    ]
    for key, spec in specs.items():
        kept_len = ev.ilsa_budget(spec.prune, spec.recycle, V)[0]
        src = "_" if spec.strategy == "random" else "%probe" if spec.strategy == "fastv" else "%score"
        lines.append(f"  %{key} = ILSASelect({src}, %h, %positions) {{{select_attrs(segs, V, spec)}}} "
                     f": i64[{dim(L - V + kept_len, sym_base)}]")
    outs = ["%anchors", "%score", "%probe"] + [f"%{k}" for k in specs]
    lines += ["  return " + ", ".join(outs), "}"]
    with open(os.path.join(d, "graph.etair"), "w") as f:
        f.write("\n".join(lines) + "\n")
    return kept


def write_ties_case(out, layout, seed):
    """ILSASelect alone on a score with many exact ties (values on a 1/4 grid)."""
    name = "ties"
    d = os.path.join(out, name)
    g = torch.Generator().manual_seed(seed)
    L, D = layout.L, 8
    views = torch.tensor(layout.view_ids, dtype=torch.int64)
    pos = torch.arange(L)
    h = torch.randn(L, D, generator=g)
    score = torch.randint(0, 4, (L,), generator=g).to(torch.float32) / 4
    specs = {
        "kept_ilsa": ev.IlsaSpec(layer=1, prune=0.5, recycle=0.25),
        "kept_topk_only": ev.IlsaSpec(layer=1, prune=0.3, strategy="topk-only"),
        "kept_per_view": ev.IlsaSpec(layer=1, prune=0.4, recycle=0.3, strategy="per-view"),
        "kept_fastv": ev.IlsaSpec(layer=1, prune=0.6, strategy="fastv"),
    }
    # The reference takes its score from semantic_scores; substitute the tied one.
    real = ev.semantic_scores
    ev.semantic_scores = lambda layer, h, anchors: score
    try:
        for key, spec in specs.items():
            save(os.path.join(d, "expected"), key, ev.ilsa_select(spec, None, h, views, score).numpy())
    finally:
        ev.semantic_scores = real
    save(os.path.join(d, "inputs"), "score", score.numpy())
    save(os.path.join(d, "inputs"), "h", h[None].numpy())
    save(os.path.join(d, "inputs"), "positions", pos.numpy())
    # Every position id past the layout's end is text: no visual token left.
    save(os.path.join(d, "inputs"), "positions_all_text", (pos + 1000).numpy())
    V = layout.V
    lines = [f"graph @ilsa_ties(%score: f32[{L}], %h: f32[1,{L},{D}], %positions: i64[{L}]) {{"]
    for key, spec in specs.items():
        kept_len = ev.ilsa_budget(spec.prune, spec.recycle, V)[0]
        lines.append(f"  %{key} = ILSASelect(%score, %h, %positions) {{{select_attrs(layout.segments, V, spec)}}} "
                     f": i64[{L - V + kept_len}]")
    lines += ["  return " + ", ".join(f"%{k}" for k in specs), "}"]
    with open(os.path.join(d, "graph.etair"), "w") as f:
        f.write("\n".join(lines) + "\n")


def write_randperm_case(out):
    """strategy=random over a long sequence, several seeds (incl. >= 2^32 and negative): the
    reference's torch.randperm reproduced."""
    d = os.path.join(out, "randperm")
    layout = Layout([("text", 5), ("visual", 1500), ("text", 2), ("visual", 700), ("text", 3)])
    views = torch.tensor(layout.view_ids, dtype=torch.int64)
    h = torch.zeros(layout.L, 2)
    V, L = layout.V, layout.L
    lines = [f"graph @ilsa_randperm(%h: f32[1,{L},2], %positions: i64[{L}]) {{"]
    names = []
    for i, (seed, prune) in enumerate([(0, 0.5), (1, 0.1), (123456789, 0.9), (2**32 + 7, 0.35), (-3, 0.6)]):
        spec = ev.IlsaSpec(layer=1, prune=prune, strategy="random", seed=seed)
        names.append(f"kept_{i}")
        save(os.path.join(d, "expected"), names[-1], ev.ilsa_select(spec, None, h, views, None).numpy())
        kept_len = ev.ilsa_budget(prune, spec.recycle, V)[0]
        lines.append(f"  %{names[-1]} = ILSASelect(_, %h, %positions) {{{select_attrs(layout.segments, V, spec)}}} "
                     f": i64[{L - V + kept_len}]")
    lines += ["  return " + ", ".join(f"%{n}" for n in names), "}"]
    save(os.path.join(d, "inputs"), "h", h[None].numpy())
    save(os.path.join(d, "inputs"), "positions", torch.arange(L).numpy())
    with open(os.path.join(d, "graph.etair"), "w") as f:
        f.write("\n".join(lines) + "\n")


def all_strategies(prune, recycle, prune_fastv):
    S = ev.IlsaSpec
    return {
        "kept_ilsa": S(layer=1, prune=prune, recycle=recycle),
        "kept_topk_only": S(layer=1, prune=prune, recycle=recycle, strategy="topk-only"),
        "kept_per_view": S(layer=1, prune=prune, recycle=recycle, strategy="per-view"),
        "kept_fastv": S(layer=1, prune=prune_fastv, strategy="fastv"),
        "kept_random": S(layer=1, prune=prune, strategy="random", seed=5),
        "kept_random_seed2": S(layer=1, prune=0.6, strategy="random", seed=2),
        "kept_none_pruned": S(layer=1, prune=0.0),
    }


def main():
    out = sys.argv[1]
    torch.set_num_threads(1)
    text_len = 24
    tiny = tiny_layout(text_len)
    kept = write_case(out, "tiny", tiny, list(range(tiny.L)), tiny.view_ids, 32, 4,
                      all_strategies(0.35, 0.1, 0.6), seed=1, text_len=text_len)
    # The second ILSA layer sees the survivors of the first, at their original positions.
    keep = kept["kept_ilsa"].tolist()
    second = all_strategies(0.6, 0.1, 0.35)
    write_case(out, "second", tiny, keep, [tiny.view_ids[i] for i in keep], 32, 4, second, seed=2,
               text_len=text_len)
    odd = Layout([("text", 3), ("visual", 7), ("text", 1), ("visual", 12), ("text", 2), ("visual", 1),
                  ("visual", 5), ("text", 6)])
    write_case(out, "odd", odd, list(range(odd.L)), odd.view_ids, 24, 3, all_strategies(0.5, 0.25, 0.4), seed=3)
    write_ties_case(out, odd, seed=4)
    # The hf_llama variant's layout: the visual tokens (2 views, each after 2
    # tags) follow all the text, so their offsets are end-relative
    # ([-34, 16, 0, -16, 16, 1]); then a second layer on the survivors of ilsa P=0.35.
    tail = Layout([("text", text_len - 4), ("text", 2), ("visual", 16), ("text", 2), ("visual", 16)],
                  end_relative=True)
    kept = write_case(out, "tail", tail, list(range(tail.L)), tail.view_ids, 32, 4,
                      all_strategies(0.35, 0.1, 0.6), seed=6, text_len=text_len)
    keep = kept["kept_ilsa"].tolist()
    write_case(out, "tail_second", tail, keep, [tail.view_ids[i] for i in keep], 32, 4,
               all_strategies(0.6, 0.1, 0.35), seed=7, text_len=text_len)
    write_randperm_case(out)


if __name__ == "__main__":
    main()
