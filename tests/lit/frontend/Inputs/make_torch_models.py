"""Exports small torch modules whose ONNX graphs use what HF- and
ETA-VLA-style model code exports with a dynamic text length: the If that
`squeeze` on a dynamic dim gives, Einsum, a float Range (`torch.arange(L,
dtype=torch.float)`), Trilu/Where/CumSum/Expand/ConstantOfShape masks. For
each model NAME it writes OUTDIR/NAME.onnx and, per text length L,
OUTDIR/NAME/L<L>/{inputs,expected}/*.npy (PyTorch's outputs: the reference).

usage: make_torch_models.py OUTDIR
"""
import os
import sys
import warnings

import numpy as np
import torch

warnings.filterwarnings("ignore")
out = sys.argv[1]
os.makedirs(out, exist_ok=True)
torch.manual_seed(0)


def export(name, module, inputs, dynamic, lengths, make_inputs, opset=14):
    """inputs: dict name -> tensor used for tracing; dynamic: dynamic_axes;
    make_inputs(L): dict name -> tensor at text length L."""
    names = list(inputs)
    torch.onnx.export(module, tuple(inputs.values()), os.path.join(out, name + ".onnx"), input_names=names,
                      output_names=["y"], dynamic_axes=dynamic, opset_version=opset)
    for L in lengths:
        d = os.path.join(out, name, f"L{L}")
        os.makedirs(d + "/inputs", exist_ok=True)
        os.makedirs(d + "/expected", exist_ok=True)
        feed = make_inputs(L)
        with torch.no_grad():
            y = module(*feed.values())
        for k, v in feed.items():
            np.save(f"{d}/inputs/{k}.npy", v.numpy())
        np.save(f"{d}/expected/y.npy", y.numpy())


# HF LLaMA's rotary cache: cos_cached[:, :, :seq_len].squeeze(1).squeeze(0)
# exports the first squeeze as If(Equal(Gather(Shape(cos), 1), 1)).
class SqueezeIf(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("cos_cached", torch.randn(1, 1, 32, 8))

    def forward(self, x):
        cos = self.cos_cached[:, :, : x.shape[1], ...]
        return x * cos.squeeze(1).squeeze(0)


for opset in (14, 17):
    export(f"squeeze_if_opset{opset}", SqueezeIf(), {"x": torch.randn(2, 5, 8)}, {"x": {1: "L"}}, [5, 11],
           lambda L: {"x": torch.randn(2, L, 8)}, opset)


# The TFM's time-weighted sum, and other spellings of Einsum.
class Einsums(torch.nn.Module):
    def forward(self, w, x, q, k):
        tws = torch.einsum("bf,bfd->bd", w, x)  # [B, D]
        scores = torch.einsum("bhqd,bhkd->bhqk", q, k)  # [B, H, L, L]
        outer = torch.einsum("bd,be->bde", tws, tws)  # [B, D, D]
        ell = torch.einsum("...qd,...kd->...qk", q, k)  # [B, H, L, L]
        tr = torch.einsum("bhqd->bdhq", q)  # [B, D, H, L]
        total = torch.einsum("bde->", outer)  # scalar
        return (scores + ell).sum(-1).unsqueeze(-1) * tr.permute(0, 2, 3, 1) + outer.sum() + total + tws.sum()


def einsum_inputs(L):
    return {"w": torch.randn(2, L), "x": torch.randn(2, L, 4), "q": torch.randn(2, 3, L, 4),
            "k": torch.randn(2, 3, L, 4)}


export("einsum", Einsums(), einsum_inputs(6), {"w": {1: "L"}, "x": {1: "L"}, "q": {2: "L"}, "k": {2: "L"}},
       [6, 9], einsum_inputs)


# What a decoder with a dynamic text length exports for its positions and
# masks: a float Range (arange(L, dtype=float)), a finfo.min mask by triu
# (Trilu) of a full (ConstantOfShape/Expand), a boolean tril mask through
# masked_fill (Where), cumsum positions (CumSum).
class TextMasks(torch.nn.Module):
    def forward(self, x):
        B, L, D = x.shape
        pos = torch.arange(L, dtype=torch.float32)  # Range f32
        inv = 1.0 / (10000 ** (torch.arange(0, D, 2, dtype=torch.float32) / D))
        ang = pos[:, None] * inv[None, :]  # [L, D/2]
        mask = torch.full((L, L), torch.finfo(torch.float32).min).triu(1)
        causal = torch.ones(L, L, dtype=torch.bool).tril()
        ids = torch.ones(B, L, dtype=torch.long).cumsum(-1) - 1
        s = torch.matmul(x, x.transpose(1, 2)) + mask
        s = s.masked_fill(~causal, -1e9).softmax(-1)
        rope = torch.cat([ang.sin(), ang.cos()], -1).expand(B, L, D)
        return torch.matmul(s, x) + rope + ids.unsqueeze(-1).float()


export("text_masks", TextMasks(), {"x": torch.randn(2, 7, 8)}, {"x": {1: "L"}}, [7, 12],
       lambda L: {"x": torch.randn(2, L, 8)})
