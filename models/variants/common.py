"""Variant-independent pieces of the ETA-VLA variant zoo.

Every variant (hf_llama.py, gptj.py, qwen2.py, neox.py) has its own model code; what they share is
only what must be identical between them: the ILSA *selection* (the README's "ILSA
reference" semantics, built from models/eta_vla.py's selection helpers) and a small
description record the exporter reads. `ilsa_select` takes callables for the layer's own
attention norm and q/k projections, so each variant plugs in its modules whatever they are
called and however they are spelled.
"""

import dataclasses
import math
import os
import sys
from typing import Callable, Dict, List, Optional, Sequence

import torch
from torch import nn

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from eta_vla import (IlsaSpec, _score_and_recycle, diversity, floor_frac,  # noqa: E402
                     ilsa_budget, split_budget, stable_topk, text_anchors)

# fastv needs the previous layer's causal attention row; the variants do not expose it.
SUPPORTED_STRATEGIES = ("ilsa", "topk-only", "random", "per-view")


@dataclasses.dataclass(frozen=True)
class VariantInfo:
    """What the exporter needs to know about a variant (inputs, ILSA limits)."""
    name: str
    summary: str           # one line: the spellings it covers
    opset: int
    frames: int
    cameras: int
    image_size: int
    vocab: int
    llm_layers: int
    llm_width: int
    traj_len: int
    visual_tokens: int     # V
    min_text_len: int
    default_text_len: int
    max_text_len: Optional[int] = None   # e.g. a RoPE cache bounds the sequence
    # torch.onnx.export(do_constant_folding=...): False leaves the shape subgraphs, the
    # weight transposes and the arithmetic on constants in the graph for etac to fold
    constant_folding: bool = True

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def check_specs(info: VariantInfo, specs: Sequence[IlsaSpec]):
    """ValueError for duplicate / too deep layers or an unsupported strategy."""
    layers = [s.layer for s in specs]
    if len(set(layers)) != len(layers):
        raise ValueError(f"duplicate ILSA layers {layers}")
    for s in specs:
        if s.layer > info.llm_layers:
            raise ValueError(f"ILSA layer {s.layer} > number of LLM layers {info.llm_layers} "
                             f"of variant {info.name}")
        if s.strategy not in SUPPORTED_STRATEGIES:
            raise ValueError(f"ILSA strategy {s.strategy!r} is not supported by the variants "
                             f"(supported: {', '.join(SUPPORTED_STRATEGIES)})")


def semantic_scores(x: torch.Tensor, anchors: torch.Tensor, q_fn: Callable, k_fn: Callable,
                    heads: int, kv_heads: int, head_dim: int) -> torch.Tensor:
    """Stage 1 on the normed layer input x [L, D]: RoPE-free, mask-free
    softmax(q_anchor k^T / sqrt(hd)) per query head, averaged over heads and anchors -> [L].
    q_fn/k_fn are the layer's own projections (bias included); with grouped-query attention
    query head j uses kv head j // (heads / kv_heads), as repeat_kv does."""
    q = q_fn(x[anchors][None])[0].reshape(len(anchors), heads, head_dim).transpose(0, 1)
    k = k_fn(x[None])[0].reshape(x.shape[0], kv_heads, head_dim).transpose(0, 1)
    k = k.repeat_interleave(heads // kv_heads, dim=0)                      # [H, L, hd]
    a = torch.softmax((q @ k.transpose(-1, -2)) / math.sqrt(head_dim), dim=-1)
    return a.mean(dim=(0, 1))


def ilsa_select(spec: IlsaSpec, h: torch.Tensor, view_ids: torch.Tensor, norm: Callable,
                q_fn: Callable, k_fn: Callable, heads: int, kv_heads: int,
                head_dim: int) -> torch.Tensor:
    """Kept positions (ascending int64) of the ILSA layer's input sequence h [L, D] (the
    layer's input, before its norm). Same rules as eta_vla.ilsa_select (README)."""
    h = h.float()
    vis = torch.nonzero(view_ids >= 0)[:, 0]
    txt = torch.nonzero(view_ids < 0)[:, 0]
    n_vis = len(vis)
    kept, K, k_rec = ilsa_budget(spec.prune, spec.recycle, n_vis)
    if spec.strategy == "topk-only":
        K, k_rec = kept, 0
    if kept == n_vis:
        chosen = torch.arange(n_vis)
    elif spec.strategy == "random":
        chosen = torch.randperm(n_vis, generator=torch.Generator().manual_seed(spec.seed))[:kept]
    else:
        x = norm(h[None])[0]
        s = semantic_scores(x, text_anchors(h, vis, txt), q_fn, k_fn, heads, kv_heads,
                            head_dim)[vis]
        views = view_ids[vis]
        d = diversity(h[vis], views)
        if spec.strategy == "per-view":
            present = sorted(set(views.tolist()))
            members = [torch.nonzero(views == v)[:, 0] for v in present]
            parts = []
            for m, b in zip(members, split_budget(kept, [len(m) for m in members])):
                r = floor_frac(spec.recycle, b)
                parts.append(m[_score_and_recycle(s[m], d[m], b - r, r)])
            chosen = torch.cat(parts)
        else:
            chosen = _score_and_recycle(s, d, K, k_rec)
    return torch.sort(torch.cat((txt, vis[chosen]))).values


def view_ids_from_segments(segments: List[tuple]) -> torch.Tensor:
    """[(count, view or -1), ...] in sequence order -> int64 [L]."""
    ids: List[int] = []
    for n, v in segments:
        ids += [v] * n
    return torch.tensor(ids, dtype=torch.int64)


def perturb_constant_params(model: nn.Module, gen: torch.Generator):
    """Default inits leave norm weights at exactly 1 and biases at exactly 0. Equal-valued
    initializers get merged by the exporter and a unit norm weight hides swapped operands,
    so every constant parameter is perturbed (ones -> N(1, 0.05^2), zeros -> N(0, 0.02^2))."""
    with torch.no_grad():
        for p in model.parameters():
            flat = p.reshape(-1)
            if flat.numel() and bool((flat == flat[0]).all()):
                std = 0.05 if float(flat[0]) != 0.0 else 0.02
                p.add_(torch.randn(p.shape, generator=gen) * std)


def normal_linears(modules, gen: torch.Generator, gain: float = 1.0):
    """W ~ N(0, gain^2 / fan_in) for nn.Linear modules (biases untouched)."""
    with torch.no_grad():
        for m in modules:
            m.weight.copy_(torch.randn(m.weight.shape, generator=gen) * gain
                           / math.sqrt(m.weight.shape[1]))


def run_llm_with_ilsa(layers: Sequence[nn.Module], h: torch.Tensor, view_ids, specs,
                      step: Callable, select: Callable, shrink: Callable):
    """Generic layer loop: `step(i, layer, h) -> h` runs layer i (1-based) on the current
    sequence; after an ILSA layer, `select(spec, layer, h_in[0], view_ids) -> keep` picks the
    kept positions, then h, view_ids and the variant's positional state (`shrink(keep)`) are
    gathered. Returns (h, {layer: keep})."""
    by_layer: Dict[int, IlsaSpec] = {s.layer: s for s in specs}
    kept: Dict[int, torch.Tensor] = {}
    for i, layer in enumerate(layers, start=1):
        h_in = h
        h = step(i, layer, h)
        spec = by_layer.get(i)
        if spec is None:
            continue
        keep = select(spec, layer, h_in[0], view_ids)
        kept[i] = keep
        h, view_ids = h[:, keep], view_ids[keep]
        shrink(keep)
    return h, kept
