"""ETA-VLA variant `neox`: GPT-NeoX/Phi-flavoured LLM, a "patchify" LayerScale ViT, opset 13,
exported WITHOUT constant folding.

- ViT (hand-written, DeiT-III/CaiT flavour): patches by reshape + permute ("patchify") then a
  Linear, no class token, learned position embedding added after the projection; pre-LN
  blocks with LayerScale (`x + gamma * f(norm(x))`); one fused `qkv` Linear split by
  `chunk(3, -1)`, heads kept in the [B, N, H, hd] layout and contracted by
  `einsum("bnhd,bmhd->bhnm")` (the scale multiplied after), softmax written out as
  `e = exp(s); e / e.sum(-1)`, output by `einsum("bhnm,bmhd->bnhd")`; GELU written out as `x * 0.5 * (1 + erf(x * 0.7071...))`.
- TFM: one pre-LN block whose attention is written channels-first as in OpenAI's
  guided-diffusion QKVAttention: q, k, v as [B*H, hd, F], the scale split as d**-0.25 on
  both q and k, `einsum("bct,bcs->bts")` and `einsum("bts,bcs->bct")`; the time sum is
  softmax-weighted: `einsum("f,bfd->bd", softmax(logits), x)`.
- Projector: LayerNorm by `x.var(unbiased=False)` (`(x - mean) / sqrt(var + eps) * w + b`),
  Linear, GELU (nn.GELU), Linear.
- LLM, GPT-NeoX style: one fused `query_key_value` Linear WITH bias, packed per head
  ([H, 3*hd]: q_h, k_h, v_h) and split by slicing; PARTIAL rotary (rotary_ndims = hd/2,
  rotate_half on the first half, the rest passed through and concatenated back); cos/sin
  from an `einsum("i,j->ij")` outer product of the positions and inv_freq; scores by
  `torch.baddbmm(zeros, q, k^T, beta=1, alpha=1/norm_factor)` over [B*H, L, hd]; causal
  mask from a bool `tril` buffer [1, 1, P, P] sliced `[k-q:k, :k]` and applied by
  `torch.where(mask, scores, finfo.min)`; plus the HF additive padding mask
  `(1 - attention_mask) * finfo.min` of an all-ones attention_mask made in the forward (the
  model's inputs stay images and text_ids); RMSNorm as `x * rsqrt(sum(x^2) / d + eps) * w`
  (ReduceSum, no mean); Phi-3 style fused `gate_up_proj` then `chunk(2)`, SiLU written
  `gate / (1 + exp(-gate))`, times up.
- Action decoder: a hand-written post-LN layer, self-attention over the queries FIRST, then
  cross-attention whose k/v come from one fused `kv` Linear of the LLM states (chunk(2)),
  scores divided by `torch.sqrt(torch.tensor(hd))` (a Sqrt node: no constant folding), the
  max-shifted softmax written out (`e = exp(s - s.amax(-1)); e / e.sum(-1)`); ReLU MLP;
  Linear head.

Token layout: the two cameras around the text: [vis_0][text_ids][vis_1], no view tags.
"""

import math
from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from . import common

FRAMES, CAMERAS, IMAGE, PATCH = 3, 2, 32, 8
GRID = IMAGE // PATCH
PATCHES = GRID * GRID
VIT_W, VIT_LAYERS, VIT_HEADS, VIT_MLP = 64, 2, 4, 256
LLM_W, LLM_LAYERS, LLM_HEADS, LLM_FFN, VOCAB = 128, 3, 4, 344, 256
HEAD_DIM = LLM_W // LLM_HEADS
ROTARY_DIM = HEAD_DIM // 2
MAX_POSITIONS = 128
DEC_W, DEC_HEADS, DEC_FFN, TRAJ = 64, 4, 256, 8
VISUAL = CAMERAS * PATCHES

INFO = common.VariantInfo(
    name="neox",
    summary="GPT-NeoX LLM (fused per-head query_key_value with bias, partial rotary "
            "hd/2 by einsum outer product, baddbmm alpha scale, sliced bool tril buffer + "
            "where(finfo.min), all-ones HF attention_mask, ReduceSum RMSNorm, fused "
            "gate_up_proj chunk), patchify+LayerScale ViT (einsum heads, erf GELU by hand), "
            "guided-diffusion split-scale channels-first TFM attention + softmax time "
            "weights, LayerNorm projector, self-attention-first decoder with fused kv; "
            "cameras around the text; opset 13, no constant folding",
    opset=13, frames=FRAMES, cameras=CAMERAS, image_size=IMAGE, vocab=VOCAB,
    llm_layers=LLM_LAYERS, llm_width=LLM_W, traj_len=TRAJ, visual_tokens=VISUAL,
    min_text_len=1, default_text_len=24, max_text_len=MAX_POSITIONS - VISUAL,
    constant_folding=False)


def view_ids(text_len: int) -> torch.Tensor:
    return common.view_ids_from_segments([(PATCHES, 0), (text_len, -1), (PATCHES, 1)])


def gelu_erf(x):
    return x * 0.5 * (1.0 + torch.erf(x * 0.7071067811865476))


# ----------------------------------------------------------------------------- ViT

class Patchify(nn.Module):
    """[N, 3, H, W] -> [N, GRID*GRID, P*P*3] by reshape + permute, then a Linear."""

    def __init__(self):
        super().__init__()
        self.linear = nn.Linear(PATCH * PATCH * 3, VIT_W)

    def forward(self, x):
        n = x.shape[0]
        x = x.reshape(n, 3, GRID, PATCH, GRID, PATCH).permute(0, 2, 4, 3, 5, 1)
        return self.linear(x.reshape(n, PATCHES, PATCH * PATCH * 3))


class EinsumSelfAttention(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads, self.hd = heads, dim // heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x):
        b, n, c = x.shape
        q, k, v = (t.reshape(b, n, self.heads, self.hd) for t in self.qkv(x).chunk(3, dim=-1))
        w = torch.einsum("bnhd,bmhd->bhnm", q, k) * (1.0 / math.sqrt(self.hd))
        e = w.exp()                       # softmax written out, without the max shift
        o = torch.einsum("bhnm,bmhd->bnhd", e / e.sum(-1, keepdim=True), v)
        return self.out(o.reshape(b, n, c))


class LayerScaleBlock(nn.Module):
    def __init__(self):
        super().__init__()
        self.ln_a, self.attn = nn.LayerNorm(VIT_W), EinsumSelfAttention(VIT_W, VIT_HEADS)
        self.gamma_a = nn.Parameter(torch.full((VIT_W,), 0.5))
        self.ln_m = nn.LayerNorm(VIT_W)
        self.fc_in, self.fc_out = nn.Linear(VIT_W, VIT_MLP), nn.Linear(VIT_MLP, VIT_W)
        self.gamma_m = nn.Parameter(torch.full((VIT_W,), 0.5))

    def forward(self, x):
        x = x + self.gamma_a * self.attn(self.ln_a(x))
        return x + self.gamma_m * self.fc_out(gelu_erf(self.fc_in(self.ln_m(x))))


class PatchifyViT(nn.Module):
    def __init__(self):
        super().__init__()
        self.patchify = Patchify()
        self.pos = nn.Parameter(torch.randn(PATCHES, VIT_W) * 0.1)
        self.blocks = nn.ModuleList(LayerScaleBlock() for _ in range(VIT_LAYERS))
        self.ln_post = nn.LayerNorm(VIT_W)

    def forward(self, x):
        x = self.patchify(x) + self.pos
        for blk in self.blocks:
            x = blk(x)
        return self.ln_post(x)


# ----------------------------------------------------------------------------- TFM

class ChannelsFirstAttention(nn.Module):
    """guided-diffusion QKVAttention: [B, F, w] -> [B, F, w] over [B*H, hd, F]."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.heads, self.hd = heads, dim // heads
        self.to_q, self.to_k, self.to_v = (nn.Linear(dim, dim) for _ in range(3))
        self.to_out = nn.Linear(dim, dim)

    def forward(self, x):
        b, t, c = x.shape

        def heads_first(y):  # [B, F, w] -> [B*H, hd, F]
            return y.transpose(1, 2).reshape(b * self.heads, self.hd, t)

        q, k, v = heads_first(self.to_q(x)), heads_first(self.to_k(x)), heads_first(self.to_v(x))
        scale = 1.0 / math.sqrt(math.sqrt(self.hd))
        w = torch.einsum("bct,bcs->bts", q * scale, k * scale).softmax(dim=-1)
        a = torch.einsum("bts,bcs->bct", w, v).reshape(b, c, t).transpose(1, 2)
        return self.to_out(a)


class TemporalFusion(nn.Module):
    def __init__(self):
        super().__init__()
        self.frame_pos = nn.Parameter(torch.randn(FRAMES, VIT_W) * 0.1)
        self.ln1, self.attn = nn.LayerNorm(VIT_W), ChannelsFirstAttention(VIT_W, VIT_HEADS)
        self.ln2 = nn.LayerNorm(VIT_W)
        self.mlp = nn.Sequential(nn.Linear(VIT_W, VIT_MLP), nn.GELU(), nn.Linear(VIT_MLP, VIT_W))
        self.time_logits = nn.Parameter(0.3 * torch.randn(FRAMES))

    def forward(self, x):  # [B, F, w] -> [B, w]
        x = x + self.frame_pos
        x = x + self.attn(self.ln1(x))
        x = x + self.mlp(self.ln2(x))
        return torch.einsum("f,bfd->bd", self.time_logits.softmax(0), x)


# ----------------------------------------------------------------------------- NeoX LLM

class SumRMSNorm(nn.Module):
    def __init__(self, d: int, eps: float = 1e-5):
        super().__init__()
        self.weight, self.eps, self.d = nn.Parameter(torch.ones(d)), eps, d

    def forward(self, x):
        return x * torch.rsqrt((x * x).sum(-1, keepdim=True) / self.d + self.eps) * self.weight


class PartialRotary(nn.Module):
    def __init__(self):
        super().__init__()
        self.register_buffer("inv_freq", 1.0 / (10000 ** (
            torch.arange(0, ROTARY_DIM, 2).float() / ROTARY_DIM)), persistent=False)

    def forward(self, positions):  # int64 [L] -> cos, sin [L, ROTARY_DIM]
        freqs = torch.einsum("i,j->ij", positions.to(torch.float32), self.inv_freq)
        emb = torch.cat((freqs, freqs), dim=-1)
        return emb.cos(), emb.sin()


def rotate_half(x):
    x1, x2 = x[..., :x.shape[-1] // 2], x[..., x.shape[-1] // 2:]
    return torch.cat((-x2, x1), dim=-1)


def apply_partial_rotary(x, cos, sin):  # x [B, H, L, hd]
    rot, keep = x[..., :ROTARY_DIM], x[..., ROTARY_DIM:]
    return torch.cat((rot * cos + rotate_half(rot) * sin, keep), dim=-1)


class NeoXAttention(nn.Module):
    def __init__(self):
        super().__init__()
        self.num_heads, self.head_size = LLM_HEADS, HEAD_DIM
        self.norm_factor = math.sqrt(HEAD_DIM)
        self.query_key_value = nn.Linear(LLM_W, 3 * LLM_W, bias=True)
        self.dense = nn.Linear(LLM_W, LLM_W, bias=True)
        self.register_buffer("bias", torch.tril(torch.ones(MAX_POSITIONS, MAX_POSITIONS,
                                                           dtype=torch.bool))
                             .view(1, 1, MAX_POSITIONS, MAX_POSITIONS), persistent=False)

    def split_qkv(self, h):  # [B, L, D] -> 3 x [B, H, L, hd]
        qkv = self.query_key_value(h)
        qkv = qkv.view(*qkv.shape[:-1], self.num_heads, 3 * self.head_size)
        hs = self.head_size
        return (qkv[..., :hs].permute(0, 2, 1, 3), qkv[..., hs:2 * hs].permute(0, 2, 1, 3),
                qkv[..., 2 * hs:].permute(0, 2, 1, 3))

    def forward(self, h, cos, sin, attention_mask):
        b, n, _ = h.shape
        q, k, v = self.split_qkv(h)
        q, k = apply_partial_rotary(q, cos, sin), apply_partial_rotary(k, cos, sin)
        q_len, k_len = q.shape[-2], k.shape[-2]
        causal = self.bias[:, :, k_len - q_len:k_len, :k_len]
        q = q.reshape(b * self.num_heads, q_len, self.head_size)
        k = k.reshape(b * self.num_heads, k_len, self.head_size)
        zeros = torch.zeros(b * self.num_heads, q_len, k_len, dtype=q.dtype)
        scores = torch.baddbmm(zeros, q, k.transpose(1, 2), beta=1.0,
                               alpha=(torch.tensor(1.0) / self.norm_factor))
        scores = scores.view(b, self.num_heads, q_len, k_len)
        mask_value = torch.tensor(torch.finfo(scores.dtype).min, dtype=scores.dtype)
        scores = torch.where(causal, scores, mask_value) + attention_mask
        out = torch.matmul(F.softmax(scores, dim=-1), v)
        return self.dense(out.permute(0, 2, 1, 3).reshape(b, n, LLM_W))


class VarLayerNorm(nn.Module):
    """LayerNorm by x.var(unbiased=False): (x - mean) / sqrt(var + eps) * w + b."""

    def __init__(self, d: int, eps: float = 1e-5):
        super().__init__()
        self.w, self.b, self.eps = nn.Parameter(torch.ones(d)), nn.Parameter(torch.zeros(d)), eps

    def forward(self, x):
        mu = x.mean(-1, keepdim=True)
        var = x.var(-1, keepdim=True, unbiased=False)
        return (x - mu) / torch.sqrt(var + self.eps) * self.w + self.b


def swish(x):
    return x / (1.0 + torch.exp(-x))


class GateUpMLP(nn.Module):
    def __init__(self):
        super().__init__()
        self.gate_up_proj = nn.Linear(LLM_W, 2 * LLM_FFN, bias=False)
        self.down_proj = nn.Linear(LLM_FFN, LLM_W, bias=False)

    def forward(self, x):
        gate, up = self.gate_up_proj(x).chunk(2, dim=-1)
        return self.down_proj(swish(gate) * up)


class NeoXLayer(nn.Module):
    def __init__(self):
        super().__init__()
        self.input_layernorm, self.attention = SumRMSNorm(LLM_W), NeoXAttention()
        self.post_attention_layernorm, self.mlp = SumRMSNorm(LLM_W), GateUpMLP()

    def forward(self, h, cos, sin, attention_mask):
        h = h + self.attention(self.input_layernorm(h), cos, sin, attention_mask)
        return h + self.mlp(self.post_attention_layernorm(h))


class NeoXModel(nn.Module):
    def __init__(self):
        super().__init__()
        self.embed_in = nn.Embedding(VOCAB, LLM_W)
        self.layers = nn.ModuleList(NeoXLayer() for _ in range(LLM_LAYERS))
        self.final_layer_norm = SumRMSNorm(LLM_W)
        self.rotary = PartialRotary()

    def forward(self, inputs_embeds, view_ids=None, specs: Sequence = ()):
        b, n, _ = inputs_embeds.shape
        state = {}

        def set_positions(pos):
            state["pos"] = pos
            state["cos"], state["sin"] = self.rotary(pos)
            # HF: a [B, L] padding mask of ones (nothing padded) made additive [B, 1, 1, L]
            ones = torch.ones(b, pos.shape[0], dtype=inputs_embeds.dtype)
            state["mask"] = (1.0 - ones[:, None, None, :]) * torch.finfo(inputs_embeds.dtype).min

        set_positions(torch.arange(n))

        def step(i, layer, h):
            return layer(h, state["cos"], state["sin"], state["mask"])

        def select(spec, layer, h, vids):
            a = layer.attention

            def part(x, j):  # the q (j=0) or k (j=1) projection with bias, [.., H*hd]
                qkv = a.query_key_value(x)
                qkv = qkv.view(*qkv.shape[:-1], a.num_heads, 3 * a.head_size)
                return qkv[..., j * a.head_size:(j + 1) * a.head_size].reshape(
                    *qkv.shape[:-2], a.num_heads * a.head_size)

            return common.ilsa_select(spec, h, vids, layer.input_layernorm,
                                      lambda x: part(x, 0), lambda x: part(x, 1),
                                      a.num_heads, a.num_heads, a.head_size)

        h, kept = common.run_llm_with_ilsa(self.layers, inputs_embeds, view_ids, specs, step,
                                           select, lambda keep: set_positions(state["pos"][keep]))
        return self.final_layer_norm(h), kept


# ----------------------------------------------------------------------------- decoder

class PlainAttention(nn.Module):
    """Multi-head attention, q from x, k/v from mem through one fused `kv` Linear."""

    def __init__(self, dim: int, mem_dim: int, heads: int):
        super().__init__()
        self.heads, self.hd = heads, dim // heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(mem_dim, 2 * dim)
        self.o = nn.Linear(dim, dim)

    def forward(self, x, mem):
        b, nq, c = x.shape
        nk = mem.shape[1]
        k, v = self.kv(mem).chunk(2, dim=-1)
        q = self.q(x).view(b, nq, self.heads, self.hd).transpose(1, 2)
        k = k.reshape(b, nk, self.heads, self.hd).transpose(1, 2)
        v = v.reshape(b, nk, self.heads, self.hd).transpose(1, 2)
        s = torch.matmul(q, k.transpose(-1, -2)) / torch.sqrt(torch.tensor(float(self.hd)))
        e = torch.exp(s - s.amax(-1, keepdim=True))      # the "safe" softmax written out
        o = torch.matmul(e / e.sum(-1, keepdim=True), v).transpose(1, 2).reshape(b, nq, c)
        return self.o(o)


class QueryDecoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.queries = nn.Parameter(torch.randn(1, TRAJ, DEC_W))
        self.self_attn, self.ln_self = PlainAttention(DEC_W, DEC_W, DEC_HEADS), nn.LayerNorm(DEC_W)
        self.cross_attn = PlainAttention(DEC_W, LLM_W, DEC_HEADS)
        self.ln_cross = nn.LayerNorm(DEC_W)
        self.ffn = nn.Sequential(nn.Linear(DEC_W, DEC_FFN), nn.ReLU(), nn.Linear(DEC_FFN, DEC_W))
        self.ln_ffn = nn.LayerNorm(DEC_W)
        self.head = nn.Linear(DEC_W, 3)

    def forward(self, h):  # h [1, L', LLM_W] -> [1, TRAJ, 3]
        x = self.queries
        x = self.ln_self(x + self.self_attn(x, x))
        x = self.ln_cross(x + self.cross_attn(x, h))
        x = self.ln_ffn(x + self.ffn(x))
        return self.head(x)


# ----------------------------------------------------------------------------- full model

class NeoXEtaVla(nn.Module):
    def __init__(self):
        super().__init__()
        self.vit = PatchifyViT()
        self.tfm = TemporalFusion()
        self.projector = nn.Sequential(VarLayerNorm(VIT_W), nn.Linear(VIT_W, LLM_W), nn.GELU(),
                                       nn.Linear(LLM_W, LLM_W))
        self.gpt_neox = NeoXModel()
        self.decoder = QueryDecoder()

    def inputs_embeds(self, images, text_ids):
        # images [1, F, C, 3, H, W] -> per camera [C, T, LLM_W]
        x = self.vit(images.flatten(0, 2))                          # [F*C, T, w], f*C + c
        x = x.reshape(FRAMES, CAMERAS * PATCHES, VIT_W).permute(1, 0, 2)
        vis = self.projector(self.tfm(x)).reshape(CAMERAS, PATCHES, LLM_W)
        text = self.gpt_neox.embed_in(text_ids[0])
        return torch.cat((vis[0], text, vis[1]), dim=0)[None]

    def forward(self, images, text_ids):
        return self.decoder(self.gpt_neox(self.inputs_embeds(images, text_ids))[0])

    def forward_ilsa(self, images, text_ids, specs):
        h, kept = self.gpt_neox(self.inputs_embeds(images, text_ids),
                                view_ids(text_ids.shape[1]), specs)
        return self.decoder(h), kept


def build(seed: int = 0) -> NeoXEtaVla:
    torch.manual_seed(seed)
    model = NeoXEtaVla()
    gen = torch.Generator().manual_seed(seed + 1)
    common.normal_linears([m for m in model.gpt_neox.modules() if isinstance(m, nn.Linear)], gen)
    common.perturb_constant_params(model, gen)
    return model.eval()
