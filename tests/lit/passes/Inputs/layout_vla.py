"""A small ETA-VLA-shaped model, written for the token-layout lit tests (not
models/eta_vla.py): 2 cameras, a patch-Conv encoder whose visual tokens of
both cameras come as ONE operand [1, C*T, D], text embedded from text_ids,
and 3 LLaMA-style layers. No etac.token_layout metadata: insert-ilsa must
trace the layout from the graph.
usage: layout_vla.py OUT.onnx LAYOUT ORDER
  LAYOUT: before   [visual][text]
          between  [text[:2]][visual][text[2:]]
          after    [text][visual] (after text of dynamic length)
          tail     [text][visual][text[:2]] (after dynamic text, a static tail)
          sandwich [text][visual][text] (dynamic text on both sides)
  ORDER:  camera   camera-major visual tokens (c * T + t)
          token    token-major (t * C + c): the camera boundaries are not
                   contiguous, which the layout trace must refuse"""
import math
import sys

import torch
import torch.nn.functional as F
from torch import nn

C, D, H, FFN, LAYERS, VOCAB = 2, 16, 2, 24, 3, 32


def rot(x, half):
    return torch.cat((-x[..., half:], x[..., :half]), dim=-1)


class Layer(nn.Module):
    def __init__(self):
        super().__init__()
        self.q, self.k, self.v, self.o = (nn.Linear(D, D, bias=False) for _ in range(4))
        self.gate, self.up = nn.Linear(D, FFN, bias=False), nn.Linear(D, FFN, bias=False)
        self.down = nn.Linear(FFN, D, bias=False)
        self.n1, self.n2 = nn.Parameter(torch.ones(D)), nn.Parameter(torch.ones(D))

    @staticmethod
    def rms(x, g):
        return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + 1e-6) * g

    def forward(self, h, cos, sin, mask):
        x = self.rms(h, self.n1)
        hd = D // H
        q, k, v = (p(x).reshape(1, -1, H, hd).transpose(1, 2) for p in (self.q, self.k, self.v))
        q = q * cos + rot(q, hd // 2) * sin
        k = k * cos + rot(k, hd // 2) * sin
        att = torch.softmax((q @ k.transpose(-1, -2)) / math.sqrt(hd) + mask, dim=-1)
        h = h + self.o((att @ v).transpose(1, 2).reshape(1, -1, D))
        x = self.rms(h, self.n2)
        return h + self.down(F.silu(self.gate(x)) * self.up(x))


class LayoutVla(nn.Module):
    def __init__(self, layout, order):
        super().__init__()
        self.layout, self.order = layout, order
        self.patch = nn.Conv2d(3, D, 4, 4)
        self.proj = nn.Linear(D, D)
        self.embed = nn.Parameter(torch.randn(VOCAB, D))
        self.layers = nn.ModuleList(Layer() for _ in range(LAYERS))
        hd = D // H
        self.register_buffer("inv_freq", 1.0 / (10000 ** (torch.arange(0, hd, 2).float()[None, :] / hd)))

    def forward(self, images, text_ids):  # images [1, 1, C, 3, 8, 8]
        x = self.patch(images.reshape(C, 3, 8, 8)).flatten(2).transpose(1, 2)  # [C, T, D]
        if self.order == "token":
            x = x.transpose(0, 1)  # [T, C, D]
        vis = self.proj(x).reshape(1, -1, D)
        text = F.embedding(text_ids, self.embed)
        if self.layout == "before":
            h = torch.cat((vis, text), dim=1)
        elif self.layout == "between":
            h = torch.cat((text[:, :2], vis, text[:, 2:]), dim=1)
        elif self.layout == "tail":
            h = torch.cat((text, vis, text[:, :2]), dim=1)
        elif self.layout == "sandwich":
            h = torch.cat((text, vis, text), dim=1)
        else:
            h = torch.cat((text, vis), dim=1)
        pos = torch.arange(h.shape[1])
        freqs = pos.to(torch.float32)[:, None] * self.inv_freq
        emb = torch.cat((freqs, freqs), dim=-1)
        cos, sin = emb.cos(), emb.sin()
        future = pos[None, :] > pos[:, None]
        mask = torch.zeros(future.shape).masked_fill(future, float("-inf"))
        for layer in self.layers:
            h = layer(h, cos, sin, mask)
        return h


if __name__ == "__main__":
    torch.manual_seed(0)
    model = LayoutVla(sys.argv[2], sys.argv[3])
    args = (torch.randn(1, 1, C, 3, 8, 8), torch.randint(0, VOCAB, (1, 6)))
    torch.onnx.export(model, args, sys.argv[1], input_names=["images", "text_ids"], output_names=["h"],
                      dynamic_axes={"text_ids": {1: "text_len"}}, opset_version=14)
