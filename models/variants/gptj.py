"""ETA-VLA variant `gptj`: GPT-J/NeoX-flavoured LLM, timm-flavoured ViT, opset 14.

- ViT, timm-style: patch embedding by F.unfold + Linear, learnable position embedding, no
  class token, one fused qkv Linear split by reshape/permute/unbind, scores
  `(q @ k^T) * scale`, tanh-GELU (nn.GELU(approximate='tanh')), final LayerNorm. At opset 14
  every nn.LayerNorm exports decomposed (ReduceMean/Sub/Pow/Sqrt/Div).
- TFM: pre-LN blocks around nn.MultiheadAttention(batch_first=True) over the frame axis,
  time-weighted sum as (x * w).sum / w.sum.
- Projector: Linear, tanh-GELU, Linear.
- LLM (Meta/GPT-J naming: wq/wk/wv/wo, w1/w2/w3): RMSNorm `x / sqrt(mean(x*x) + eps) * g`,
  interleaved-pair RoPE (x[..., 0::2], x[..., 1::2], stack(..., -1).flatten(-2)) on float
  positions from torch.arange(L, dtype=float32), boolean torch.tril mask applied with
  masked_fill(~mask, -inf), scores divided by math.sqrt(hd) after q @ k^T, SwiGLU with
  SiLU written x * sigmoid(x).
- Action decoder: pre-LN blocks of nn.MultiheadAttention with batch_first=False (sequence
  first: transposes around it); the cross-attention reads the LLM width directly
  (kdim = vdim = 128 != 64: separate q/k/v projection weights).

Token layout: all C*T visual tokens (camera-major) BEFORE all text, no view tags:
[vis_0]...[vis_{C-1}][text_ids].
"""

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from . import common

FRAMES, CAMERAS, IMAGE, PATCH = 3, 3, 32, 8
GRID = IMAGE // PATCH
PATCHES = GRID * GRID
VIT_W, VIT_LAYERS, VIT_HEADS, VIT_MLP = 64, 2, 4, 256
LLM_W, LLM_LAYERS, LLM_HEADS, LLM_FFN, VOCAB = 128, 3, 4, 344, 256
HEAD_DIM = LLM_W // LLM_HEADS
DEC_W, DEC_HEADS, DEC_FFN, TRAJ = 64, 4, 256, 8
VISUAL = CAMERAS * PATCHES

INFO = common.VariantInfo(
    name="gptj",
    summary="GPT-J interleaved RoPE on float arange, bool tril + masked_fill(-inf), "
            "Div/Sqrt RMSNorm, scale by Div after QK^T, timm ViT (unfold+Linear patches, "
            "fused qkv unbind, tanh-GELU), nn.MultiheadAttention TFM and decoder "
            "(batch_first both ways, kdim != embed_dim); visual before text, no tags; opset 14",
    opset=14, frames=FRAMES, cameras=CAMERAS, image_size=IMAGE, vocab=VOCAB,
    llm_layers=LLM_LAYERS, llm_width=LLM_W, traj_len=TRAJ, visual_tokens=VISUAL,
    min_text_len=1, default_text_len=24)


def view_ids(text_len: int) -> torch.Tensor:
    return common.view_ids_from_segments([(PATCHES, c) for c in range(CAMERAS)]
                                         + [(text_len, -1)])


# ----------------------------------------------------------------------------- timm ViT

class UnfoldPatchEmbed(nn.Module):
    def __init__(self):
        super().__init__()
        self.proj = nn.Linear(3 * PATCH * PATCH, VIT_W)

    def forward(self, x):  # [N, 3, H, W] -> [N, GRID*GRID, VIT_W]
        cols = F.unfold(x, kernel_size=PATCH, stride=PATCH)   # [N, 3*P*P, GRID*GRID]
        return self.proj(cols.transpose(1, 2))


class FusedQkvAttention(nn.Module):
    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads = num_heads
        self.scale = (dim // num_heads) ** -0.5
        self.qkv = nn.Linear(dim, dim * 3)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x):
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.num_heads, C // self.num_heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)
        attn = ((q @ k.transpose(-2, -1)) * self.scale).softmax(dim=-1)
        return self.proj((attn @ v).transpose(1, 2).reshape(B, N, C))


class TanhMlp(nn.Module):
    def __init__(self, dim: int, hidden: int, out: int):
        super().__init__()
        self.fc1, self.act, self.fc2 = nn.Linear(dim, hidden), nn.GELU(approximate="tanh"), \
            nn.Linear(hidden, out)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class TimmBlock(nn.Module):
    def __init__(self):
        super().__init__()
        self.norm1, self.attn = nn.LayerNorm(VIT_W, eps=1e-6), FusedQkvAttention(VIT_W, VIT_HEADS)
        self.norm2, self.mlp = nn.LayerNorm(VIT_W, eps=1e-6), TanhMlp(VIT_W, VIT_MLP, VIT_W)

    def forward(self, x):
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class TimmViT(nn.Module):
    def __init__(self):
        super().__init__()
        self.patch_embed = UnfoldPatchEmbed()
        self.pos_embed = nn.Parameter(torch.randn(1, PATCHES, VIT_W) * 0.1)
        self.blocks = nn.Sequential(*(TimmBlock() for _ in range(VIT_LAYERS)))
        self.norm = nn.LayerNorm(VIT_W, eps=1e-6)

    def forward(self, x):
        return self.norm(self.blocks(self.patch_embed(x) + self.pos_embed))


# ----------------------------------------------------------------------------- TFM

class MhaBlock(nn.Module):
    """Pre-LN self-attention block around nn.MultiheadAttention (batch first)."""

    def __init__(self):
        super().__init__()
        self.ln_1 = nn.LayerNorm(VIT_W)
        self.attn = nn.MultiheadAttention(VIT_W, VIT_HEADS, batch_first=True)
        self.ln_2 = nn.LayerNorm(VIT_W)
        self.mlp = TanhMlp(VIT_W, VIT_MLP, VIT_W)

    def forward(self, x):
        y = self.ln_1(x)
        x = x + self.attn(y, y, y, need_weights=False)[0]
        return x + self.mlp(self.ln_2(x))


class TemporalFusion(nn.Module):
    def __init__(self):
        super().__init__()
        self.frame_embed = nn.Parameter(torch.randn(1, FRAMES, VIT_W) * 0.1)
        self.block = MhaBlock()
        self.frame_weight = nn.Parameter(1 + 0.1 * torch.rand(FRAMES))

    def forward(self, x):  # [B, F, w] -> [B, w]
        x = self.block(x + self.frame_embed)
        w = self.frame_weight
        return (x * w[None, :, None]).sum(dim=1) / w.sum()


# ----------------------------------------------------------------------------- LLM

class RMSNorm(nn.Module):
    def __init__(self, dim: int, eps: float = 1e-5):
        super().__init__()
        self.g = nn.Parameter(torch.ones(dim))
        self.eps = eps

    def forward(self, x):
        return x / torch.sqrt((x * x).mean(-1, keepdim=True) + self.eps) * self.g


def rope_angles(positions, inv_freq):
    """positions: float [L] -> cos, sin [L, hd/2] (pair i rotates by pos * inv_freq[i])."""
    ang = positions[:, None] * inv_freq[None, :]
    return torch.cos(ang), torch.sin(ang)


def rotate_pairs(x, cos, sin):
    """GPT-J RoPE: rotate each (x[2i], x[2i+1]) pair; x [B, H, L, hd]."""
    x1, x2 = x[..., 0::2], x[..., 1::2]
    return torch.stack((x1 * cos - x2 * sin, x1 * sin + x2 * cos), dim=-1).flatten(-2)


class CausalSelfAttention(nn.Module):
    def __init__(self):
        super().__init__()
        self.n_head, self.head_dim = LLM_HEADS, HEAD_DIM
        self.wq = nn.Linear(LLM_W, LLM_W, bias=False)
        self.wk = nn.Linear(LLM_W, LLM_W, bias=False)
        self.wv = nn.Linear(LLM_W, LLM_W, bias=False)
        self.wo = nn.Linear(LLM_W, LLM_W, bias=False)

    def forward(self, x, cos, sin, keep_mask):
        B, T, C = x.shape
        q = self.wq(x).view(B, T, self.n_head, self.head_dim).transpose(1, 2)
        k = self.wk(x).view(B, T, self.n_head, self.head_dim).transpose(1, 2)
        v = self.wv(x).view(B, T, self.n_head, self.head_dim).transpose(1, 2)
        q, k = rotate_pairs(q, cos, sin), rotate_pairs(k, cos, sin)
        att = (q @ k.transpose(-2, -1)) / math.sqrt(self.head_dim)
        att = att.masked_fill(~keep_mask, float("-inf")).softmax(dim=-1)
        return self.wo((att @ v).transpose(1, 2).reshape(B, T, C))


class FeedForward(nn.Module):
    def __init__(self):
        super().__init__()
        self.w1 = nn.Linear(LLM_W, LLM_FFN, bias=False)
        self.w2 = nn.Linear(LLM_FFN, LLM_W, bias=False)
        self.w3 = nn.Linear(LLM_W, LLM_FFN, bias=False)

    def forward(self, x):
        a = self.w1(x)
        return self.w2(a * torch.sigmoid(a) * self.w3(x))


class Block(nn.Module):
    def __init__(self):
        super().__init__()
        self.attention_norm, self.attention = RMSNorm(LLM_W), CausalSelfAttention()
        self.ffn_norm, self.feed_forward = RMSNorm(LLM_W), FeedForward()

    def forward(self, x, cos, sin, keep_mask):
        x = x + self.attention(self.attention_norm(x), cos, sin, keep_mask)
        return x + self.feed_forward(self.ffn_norm(x))


def tril_mask(n):
    return torch.tril(torch.ones(n, n, dtype=torch.bool))


class Transformer(nn.Module):
    def __init__(self):
        super().__init__()
        self.tok_embeddings = nn.Embedding(VOCAB, LLM_W)
        self.layers = nn.ModuleList(Block() for _ in range(LLM_LAYERS))
        self.norm = RMSNorm(LLM_W)
        self.register_buffer("inv_freq", 1.0 / (10000.0 ** (
            torch.arange(0, HEAD_DIM, 2, dtype=torch.float32) / HEAD_DIM)))

    def forward(self, x, view_ids=None, specs: Sequence = ()):
        n = x.shape[1]
        positions = torch.arange(n, dtype=torch.float32)
        cos, sin = rope_angles(positions, self.inv_freq)
        state = {"pos": positions, "cos": cos, "sin": sin, "mask": tril_mask(n)}

        def step(i, layer, h):
            return layer(h, state["cos"], state["sin"], state["mask"])

        def select(spec, layer, h, vids):
            a = layer.attention
            return common.ilsa_select(spec, h, vids, layer.attention_norm, a.wq, a.wk,
                                      a.n_head, a.n_head, a.head_dim)

        def shrink(keep):
            state["pos"] = state["pos"][keep]
            state["cos"], state["sin"] = rope_angles(state["pos"], self.inv_freq)
            state["mask"] = tril_mask(len(keep))

        h, kept = common.run_llm_with_ilsa(self.layers, x, view_ids, specs, step, select, shrink)
        return self.norm(h), kept


# ----------------------------------------------------------------------------- decoder

class SeqFirstDecoderBlock(nn.Module):
    """Pre-LN: x += SelfAttn(LN(x)); x += CrossAttn(LN(x), mem); x += FFN(LN(x)).
    nn.MultiheadAttention in its default sequence-first layout."""

    def __init__(self):
        super().__init__()
        self.ln_sa = nn.LayerNorm(DEC_W)
        self.self_attn = nn.MultiheadAttention(DEC_W, DEC_HEADS)
        self.ln_ca = nn.LayerNorm(DEC_W)
        self.cross_attn = nn.MultiheadAttention(DEC_W, DEC_HEADS, kdim=LLM_W, vdim=LLM_W)
        self.ln_ff = nn.LayerNorm(DEC_W)
        self.ffn = TanhMlp(DEC_W, DEC_FFN, DEC_W)

    def forward(self, x, mem):  # x [T_r, 1, D], mem [L, 1, LLM_W]
        y = self.ln_sa(x)
        x = x + self.self_attn(y, y, y, need_weights=False)[0]
        x = x + self.cross_attn(self.ln_ca(x), mem, mem, need_weights=False)[0]
        return x + self.ffn(self.ln_ff(x))


class GptjEtaVla(nn.Module):
    def __init__(self):
        super().__init__()
        self.vit = TimmViT()
        self.temporal = TemporalFusion()
        self.proj = TanhMlp(VIT_W, LLM_W, LLM_W)
        self.lm = Transformer()
        self.waypoint_queries = nn.Parameter(torch.randn(TRAJ, 1, DEC_W))
        self.dec = SeqFirstDecoderBlock()
        self.dec_norm = nn.LayerNorm(DEC_W)
        self.out = nn.Linear(DEC_W, 3)

    def sequence(self, images, text_ids):
        b, f, c = images.shape[:3]
        x = self.vit(images.reshape(b * f * c, 3, IMAGE, IMAGE))            # [F*C, T, w]
        x = x.reshape(f, c, PATCHES, VIT_W).transpose(0, 2).transpose(0, 1)  # [C, T, F, w]
        x = self.temporal(x.reshape(c * PATCHES, f, VIT_W))                 # [C*T, w]
        vis = self.proj(x)[None]
        return torch.cat((vis, self.lm.tok_embeddings(text_ids)), dim=1)

    def decode(self, h):
        x = self.dec(self.waypoint_queries, h.transpose(0, 1))
        return self.out(self.dec_norm(x)).transpose(0, 1)

    def forward(self, images, text_ids):
        return self.decode(self.lm(self.sequence(images, text_ids))[0])

    def forward_ilsa(self, images, text_ids, specs):
        h, kept = self.lm(self.sequence(images, text_ids), view_ids(text_ids.shape[1]), specs)
        return self.decode(h), kept


def build(seed: int = 0) -> GptjEtaVla:
    torch.manual_seed(seed)
    model = GptjEtaVla()
    gen = torch.Generator().manual_seed(seed + 1)
    common.normal_linears([m for m in model.lm.modules() if isinstance(m, nn.Linear)], gen)
    common.perturb_constant_params(model, gen)
    return model.eval()
