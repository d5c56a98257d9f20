"""ETA-VLA variant `qwen2`: Qwen2-flavoured LLM, timm-flavoured erf-GELU ViT, opset 17.

- ViT, timm-style: Conv patch embedding (with bias), learnable position embedding, no
  class token, fused qkv Linear split by reshape/permute/unbind, q scaled by hd**-0.5
  *before* q @ k^T, exact (erf) GELU, final LayerNorm.
- TFM: nn.TransformerEncoderLayer(norm_first=False, batch_first=True) over the frame axis;
  the time-weighted sum is a broadcast MatMul of the normalised weights [1, 1, F] with the
  frames [B, F, w].
- Projector: Linear, GELU, Linear.
- LLM, Qwen2 style: q/k/v projections WITH bias (o_proj without), multi-query attention
  (1 kv head for 4 query heads, repeat_kv expand + reshape), rotary cos/sin computed in the
  forward from inv_freq and position_ids (a MatMul, newer HF style), rotate_half RoPE,
  scores `(q @ k^T) * scaling` (Mul by a constant), additive causal mask built from the
  position ids with expand + torch.where(finfo.min / 0), float32 softmax, HF RMSNorm, SiLU
  through nn.SiLU.
- Action decoder: nn.TransformerDecoderLayer(norm_first=True, batch_first=True), final
  LayerNorm, Linear head.

Token layout: text_ids = [prefix, 3 ids][one view-tag id per camera, cameras 0..C-1]
[instruction, >= 1 id]. The LLM sequence puts the cameras in the order CAMERA_ORDER =
(2, 0, 4, 1, 3), each as its tag token followed by its T visual tokens, BETWEEN the prefix
and the instruction: [prefix][tag_2][vis_2][tag_0][vis_0][tag_4][vis_4][tag_1][vis_1]
[tag_3][vis_3][instruction]. view_ids of visual tokens are their camera index (2, 0, ...).
"""

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from . import common

FRAMES, CAMERAS, IMAGE, PATCH = 3, 5, 32, 8
GRID = IMAGE // PATCH
PATCHES = GRID * GRID
VIT_W, VIT_LAYERS, VIT_HEADS, VIT_MLP = 64, 2, 4, 256
LLM_W, LLM_LAYERS, LLM_HEADS, LLM_KV_HEADS, LLM_FFN, VOCAB = 128, 3, 4, 1, 344, 256
PREFIX, TAG_LEN = 3, 1
CAMERA_ORDER = (2, 0, 4, 1, 3)
DEC_W, DEC_HEADS, DEC_FFN, TRAJ = 64, 4, 256, 8
VISUAL = CAMERAS * PATCHES
FIXED_TEXT = PREFIX + CAMERAS * TAG_LEN

INFO = common.VariantInfo(
    name="qwen2",
    summary="Qwen2 LLM (q/k/v bias, MQA repeat_kv, rotary by MatMul of inv_freq and "
            "position_ids, scale as Mul, expand+where finfo.min mask), timm ViT (Conv "
            "patches, fused qkv, q scaled first, erf GELU), TransformerEncoderLayer(post-LN) "
            "TFM + MatMul time sum, TransformerDecoderLayer(norm_first); visual between "
            "prefix and instruction, permuted cameras, view tags; opset 17",
    opset=17, frames=FRAMES, cameras=CAMERAS, image_size=IMAGE, vocab=VOCAB,
    llm_layers=LLM_LAYERS, llm_width=LLM_W, traj_len=TRAJ, visual_tokens=VISUAL,
    min_text_len=FIXED_TEXT + 1, default_text_len=24)


def view_ids(text_len: int) -> torch.Tensor:
    segs = [(PREFIX, -1)]
    for c in CAMERA_ORDER:
        segs += [(TAG_LEN, -1), (PATCHES, c)]
    return common.view_ids_from_segments(segs + [(text_len - FIXED_TEXT, -1)])


# ----------------------------------------------------------------------------- ViT

class Attention(nn.Module):
    def __init__(self, dim: int, num_heads: int):
        super().__init__()
        self.num_heads, self.head_dim = num_heads, dim // num_heads
        self.scale = self.head_dim ** -0.5
        self.qkv = nn.Linear(dim, dim * 3, bias=True)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x):
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.num_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)
        q = q * self.scale
        attn = (q @ k.transpose(-2, -1)).softmax(dim=-1)
        return self.proj((attn @ v).transpose(1, 2).reshape(B, N, C))


class Mlp(nn.Module):
    def __init__(self, dim: int, hidden: int, out: int):
        super().__init__()
        self.fc1, self.act, self.fc2 = nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, out)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class ViTBlock(nn.Module):
    def __init__(self):
        super().__init__()
        self.norm1, self.attn = nn.LayerNorm(VIT_W, eps=1e-6), Attention(VIT_W, VIT_HEADS)
        self.norm2, self.mlp = nn.LayerNorm(VIT_W, eps=1e-6), Mlp(VIT_W, VIT_MLP, VIT_W)

    def forward(self, x):
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class VisionTransformer(nn.Module):
    def __init__(self):
        super().__init__()
        self.patch_embed = nn.Conv2d(3, VIT_W, kernel_size=PATCH, stride=PATCH)
        self.pos_embed = nn.Parameter(torch.randn(1, PATCHES, VIT_W) * 0.1)
        self.blocks = nn.ModuleList(ViTBlock() for _ in range(VIT_LAYERS))
        self.norm = nn.LayerNorm(VIT_W, eps=1e-6)

    def forward(self, x):  # [N, 3, H, W] -> [N, T, w]
        x = self.patch_embed(x).flatten(2).transpose(1, 2) + self.pos_embed
        for blk in self.blocks:
            x = blk(x)
        return self.norm(x)


# ----------------------------------------------------------------------------- TFM

class TemporalFusion(nn.Module):
    def __init__(self):
        super().__init__()
        self.temporal_pos = nn.Parameter(torch.randn(FRAMES, VIT_W) * 0.1)
        self.layer = nn.TransformerEncoderLayer(VIT_W, VIT_HEADS, VIT_MLP, dropout=0.0,
                                                activation="gelu", batch_first=True,
                                                norm_first=False)
        self.temporal_weight = nn.Parameter(1 + 0.1 * torch.rand(FRAMES))

    def forward(self, x):  # [B, F, w] -> [B, w]
        x = self.layer(x + self.temporal_pos)
        w = self.temporal_weight / self.temporal_weight.sum()
        return torch.matmul(w.view(1, 1, FRAMES), x).squeeze(1)


# ----------------------------------------------------------------------------- Qwen2 LLM

class Qwen2RMSNorm(nn.Module):
    def __init__(self, hidden_size: int, eps: float = 1e-6):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(hidden_size))
        self.variance_epsilon = eps

    def forward(self, hidden_states):
        input_dtype = hidden_states.dtype
        hidden_states = hidden_states.to(torch.float32)
        variance = hidden_states.pow(2).mean(-1, keepdim=True)
        hidden_states = hidden_states * torch.rsqrt(variance + self.variance_epsilon)
        return self.weight * hidden_states.to(input_dtype)


class Qwen2RotaryEmbedding(nn.Module):
    def __init__(self, dim: int, base: float = 1000000.0):
        super().__init__()
        self.register_buffer("inv_freq", 1.0 / (base ** (
            torch.arange(0, dim, 2, dtype=torch.int64).float() / dim)), persistent=False)

    def forward(self, x, position_ids):  # position_ids [B, L] -> cos, sin [B, L, hd]
        inv = self.inv_freq[None, :, None].float().expand(position_ids.shape[0], -1, 1)
        freqs = (inv @ position_ids[:, None, :].float()).transpose(1, 2)
        emb = torch.cat((freqs, freqs), dim=-1)
        return emb.cos().to(x.dtype), emb.sin().to(x.dtype)


def rotate_half(x):
    half = x.shape[-1] // 2
    return torch.cat((-x[..., half:], x[..., :half]), dim=-1)


def repeat_kv(x, n_rep: int):
    b, kvh, slen, hd = x.shape
    if n_rep == 1:
        return x
    return x[:, :, None, :, :].expand(b, kvh, n_rep, slen, hd).reshape(b, kvh * n_rep, slen, hd)


class Qwen2Attention(nn.Module):
    def __init__(self):
        super().__init__()
        self.num_heads, self.num_key_value_heads = LLM_HEADS, LLM_KV_HEADS
        self.head_dim = LLM_W // LLM_HEADS
        self.scaling = self.head_dim ** -0.5
        self.q_proj = nn.Linear(LLM_W, LLM_HEADS * self.head_dim, bias=True)
        self.k_proj = nn.Linear(LLM_W, LLM_KV_HEADS * self.head_dim, bias=True)
        self.v_proj = nn.Linear(LLM_W, LLM_KV_HEADS * self.head_dim, bias=True)
        self.o_proj = nn.Linear(LLM_HEADS * self.head_dim, LLM_W, bias=False)

    def forward(self, hidden_states, position_embeddings, attention_mask):
        input_shape = hidden_states.shape[:-1]
        hidden_shape = (*input_shape, -1, self.head_dim)
        q = self.q_proj(hidden_states).view(hidden_shape).transpose(1, 2)
        k = self.k_proj(hidden_states).view(hidden_shape).transpose(1, 2)
        v = self.v_proj(hidden_states).view(hidden_shape).transpose(1, 2)
        cos, sin = position_embeddings
        cos, sin = cos.unsqueeze(1), sin.unsqueeze(1)
        q, k = (q * cos) + (rotate_half(q) * sin), (k * cos) + (rotate_half(k) * sin)
        n_rep = self.num_heads // self.num_key_value_heads
        k, v = repeat_kv(k, n_rep), repeat_kv(v, n_rep)
        attn = torch.matmul(q, k.transpose(2, 3)) * self.scaling + attention_mask
        attn = F.softmax(attn, dim=-1, dtype=torch.float32).to(q.dtype)
        out = torch.matmul(attn, v).transpose(1, 2).contiguous()
        return self.o_proj(out.reshape(*input_shape, -1))


class Qwen2MLP(nn.Module):
    def __init__(self):
        super().__init__()
        self.gate_proj = nn.Linear(LLM_W, LLM_FFN, bias=False)
        self.up_proj = nn.Linear(LLM_W, LLM_FFN, bias=False)
        self.down_proj = nn.Linear(LLM_FFN, LLM_W, bias=False)
        self.act_fn = nn.SiLU()

    def forward(self, x):
        return self.down_proj(self.act_fn(self.gate_proj(x)) * self.up_proj(x))


class Qwen2DecoderLayer(nn.Module):
    def __init__(self):
        super().__init__()
        self.input_layernorm, self.self_attn = Qwen2RMSNorm(LLM_W), Qwen2Attention()
        self.post_attention_layernorm, self.mlp = Qwen2RMSNorm(LLM_W), Qwen2MLP()

    def forward(self, h, position_embeddings, attention_mask):
        h = h + self.self_attn(self.input_layernorm(h), position_embeddings, attention_mask)
        return h + self.mlp(self.post_attention_layernorm(h))


def causal_mask_from_positions(position_ids, dtype):
    """[B, 1, L, L] additive: finfo.min where the key's position is after the query's."""
    b, n = position_ids.shape
    q_pos = position_ids[:, :, None].expand(b, n, n)
    k_pos = position_ids[:, None, :].expand(b, n, n)
    zero = torch.zeros((), dtype=dtype)
    neg = torch.full((), torch.finfo(dtype).min, dtype=dtype)
    return torch.where(k_pos > q_pos, neg, zero)[:, None, :, :]


class Qwen2Model(nn.Module):
    def __init__(self):
        super().__init__()
        self.embed_tokens = nn.Embedding(VOCAB, LLM_W)
        self.layers = nn.ModuleList(Qwen2DecoderLayer() for _ in range(LLM_LAYERS))
        self.norm = Qwen2RMSNorm(LLM_W)
        self.rotary_emb = Qwen2RotaryEmbedding(LLM_W // LLM_HEADS)

    def forward(self, inputs_embeds, view_ids=None, specs: Sequence = ()):
        position_ids = torch.arange(inputs_embeds.shape[1]).unsqueeze(0)
        state = {}

        def set_positions(pos):
            state["pe"] = self.rotary_emb(inputs_embeds, pos)
            state["mask"] = causal_mask_from_positions(pos, inputs_embeds.dtype)
            state["pos"] = pos

        set_positions(position_ids)

        def step(i, layer, h):
            return layer(h, state["pe"], state["mask"])

        def select(spec, layer, h, vids):
            a = layer.self_attn
            return common.ilsa_select(spec, h, vids, layer.input_layernorm, a.q_proj, a.k_proj,
                                      a.num_heads, a.num_key_value_heads, a.head_dim)

        h, kept = common.run_llm_with_ilsa(self.layers, inputs_embeds, view_ids, specs, step,
                                           select, lambda keep: set_positions(state["pos"][:, keep]))
        return self.norm(h), kept


# ----------------------------------------------------------------------------- full model

class Qwen2EtaVla(nn.Module):
    def __init__(self):
        super().__init__()
        self.visual = VisionTransformer()
        self.temporal = TemporalFusion()
        self.merger = Mlp(VIT_W, LLM_W, LLM_W)
        self.llm = Qwen2Model()
        self.query_embed = nn.Parameter(torch.randn(1, TRAJ, DEC_W))
        self.memory_proj = nn.Linear(LLM_W, DEC_W)
        self.decoder = nn.TransformerDecoderLayer(DEC_W, DEC_HEADS, DEC_FFN, dropout=0.0,
                                                  activation="gelu", batch_first=True,
                                                  norm_first=True)
        self.decoder_norm = nn.LayerNorm(DEC_W)
        self.head = nn.Linear(DEC_W, 3)

    def inputs_embeds(self, images, text_ids):
        frames = images.reshape(FRAMES * CAMERAS, 3, IMAGE, IMAGE)           # batch f*C + c
        x = self.visual(frames).reshape(FRAMES, CAMERAS * PATCHES, VIT_W).transpose(0, 1)
        vis = self.merger(self.temporal(x)).reshape(CAMERAS, PATCHES, LLM_W)  # per camera
        text = self.llm.embed_tokens(text_ids)[0]
        parts = [text[:PREFIX]]
        for c in CAMERA_ORDER:
            parts += [text[PREFIX + c * TAG_LEN:PREFIX + (c + 1) * TAG_LEN], vis[c]]
        parts.append(text[FIXED_TEXT:])
        return torch.cat(parts, dim=0).unsqueeze(0)

    def decode(self, h):
        x = self.decoder(self.query_embed, self.memory_proj(h))
        return self.head(self.decoder_norm(x))

    def forward(self, images, text_ids):
        return self.decode(self.llm(self.inputs_embeds(images, text_ids))[0])

    def forward_ilsa(self, images, text_ids, specs):
        h, kept = self.llm(self.inputs_embeds(images, text_ids), view_ids(text_ids.shape[1]),
                           specs)
        return self.decode(h), kept


def build(seed: int = 0) -> Qwen2EtaVla:
    torch.manual_seed(seed)
    model = Qwen2EtaVla()
    gen = torch.Generator().manual_seed(seed + 1)
    common.normal_linears([m for m in model.llm.modules() if isinstance(m, nn.Linear)], gen)
    common.perturb_constant_params(model, gen)
    return model.eval()
