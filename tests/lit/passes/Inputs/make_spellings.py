#!/usr/bin/python3
"""Exports one ONNX model whose outputs are the norms and activations of
transformer code written in many ways (HF LLaMA, GPT-J, CLIP, timm, by hand),
each on an input of its own so that no two share a subexpression.

  make_spellings.py OUT.onnx [--opset N]

Output names say what each is: rms_*, ln_*, gelu_*, tanh_*, silu_*, quick_*
must fuse; no_* must not (they are near misses: a wrong axis, eps outside
the root, a wrong constant, the sigmoid of another value).
"""
import math
import sys

import torch
import torch.nn.functional as F

D = 16


def spellings(g, b):
    eps = 1e-6
    return {
        # RMSNorm
        "rms_hf": lambda x: g * (x.float() * torch.rsqrt(x.float().pow(2).mean(-1, keepdim=True) + eps)).to(x.dtype),
        "rms_div_sqrt": lambda x: x / torch.sqrt((x * x).mean(-1, keepdim=True) + eps) * g,
        "rms_sum_pow": lambda x: x * (x.pow(2).sum(-1, keepdim=True) / D + eps) ** -0.5 * g,
        "rms_weight_first": lambda x: g * x / torch.sqrt(eps + torch.mean(x ** 2, dim=-1, keepdim=True)),
        "rms_no_weight": lambda x: x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + eps),
        "no_rms_eps_outside": lambda x: x / (torch.sqrt((x * x).mean(-1, keepdim=True)) + eps) * g,
        "no_rms_axis": lambda x: x / torch.sqrt((x * x).mean(1, keepdim=True) + eps) * g,
        # LayerNorm
        "ln_module": lambda x: F.layer_norm(x, (D,), g, b, 1e-5),
        "ln_by_hand": lambda x: (x - x.mean(-1, keepdim=True)) / torch.sqrt(
            ((x - x.mean(-1, keepdim=True)) ** 2).mean(-1, keepdim=True) + 1e-5) * g + b,
        "ln_rsqrt": lambda x: b + g * ((x - x.mean(-1, keepdim=True)) * torch.rsqrt(
            (x - x.mean(-1, keepdim=True)).pow(2).mean(-1, keepdim=True) + 1e-5)),
        "no_ln_not_centred": lambda x: x / torch.sqrt(
            ((x - x.mean(-1, keepdim=True)) ** 2).mean(-1, keepdim=True) + 1e-5) * g + b,
        # GELU
        "gelu_module": lambda x: F.gelu(x),
        "gelu_by_hand": lambda x: x * 0.5 * (1.0 + torch.erf(x * 0.7071067811865476)),
        "tanh_module": lambda x: F.gelu(x, approximate="tanh"),
        "tanh_by_hand": lambda x: 0.5 * x * (1 + torch.tanh(math.sqrt(2 / math.pi) * (x + 0.044715 * torch.pow(x, 3)))),
        "no_gelu_constant": lambda x: 0.5 * x * (1.0 + torch.erf(x / 2.0)),
        # SiLU and QuickGELU
        "silu_module": lambda x: F.silu(x),
        "silu_by_hand": lambda x: x / (1 + torch.exp(-x)),
        "quick_clip": lambda x: x * torch.sigmoid(1.702 * x),
        "no_silu_other": lambda x: x * torch.sigmoid(x.flip(-1)),
    }


class Model(torch.nn.Module):
    def __init__(self):
        super().__init__()
        gen = torch.Generator().manual_seed(0)
        self.g = torch.nn.Parameter(1 + 0.1 * torch.randn(D, generator=gen))
        self.b = torch.nn.Parameter(0.1 * torch.randn(D, generator=gen))
        self.names = list(spellings(self.g, self.b))

    def forward(self, *xs):
        fs = spellings(self.g, self.b)
        return tuple(fs[n](x) for n, x in zip(self.names, xs))


def main():
    out = sys.argv[1]
    opset = int(sys.argv[sys.argv.index("--opset") + 1]) if "--opset" in sys.argv else 17
    m = Model()
    xs = tuple(torch.randn(2, 5, D, generator=torch.Generator().manual_seed(i + 1)) for i in range(len(m.names)))
    torch.onnx.export(m, xs, out, opset_version=opset, input_names=[f"x_{n}" for n in m.names],
                      output_names=m.names, dynamic_axes={f"x_{n}": {1: "len"} for n in m.names})


if __name__ == "__main__":
    main()
