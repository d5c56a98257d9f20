"""Small attention modules written the ways other model code writes them
(HF LLaMA / Qwen2, GPT-J, CLIP, timm, nn.MultiheadAttention), exported to
ONNX for the fuse-attention lit tests. Nothing generated is committed.

usage: attention_zoo.py NAME OUT.onnx [DIR]   (NAME: see MODELS)
DIR: also write the inputs (x.npy, position_ids.npy) and PyTorch's output
(ref/y.npy) there, for `etac run --interpret` comparisons.
A name ending in "-bad-..." is a deliberately wrong variant that must not fuse
(or must not be marked causal)."""
import math
import sys

import torch
import torch.nn as nn
import torch.nn.functional as F

torch.manual_seed(0)
E, H, KV, D = 32, 4, 2, 8  # width, heads, kv heads (GQA), head size


def rotate_half(x):
    x1, x2 = x[..., : x.shape[-1] // 2], x[..., x.shape[-1] // 2 :]
    return torch.cat((-x2, x1), dim=-1)


def rotate_every_two(x):
    x1, x2 = x[..., ::2], x[..., 1::2]
    return torch.stack((-x2, x1), dim=-1).flatten(-2)


class Llama(nn.Module):
    """HF LLaMA: q/k/v_proj, GQA repeat_kv (expand + reshape), cos/sin caches
    sliced and gathered by position_ids, rotate_half, finfo.min triu mask,
    softmax in float32, o_proj. Options: qwen2 (q/k/v biases, mask by
    expand + where, scale as Mul); bad: a mask shifted by one (not causal)."""

    def __init__(self, bias=False, where_mask=False, kv=KV, diag=1, scale=None):
        super().__init__()
        self.kv, self.where_mask, self.diag, self.scale = kv, where_mask, diag, scale
        self.q_proj = nn.Linear(E, H * D, bias=bias)
        self.k_proj = nn.Linear(E, kv * D, bias=bias)
        self.v_proj = nn.Linear(E, kv * D, bias=bias)
        self.o_proj = nn.Linear(H * D, E, bias=False)
        inv_freq = 1.0 / (10000 ** (torch.arange(0, D, 2).float() / D))
        t = torch.arange(64).float()
        emb = torch.cat([torch.outer(t, inv_freq)] * 2, dim=-1)
        self.register_buffer("cos_cached", emb.cos(), persistent=False)
        self.register_buffer("sin_cached", emb.sin(), persistent=False)

    def forward(self, x):
        b, l, _ = x.shape
        pos = torch.arange(l).unsqueeze(0)
        q = self.q_proj(x).view(b, l, H, D).transpose(1, 2)
        k = self.k_proj(x).view(b, l, self.kv, D).transpose(1, 2)
        v = self.v_proj(x).view(b, l, self.kv, D).transpose(1, 2)
        cos = self.cos_cached[:l][pos].unsqueeze(1)
        sin = self.sin_cached[:l][pos].unsqueeze(1)
        q = q * cos + rotate_half(q) * sin
        k = k * cos + rotate_half(k) * sin
        rep = H // self.kv
        k = k[:, :, None, :, :].expand(b, self.kv, rep, l, D).reshape(b, H, l, D)
        v = v[:, :, None, :, :].expand(b, self.kv, rep, l, D).reshape(b, H, l, D)
        if self.scale is None:
            s = torch.matmul(q, k.transpose(2, 3)) / math.sqrt(D)
        else:
            s = torch.matmul(q, k.transpose(2, 3)) * self.scale
        mn = torch.finfo(torch.float32).min
        if self.where_mask:
            i = torch.arange(l)
            keep = (i[None, :] <= i[:, None] + (self.diag - 1))[None, None].expand(b, 1, l, l)
            mask = torch.where(keep, torch.zeros(()), torch.full((), mn))
        else:
            mask = torch.triu(torch.full((l, l), mn), diagonal=self.diag)[None, None]
        s = s + mask
        p = F.softmax(s, dim=-1, dtype=torch.float32).to(q.dtype)
        o = torch.matmul(p, v).transpose(1, 2).contiguous().reshape(b, l, H * D)
        return self.o_proj(o)


class LlamaHfCache(nn.Module):
    """HF LLaMA's own RoPE: [1, 1, P, d] cos/sin caches sliced to the key length
    along axis 2, squeeze(1).squeeze(0) (exports If: the sliced length is
    unknown to ONNX shape inference), gathered by position_ids [1, L] (from
    arange(l).unsqueeze(0).view(-1, l), or a graph input when `ids`) and
    unsqueezed for the heads axis; applied to q and to the kv heads before
    repeat_kv. bad: the sin cache is off by 1e-3 in its last row, so it is not
    sin(p * f) and must not be read as RoPE."""

    def __init__(self, ids=False, bad=False):
        super().__init__()
        self.ids = ids
        self.q_proj = nn.Linear(E, H * D, bias=False)
        self.k_proj = nn.Linear(E, KV * D, bias=False)
        self.v_proj = nn.Linear(E, KV * D, bias=False)
        self.o_proj = nn.Linear(H * D, E, bias=False)
        inv_freq = 1.0 / (10000 ** (torch.arange(0, D, 2).float() / D))
        freqs = torch.outer(torch.arange(64, dtype=torch.float32), inv_freq)
        emb = torch.cat((freqs, freqs), dim=-1)
        sin = emb.sin()
        if bad:
            sin[-1] += 1e-3
        self.register_buffer("cos_cached", emb.cos()[None, None, :, :], persistent=False)
        self.register_buffer("sin_cached", sin[None, None, :, :], persistent=False)

    def forward(self, x, position_ids=None):
        b, l, _ = x.shape
        if position_ids is None:
            position_ids = torch.arange(l).unsqueeze(0).view(-1, l)
        q = self.q_proj(x).view(b, l, H, D).transpose(1, 2)
        k = self.k_proj(x).view(b, l, KV, D).transpose(1, 2)
        v = self.v_proj(x).view(b, l, KV, D).transpose(1, 2)
        kv_len = k.shape[-2]
        cos = self.cos_cached[:, :, :kv_len, ...].to(dtype=v.dtype).squeeze(1).squeeze(0)
        sin = self.sin_cached[:, :, :kv_len, ...].to(dtype=v.dtype).squeeze(1).squeeze(0)
        cos, sin = cos[position_ids].unsqueeze(1), sin[position_ids].unsqueeze(1)
        q = (q * cos) + (rotate_half(q) * sin)
        k = (k * cos) + (rotate_half(k) * sin)
        rep = H // KV
        k = k[:, :, None, :, :].expand(b, KV, rep, l, D).reshape(b, H, l, D)
        v = v[:, :, None, :, :].expand(b, KV, rep, l, D).reshape(b, H, l, D)
        s = torch.matmul(q, k.transpose(2, 3)) / math.sqrt(D)
        s = s + torch.triu(torch.full((l, l), torch.finfo(torch.float32).min), diagonal=1)[None, None]
        p = F.softmax(s, dim=-1, dtype=torch.float32).to(q.dtype)
        o = torch.matmul(p, v).transpose(1, 2).contiguous().reshape(b, l, H * D)
        return self.o_proj(o)


class GptJ(nn.Module):
    """GPT-J: interleaved RoPE (x[..., ::2], stack, flatten) on computed
    angles, bool tril mask through masked_fill, scores / sqrt(d) after the
    masking. bad: the mask keeps the future (triu). rotary_dim: HF GPT-J's partial
    rotary (the first rotary_dim features of each head rotated, the rest passed
    through, on [B, L, H, d] before the head transpose)."""

    def __init__(self, bad=False, rotary_dim=D):
        super().__init__()
        self.bad, self.rd = bad, rotary_dim
        self.q_proj = nn.Linear(E, E, bias=False)
        self.k_proj = nn.Linear(E, E, bias=False)
        self.v_proj = nn.Linear(E, E, bias=False)
        self.out_proj = nn.Linear(E, E, bias=False)
        rd = rotary_dim
        self.register_buffer("inv_freq", 1.0 / (10000 ** (torch.arange(0, rd, 2).float() / rd)))
        self.register_buffer("bias", torch.tril(torch.ones(64, 64, dtype=torch.bool))[None, None])

    def forward(self, x):
        b, l, _ = x.shape
        q = self.q_proj(x).view(b, l, H, D)
        k = self.k_proj(x).view(b, l, H, D)
        v = self.v_proj(x).view(b, l, H, D).permute(0, 2, 1, 3)
        f = torch.arange(l).float()[:, None] * self.inv_freq[None, :]
        e = torch.stack((f, f), dim=-1).flatten(-2)[None, :, None, :]

        def rope(y):
            r = y[..., : self.rd]
            r = r * e.cos() + rotate_every_two(r) * e.sin()
            return r if self.rd == D else torch.cat((r, y[..., self.rd :]), dim=-1)

        q, k = rope(q).permute(0, 2, 1, 3), rope(k).permute(0, 2, 1, 3)
        s = torch.matmul(q, k.transpose(-1, -2))
        keep = self.bias[:, :, :l, :l]
        if self.bad:
            keep = ~keep
        s = s.masked_fill(~keep, torch.finfo(s.dtype).min)
        s = s / torch.sqrt(torch.tensor(D, dtype=torch.float32))
        p = F.softmax(s, dim=-1)
        o = torch.matmul(p, v).permute(0, 2, 1, 3).contiguous().view(b, l, E)
        return self.out_proj(o)


class MetaPairs(nn.Module):
    """Meta-LLaMA / GPT-J's complex-multiply RoPE: x1 = x[..., 0::2],
    x2 = x[..., 1::2], stack(x1*c - x2*s, x1*s + x2*c).flatten(-2) with c, s of
    the pair angles [L, d/2] over a float arange; a bool tril mask through
    where. bad: the pair products swapped (x1*s - x2*c), not a rotation."""

    def __init__(self, bad=False):
        super().__init__()
        self.bad = bad
        self.wq, self.wk, self.wv, self.wo = (nn.Linear(E, E, bias=False) for _ in range(4))
        self.register_buffer("inv_freq", 1.0 / (10000 ** (torch.arange(0, D, 2).float() / D)))

    def rotate(self, x, c, s):
        x1, x2 = x[..., 0::2], x[..., 1::2]
        if self.bad:
            return torch.stack((x1 * s - x2 * c, x1 * c + x2 * s), dim=-1).flatten(-2)
        return torch.stack((x1 * c - x2 * s, x1 * s + x2 * c), dim=-1).flatten(-2)

    def forward(self, x):
        b, l, _ = x.shape
        ang = torch.arange(l, dtype=torch.float32)[:, None] * self.inv_freq[None, :]
        c, s = ang.cos()[:, None, :], ang.sin()[:, None, :]
        q = self.rotate(self.wq(x).view(b, l, H, D), c, s).transpose(1, 2)
        k = self.rotate(self.wk(x).view(b, l, H, D), c, s).transpose(1, 2)
        v = self.wv(x).view(b, l, H, D).transpose(1, 2)
        keep = torch.ones(l, l, dtype=torch.bool).tril()
        sc = torch.where(keep, q @ k.transpose(-1, -2) / math.sqrt(D), torch.tensor(float("-inf")))
        o = (sc.softmax(-1) @ v).transpose(1, 2).reshape(b, l, E)
        return self.wo(o)


class Timm(nn.Module):
    """timm ViT attention: one qkv Linear, reshape [B, N, 3, H, d], permute,
    unbind; q k^T * scale. bad: permute that swaps heads and head dims."""

    def __init__(self, bad=False):
        super().__init__()
        self.bad = bad
        self.qkv = nn.Linear(E, 3 * E)
        self.proj = nn.Linear(E, E)
        self.scale = D**-0.5

    def forward(self, x):
        b, n, c = x.shape
        qkv = self.qkv(x).reshape(b, n, 3, H, D).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)
        if self.bad:  # reads [b, n, 3, d, h]: not the head split
            q, k, v = self.qkv(x).reshape(b, n, 3, D, H).permute(2, 0, 4, 1, 3).unbind(0)
        a = (q @ k.transpose(-2, -1)) * self.scale
        a = a.softmax(dim=-1)
        x = (a @ v).transpose(1, 2).reshape(b, n, c)
        return self.proj(x)


class Clip(nn.Module):
    """CLIP: biased q/k/v, q scaled before the product, bmm over [B*H, N, d]."""

    def __init__(self, bad=False):
        super().__init__()
        self.bad = bad
        self.q_proj, self.k_proj, self.v_proj, self.out_proj = (nn.Linear(E, E) for _ in range(4))
        self.scale = D**-0.5

    def shape(self, t, n, b):
        return t.view(b, n, H, D).transpose(1, 2).contiguous()

    def forward(self, x):
        b, n, _ = x.shape
        q = self.q_proj(x) * self.scale
        k, v = self.shape(self.k_proj(x), n, b), self.shape(self.v_proj(x), n, b)
        q = self.shape(q, n, b).view(b * H, n, D)
        k, v = k.view(b * H, n, D), v.view(b * H, n, D)
        w = torch.bmm(q, k.transpose(1, 2))
        if self.bad:  # a per-head scale: not a scalar
            w = w * torch.arange(1, b * H + 1).float()[:, None, None]
        w = F.softmax(w, dim=-1)
        o = torch.bmm(w, v).view(b, H, n, D).transpose(1, 2).reshape(b, n, E)
        return self.out_proj(o)


class Mha(nn.Module):
    """nn.MultiheadAttention (packed in_proj), seq-first or batch-first, in an
    nn.TransformerEncoderLayer when `layer`."""

    def __init__(self, batch_first=False, layer=False, causal=False):
        super().__init__()
        self.batch_first, self.layer, self.causal = batch_first, layer, causal
        if layer:
            self.m = nn.TransformerEncoderLayer(E, H, 64, dropout=0.0, batch_first=batch_first, norm_first=True)
        else:
            self.m = nn.MultiheadAttention(E, H, batch_first=batch_first)

    def forward(self, x):
        l = x.shape[0 if not self.batch_first else 1]
        mask = None
        if self.causal:
            mask = torch.triu(torch.full((l, l), float("-inf")), diagonal=1)
        if self.layer:
            return self.m(x, src_mask=mask)
        return self.m(x, x, x, attn_mask=mask, need_weights=False)[0]


class NeoX(nn.Module):
    """GPT-NeoX: one query_key_value Linear with bias packed per head
    ([H, 3*d]: q_h, k_h, v_h, split by slicing), PARTIAL rotary (the first d/2
    features of each head rotated, the rest passed through), scores by
    baddbmm(zeros, q, k^T, alpha=1/sqrt(d)) over [B*H, L, d] viewed back as
    [B, H, L, L], where(sliced bool tril buffer, scores, finfo.min) plus the
    additive mask of an all-ones attention_mask. bad: the pass-through part
    is the rotated slice again (x[..., :r] twice), not x[..., r:]."""

    def __init__(self, bad=False):
        super().__init__()
        self.bad, self.r = bad, D // 2
        self.query_key_value = nn.Linear(E, 3 * E)
        self.dense = nn.Linear(E, E)
        self.register_buffer("inv_freq", 1.0 / (10000 ** (torch.arange(0, self.r, 2).float() / self.r)))
        self.register_buffer("bias", torch.tril(torch.ones(64, 64, dtype=torch.bool))[None, None])

    def rope(self, x, cos, sin):
        rot = x[..., : self.r]
        rest = x[..., : self.r] if self.bad else x[..., self.r :]
        return torch.cat((rot * cos + rotate_half(rot) * sin, rest), dim=-1)

    def forward(self, x):
        b, l, _ = x.shape
        qkv = self.query_key_value(x).view(b, l, H, 3 * D)
        q, k, v = (qkv[..., i * D : (i + 1) * D].permute(0, 2, 1, 3) for i in range(3))
        f = torch.einsum("i,j->ij", torch.arange(l).float(), self.inv_freq)
        e = torch.cat((f, f), dim=-1)
        q, k = self.rope(q, e.cos(), e.sin()), self.rope(k, e.cos(), e.sin())
        lq, lk = q.shape[-2], k.shape[-2]
        zeros = torch.zeros(b * H, lq, lk, dtype=q.dtype)
        s = torch.baddbmm(zeros, q.reshape(b * H, lq, D), k.reshape(b * H, lk, D).transpose(1, 2),
                          beta=1.0, alpha=1.0 / math.sqrt(D)).view(b, H, lq, lk)
        s = torch.where(self.bias[:, :, lk - lq : lk, :lk], s, torch.tensor(torch.finfo(s.dtype).min))
        s = s + (1.0 - torch.ones(b, lk)[:, None, None, :]) * torch.finfo(s.dtype).min
        o = torch.matmul(F.softmax(s, dim=-1), v).permute(0, 2, 1, 3).reshape(b, l, E)
        return self.dense(o)


MODELS = {
    "llama": lambda: Llama(),
    "llama-mha": lambda: Llama(kv=H),
    "qwen2": lambda: Llama(bias=True, where_mask=True, scale=D**-0.5),
    "llama-bad-mask": lambda: Llama(diag=2),
    "qwen2-bad-mask": lambda: Llama(bias=True, where_mask=True, scale=D**-0.5, diag=2),
    "llama-bad-scale": lambda: Llama(scale=D**-0.5 * 1.25),
    "llama-hf-cache": lambda: LlamaHfCache(),
    "llama-hf-cache-ids": lambda: LlamaHfCache(ids=True),
    "llama-hf-cache-bad-sin": lambda: LlamaHfCache(bad=True),
    "gptj": lambda: GptJ(),
    "gptj-bad-mask": lambda: GptJ(bad=True),
    "gptj-partial": lambda: GptJ(rotary_dim=D // 2),
    "pairs": lambda: MetaPairs(),
    "pairs-bad-rot": lambda: MetaPairs(bad=True),
    "timm": lambda: Timm(),
    "timm-bad-perm": lambda: Timm(bad=True),
    "clip": lambda: Clip(),
    "clip-bad-scale": lambda: Clip(bad=True),
    "mha": lambda: Mha(),
    "mha-bf": lambda: Mha(batch_first=True),
    "mha-causal": lambda: Mha(causal=True),
    "encoder-layer": lambda: Mha(layer=True),
    "encoder-layer-bf": lambda: Mha(batch_first=True, layer=True),
    "neox": lambda: NeoX(),
    "neox-bad-rest": lambda: NeoX(bad=True),
}


def main():
    name, out, npy_dir = sys.argv[1], sys.argv[2], (sys.argv[3] if len(sys.argv) > 3 else None)
    m = MODELS[name]().eval()
    seq_first = name.startswith(("mha", "encoder-layer")) and not name.endswith("-bf")
    x = torch.randn((7, 1, E) if seq_first else (1, 7, E))
    axes = {0: "n"} if seq_first else {1: "n"}
    opset = 17 if name.startswith(("qwen2", "timm", "llama-hf")) else 13 if name.startswith("neox") else 14
    args, names, dyn = (x,), ["x"], {"x": axes, "y": axes}
    if getattr(m, "ids", False):  # position ids as a graph input [1, n], not in order
        ids = torch.tensor([[6, 0, 3, 1, 5, 2, 4]])
        args, names, dyn = (x, ids), ["x", "position_ids"], dict(dyn, position_ids={1: "n"})
    if npy_dir:
        import os
        import numpy as np
        os.makedirs(os.path.join(npy_dir, "ref"), exist_ok=True)
        for n, a in zip(names, args):
            np.save(os.path.join(npy_dir, n + ".npy"), a.numpy())
        with torch.no_grad():
            np.save(os.path.join(npy_dir, "ref", "y.npy"), m(*args).numpy())
    # Grad enabled: under no_grad torch 1.13's MHA takes a fused path with no export.
    # GPT-NeoX is exported as models/variants/neox.py is: without constant folding.
    torch.onnx.export(m, args, out, input_names=names, output_names=["y"], dynamic_axes=dyn, opset_version=opset,
                      do_constant_folding=not name.startswith("neox"))


if __name__ == "__main__":
    main()
