"""ETA-VLA variant `hf_llama`: written the way HF-transformers code spells things.

- ViT, CLIP-style: Conv patch embedding (no bias), class token, nn.Embedding position
  embedding indexed by a position_ids buffer, pre-layernorm, biased q/k/v projections with
  q scaled by hd**-0.5 *before* the product, heads folded into the batch for `torch.bmm`
  over [B*H, N, hd], QuickGELU x*sigmoid(1.702x). Features: last layer, class token dropped.
- TFM: nn.TransformerEncoderLayer(norm_first=True, batch_first=True) over the frame axis,
  time-weighted sum with `torch.einsum`.
- Projector: LLaVA's mlp2x_gelu (Linear, GELU, Linear).
- LLM, HF LLaMA: q_proj/k_proj/v_proj/o_proj nn.Linear without bias, grouped-query attention
  (2 kv heads for 4 query heads) with repeat_kv (expand + reshape), a [1, 1, max_pos, hd]
  cos/sin cache computed at init, sliced to the key length and gathered by position_ids
  after `squeeze(1).squeeze(0)` (exports `If`: the sliced dims are unknown to ONNX shape
  inference), rotate_half RoPE, additive finfo(float32).min causal mask from torch.triu
  (Trilu), softmax with dtype=float32 and .to(dtype) (no-op casts in float32), HF RMSNorm
  `weight * (x * rsqrt(pow(x, 2).mean + eps))` with float casts, nn.functional.silu.
- Action decoder: nn.TransformerDecoderLayer(norm_first=False, batch_first=True).

Token layout: text_ids = [C*G view-tag ids][prompt + instruction, >= 1 id]; the LLM sequence
is all the prompt/instruction text first, then per camera c its G tag tokens and its T
visual tokens: [text_ids[C*G:]][tag_0][vis_0]...[tag_{C-1}][vis_{C-1}]. The visual tokens
come AFTER the text, so their positions depend on text_len.
"""

import math
from typing import Optional, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from . import common

FRAMES, CAMERAS, IMAGE, PATCH = 3, 4, 32, 8
GRID = IMAGE // PATCH
PATCHES = GRID * GRID                 # T per camera (no pooling)
VIT_W, VIT_LAYERS, VIT_HEADS, VIT_MLP = 64, 2, 4, 256
LLM_W, LLM_LAYERS, LLM_HEADS, LLM_KV_HEADS, LLM_FFN, VOCAB = 128, 3, 4, 2, 344, 256
TAG_LEN = 2
DEC_W, DEC_HEADS, DEC_FFN, TRAJ = 64, 4, 256, 8
MAX_POS = 512
VISUAL = CAMERAS * PATCHES
FIXED_TEXT = CAMERAS * TAG_LEN

INFO = common.VariantInfo(
    name="hf_llama",
    summary="HF-LLaMA LLM (GQA repeat_kv, cos/sin cache + position_ids gather with If-squeeze, "
            "triu finfo.min mask, fp32 softmax), CLIP ViT (cls, bmm, QuickGELU), "
            "TransformerEncoderLayer(norm_first) TFM + einsum, mlp2x_gelu, "
            "TransformerDecoderLayer(post-LN); visual after all text, view tags; opset 17",
    opset=17, frames=FRAMES, cameras=CAMERAS, image_size=IMAGE, vocab=VOCAB,
    llm_layers=LLM_LAYERS, llm_width=LLM_W, traj_len=TRAJ, visual_tokens=VISUAL,
    min_text_len=FIXED_TEXT + 1, default_text_len=24, max_text_len=MAX_POS - VISUAL)


def view_ids(text_len: int) -> torch.Tensor:
    segs = [(text_len - FIXED_TEXT, -1)]
    for c in range(CAMERAS):
        segs += [(TAG_LEN, -1), (PATCHES, c)]
    return common.view_ids_from_segments(segs)


# ----------------------------------------------------------------------------- CLIP ViT

class QuickGELU(nn.Module):
    def forward(self, x):
        return x * torch.sigmoid(1.702 * x)


class ClipSelfAttention(nn.Module):
    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.embed_dim, self.num_heads = dim, heads
        self.head_dim = dim // heads
        self.scale = self.head_dim ** -0.5
        self.q_proj = nn.Linear(dim, dim)
        self.k_proj = nn.Linear(dim, dim)
        self.v_proj = nn.Linear(dim, dim)
        self.out_proj = nn.Linear(dim, dim)

    def _heads(self, t, seq_len: int, bsz: int):
        return t.view(bsz, seq_len, self.num_heads, self.head_dim).transpose(1, 2).contiguous()

    def forward(self, x):
        bsz, tgt_len, _ = x.size()
        query = self.q_proj(x) * self.scale
        key = self._heads(self.k_proj(x), -1, bsz)
        value = self._heads(self.v_proj(x), -1, bsz)
        folded = (bsz * self.num_heads, -1, self.head_dim)
        query = self._heads(query, tgt_len, bsz).view(*folded)
        key, value = key.view(*folded), value.view(*folded)
        probs = F.softmax(torch.bmm(query, key.transpose(1, 2)), dim=-1)
        out = torch.bmm(probs, value)
        out = out.view(bsz, self.num_heads, tgt_len, self.head_dim).transpose(1, 2)
        return self.out_proj(out.reshape(bsz, tgt_len, self.embed_dim))


class ClipEncoderLayer(nn.Module):
    def __init__(self, dim: int, heads: int, mlp: int):
        super().__init__()
        self.layer_norm1 = nn.LayerNorm(dim)
        self.self_attn = ClipSelfAttention(dim, heads)
        self.layer_norm2 = nn.LayerNorm(dim)
        self.fc1, self.act, self.fc2 = nn.Linear(dim, mlp), QuickGELU(), nn.Linear(mlp, dim)

    def forward(self, x):
        residual = x
        x = residual + self.self_attn(self.layer_norm1(x))
        residual = x
        return residual + self.fc2(self.act(self.fc1(self.layer_norm2(x))))


class ClipVision(nn.Module):
    def __init__(self):
        super().__init__()
        self.class_embedding = nn.Parameter(torch.randn(VIT_W) * 0.1)
        self.patch_embedding = nn.Conv2d(3, VIT_W, kernel_size=PATCH, stride=PATCH, bias=False)
        self.position_embedding = nn.Embedding(PATCHES + 1, VIT_W)
        self.register_buffer("position_ids", torch.arange(PATCHES + 1).expand((1, -1)))
        self.pre_layrnorm = nn.LayerNorm(VIT_W)
        self.layers = nn.ModuleList(ClipEncoderLayer(VIT_W, VIT_HEADS, VIT_MLP)
                                    for _ in range(VIT_LAYERS))

    def forward(self, pixel_values):  # [N, 3, H, W] -> [N, PATCHES, VIT_W] (class token dropped)
        n = pixel_values.shape[0]
        patches = self.patch_embedding(pixel_values).flatten(2).transpose(1, 2)
        cls = self.class_embedding.expand(n, 1, -1)
        x = torch.cat([cls, patches], dim=1) + self.position_embedding(self.position_ids)
        x = self.pre_layrnorm(x)
        for layer in self.layers:
            x = layer(x)
        return x[:, 1:]


# ----------------------------------------------------------------------------- TFM

class TemporalFusion(nn.Module):
    def __init__(self):
        super().__init__()
        self.time_embed = nn.Parameter(torch.randn(FRAMES, VIT_W) * 0.1)
        self.encoder = nn.TransformerEncoderLayer(VIT_W, VIT_HEADS, VIT_MLP, dropout=0.0,
                                                  activation="gelu", batch_first=True,
                                                  norm_first=True)
        self.time_weight = nn.Parameter(1 + 0.1 * torch.rand(FRAMES))

    def forward(self, x):  # [B, F, w] -> [B, w]
        x = self.encoder(x + self.time_embed)
        return torch.einsum("bfd,f->bd", x, self.time_weight) / self.time_weight.sum()


# ----------------------------------------------------------------------------- HF LLaMA

class LlamaRMSNorm(nn.Module):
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


class LlamaRotaryEmbedding(nn.Module):
    def __init__(self, dim: int, max_position_embeddings: int, base: float = 10000.0):
        super().__init__()
        inv_freq = 1.0 / (base ** (torch.arange(0, dim, 2).float() / dim))
        self.register_buffer("inv_freq", inv_freq, persistent=False)
        t = torch.arange(max_position_embeddings, dtype=inv_freq.dtype)
        freqs = torch.outer(t, inv_freq)
        emb = torch.cat((freqs, freqs), dim=-1)
        self.register_buffer("cos_cached", emb.cos()[None, None, :, :], persistent=False)
        self.register_buffer("sin_cached", emb.sin()[None, None, :, :], persistent=False)

    def forward(self, x, seq_len: int):
        return (self.cos_cached[:, :, :seq_len, ...].to(dtype=x.dtype),
                self.sin_cached[:, :, :seq_len, ...].to(dtype=x.dtype))


def rotate_half(x):
    x1 = x[..., : x.shape[-1] // 2]
    x2 = x[..., x.shape[-1] // 2:]
    return torch.cat((-x2, x1), dim=-1)


def apply_rotary_pos_emb(q, k, cos, sin, position_ids):
    # cos/sin are [1, 1, seq, hd]: drop the two leading unit dims, then pick the rows
    cos = cos.squeeze(1).squeeze(0)        # [seq, hd]
    sin = sin.squeeze(1).squeeze(0)
    cos = cos[position_ids].unsqueeze(1)   # [bs, 1, q_len, hd]
    sin = sin[position_ids].unsqueeze(1)
    return (q * cos) + (rotate_half(q) * sin), (k * cos) + (rotate_half(k) * sin)


def repeat_kv(hidden_states, n_rep: int):
    batch, num_key_value_heads, slen, head_dim = hidden_states.shape
    if n_rep == 1:
        return hidden_states
    hidden_states = hidden_states[:, :, None, :, :].expand(batch, num_key_value_heads, n_rep,
                                                           slen, head_dim)
    return hidden_states.reshape(batch, num_key_value_heads * n_rep, slen, head_dim)


class LlamaAttention(nn.Module):
    def __init__(self):
        super().__init__()
        self.hidden_size, self.num_heads = LLM_W, LLM_HEADS
        self.head_dim = LLM_W // LLM_HEADS
        self.num_key_value_heads = LLM_KV_HEADS
        self.num_key_value_groups = LLM_HEADS // LLM_KV_HEADS
        self.q_proj = nn.Linear(LLM_W, LLM_HEADS * self.head_dim, bias=False)
        self.k_proj = nn.Linear(LLM_W, LLM_KV_HEADS * self.head_dim, bias=False)
        self.v_proj = nn.Linear(LLM_W, LLM_KV_HEADS * self.head_dim, bias=False)
        self.o_proj = nn.Linear(LLM_HEADS * self.head_dim, LLM_W, bias=False)
        self.rotary_emb = LlamaRotaryEmbedding(self.head_dim, MAX_POS)

    def forward(self, hidden_states, attention_mask, position_ids, rope_len: Optional[int]):
        bsz, q_len, _ = hidden_states.size()
        q = self.q_proj(hidden_states).view(bsz, q_len, self.num_heads, self.head_dim)
        k = self.k_proj(hidden_states).view(bsz, q_len, self.num_key_value_heads, self.head_dim)
        v = self.v_proj(hidden_states).view(bsz, q_len, self.num_key_value_heads, self.head_dim)
        q, k, v = q.transpose(1, 2), k.transpose(1, 2), v.transpose(1, 2)
        # after ILSA the positions are sparse: the cache must reach the largest one
        kv_seq_len = k.shape[-2] if rope_len is None else rope_len
        cos, sin = self.rotary_emb(v, seq_len=kv_seq_len)
        q, k = apply_rotary_pos_emb(q, k, cos, sin, position_ids)
        k = repeat_kv(k, self.num_key_value_groups)
        v = repeat_kv(v, self.num_key_value_groups)
        attn_weights = torch.matmul(q, k.transpose(2, 3)) / math.sqrt(self.head_dim)
        attn_weights = attn_weights + attention_mask
        attn_weights = F.softmax(attn_weights, dim=-1, dtype=torch.float32).to(q.dtype)
        attn_output = torch.matmul(attn_weights, v).transpose(1, 2).contiguous()
        return self.o_proj(attn_output.reshape(bsz, q_len, self.hidden_size))


class LlamaMLP(nn.Module):
    def __init__(self):
        super().__init__()
        self.gate_proj = nn.Linear(LLM_W, LLM_FFN, bias=False)
        self.up_proj = nn.Linear(LLM_W, LLM_FFN, bias=False)
        self.down_proj = nn.Linear(LLM_FFN, LLM_W, bias=False)

    def forward(self, x):
        return self.down_proj(F.silu(self.gate_proj(x)) * self.up_proj(x))


class LlamaDecoderLayer(nn.Module):
    def __init__(self):
        super().__init__()
        self.input_layernorm = LlamaRMSNorm(LLM_W)
        self.self_attn = LlamaAttention()
        self.post_attention_layernorm = LlamaRMSNorm(LLM_W)
        self.mlp = LlamaMLP()

    def forward(self, hidden_states, attention_mask, position_ids, rope_len=None):
        residual = hidden_states
        hidden_states = self.self_attn(self.input_layernorm(hidden_states), attention_mask,
                                       position_ids, rope_len)
        hidden_states = residual + hidden_states
        residual = hidden_states
        return residual + self.mlp(self.post_attention_layernorm(hidden_states))


def make_causal_mask(length, dtype):
    """[1, 1, L, L]: 0 on and below the diagonal, finfo(dtype).min above it."""
    mask = torch.full((length, length), torch.finfo(dtype).min, dtype=dtype)
    return torch.triu(mask, diagonal=1)[None, None, :, :]


class LlamaModel(nn.Module):
    def __init__(self):
        super().__init__()
        self.embed_tokens = nn.Embedding(VOCAB, LLM_W)
        self.layers = nn.ModuleList(LlamaDecoderLayer() for _ in range(LLM_LAYERS))
        self.norm = LlamaRMSNorm(LLM_W)

    def forward(self, inputs_embeds, view_ids=None, specs: Sequence = ()):
        seq_length = inputs_embeds.shape[1]
        position_ids = torch.arange(0, seq_length, dtype=torch.long).unsqueeze(0)
        position_ids = position_ids.view(-1, seq_length)
        state = {"pos": position_ids,
                 "mask": make_causal_mask(seq_length, inputs_embeds.dtype),
                 "rope_len": None}

        def step(i, layer, h):
            return layer(h, state["mask"], state["pos"], state["rope_len"])

        def select(spec, layer, h, vids):
            attn = layer.self_attn
            return common.ilsa_select(spec, h, vids, layer.input_layernorm, attn.q_proj,
                                      attn.k_proj, attn.num_heads, attn.num_key_value_heads,
                                      attn.head_dim)

        def shrink(keep):
            state["pos"] = state["pos"][:, keep]
            state["mask"] = make_causal_mask(len(keep), inputs_embeds.dtype)
            state["rope_len"] = seq_length

        h, kept = common.run_llm_with_ilsa(self.layers, inputs_embeds, view_ids, specs,
                                           step, select, shrink)
        return self.norm(h), kept


# ----------------------------------------------------------------------------- full model

class HfLlamaEtaVla(nn.Module):
    def __init__(self):
        super().__init__()
        self.vision_tower = ClipVision()
        self.tfm = TemporalFusion()
        self.mm_projector = nn.Sequential(nn.Linear(VIT_W, LLM_W), nn.GELU(),
                                          nn.Linear(LLM_W, LLM_W))
        self.model = LlamaModel()
        self.traj_queries = nn.Parameter(torch.randn(1, TRAJ, DEC_W))
        self.mem_proj = nn.Linear(LLM_W, DEC_W)
        self.action_decoder = nn.TransformerDecoderLayer(DEC_W, DEC_HEADS, DEC_FFN, dropout=0.0,
                                                         activation="gelu", batch_first=True,
                                                         norm_first=False)
        self.traj_head = nn.Linear(DEC_W, 3)

    def encode_images(self, images):  # [1, F, C, 3, H, W] -> [1, C*T, LLM_W] camera-major
        feats = self.vision_tower(images[0].flatten(0, 1))          # batch f*C + c
        feats = feats.view(FRAMES, CAMERAS, PATCHES, VIT_W).permute(1, 2, 0, 3)
        fused = self.tfm(feats.reshape(CAMERAS * PATCHES, FRAMES, VIT_W))
        return self.mm_projector(fused).unsqueeze(0)

    def inputs_embeds(self, images, text_ids):
        text = self.model.embed_tokens(text_ids)
        vis = self.encode_images(images)
        parts = [text[:, FIXED_TEXT:]]
        for c in range(CAMERAS):
            parts.append(text[:, c * TAG_LEN:(c + 1) * TAG_LEN])
            parts.append(vis[:, c * PATCHES:(c + 1) * PATCHES])
        return torch.cat(parts, dim=1)

    def decode(self, hidden):
        memory = self.mem_proj(hidden)
        return self.traj_head(self.action_decoder(self.traj_queries, memory))

    def forward(self, images, text_ids):
        hidden, _ = self.model(self.inputs_embeds(images, text_ids))
        return self.decode(hidden)

    def forward_ilsa(self, images, text_ids, specs):
        vids = view_ids(text_ids.shape[1])
        hidden, kept = self.model(self.inputs_embeds(images, text_ids), vids, specs)
        return self.decode(hidden), kept


def build(seed: int = 0) -> HfLlamaEtaVla:
    torch.manual_seed(seed)
    model = HfLlamaEtaVla()
    gen = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        model.vision_tower.position_embedding.weight.mul_(0.1)
    # LLM projections N(0, 1/fan_in): attention scores O(1), so ILSA scores are not flat
    common.normal_linears([m for m in model.model.modules() if isinstance(m, nn.Linear)], gen)
    common.perturb_constant_params(model, gen)
    return model.eval()
