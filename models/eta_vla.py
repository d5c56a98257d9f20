"""PyTorch reference implementation of ETA-VLA (random fixed-seed weights).

Pipeline (paper §III): ViT on every frame of every camera -> Temporal Fusion Module
(time embedding, temporal Transformer, normalised time-weighted sum) -> optional 2x2
spatial pooling -> projector + adapter -> LLaMA-style LLM over an interleaved
text/visual sequence -> Transformer action decoder -> trajectory [1, T_r, 3].

The dense forward (`EtaVla.forward`) is written with explicit MatMul/Softmax attention
and only uses shapes that are either config constants or derived from the dynamic text
length, so `torch.onnx.export` produces a plain, text-length-dynamic graph.
`EtaVla.forward_ilsa` is the Intra-LLM Sparse Aggregator reference (paper §III-C,
Algorithm 1); it is eager-only (data-dependent gathers) and never exported.
See models/README.md for the exact ILSA semantics.
"""

import dataclasses
import math
import warnings
from typing import Dict, List, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn


# --------------------------------------------------------------------------- configs

@dataclasses.dataclass(frozen=True)
class Config:
    name: str
    # inputs
    frames: int            # F = n + 1 (oldest first)
    cameras: int           # C
    image_size: int
    patch: int
    # vision encoder (ViT, pre-LN, no cls token)
    vit_width: int
    vit_layers: int
    vit_heads: int
    vit_mlp: int
    # temporal fusion module
    tfm_layers: int
    tfm_heads: int
    tfm_mlp: int
    pool: int              # spatial average pooling factor applied after the TFM (1 = none)
    adapter_bottleneck: int
    # LLM (LLaMA-style)
    llm_width: int
    llm_layers: int
    llm_heads: int
    llm_ffn: int
    vocab: int
    prefix_len: int
    tag_len: int
    # action decoder
    dec_width: int
    dec_layers: int
    dec_heads: int
    dec_ffn: int
    traj_len: int          # T_r
    default_text_len: int
    rope_theta: float = 10000.0
    rms_eps: float = 1e-6
    ln_eps: float = 1e-5
    graph_only: bool = False  # too big to materialise: export the graph with sparse weights
    # trajectory scorer (paper §III-D; 0 = none): K candidate trajectories besides the
    # decoder's, a one-layer cross-attention scorer of this width, heads and MLP
    scorer_vocab: int = 0
    scorer_width: int = 64
    scorer_heads: int = 4
    scorer_mlp: int = 128

    @property
    def grid(self) -> int:
        return self.image_size // self.patch

    @property
    def tokens_per_image(self) -> int:
        return self.grid ** 2

    @property
    def pooled_grid(self) -> int:
        return self.grid // self.pool

    @property
    def tokens_per_view(self) -> int:        # T in the token layout
        return self.pooled_grid ** 2

    @property
    def visual_tokens(self) -> int:          # V = C * T
        return self.cameras * self.tokens_per_view

    @property
    def fixed_text_len(self) -> int:         # prefix + view tags
        return self.prefix_len + self.cameras * self.tag_len

    @property
    def min_text_len(self) -> int:           # at least one instruction token
        return self.fixed_text_len + 1

    def seq_len(self, text_len: int) -> int:  # L
        return text_len + self.visual_tokens

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        d.update(grid=self.grid, tokens_per_image=self.tokens_per_image,
                 pooled_grid=self.pooled_grid, tokens_per_view=self.tokens_per_view,
                 visual_tokens=self.visual_tokens, min_text_len=self.min_text_len)
        return d

    def validate(self):
        assert self.image_size % self.patch == 0 and self.grid % self.pool == 0
        for width, heads in ((self.vit_width, self.vit_heads), (self.vit_width, self.tfm_heads),
                             (self.llm_width, self.llm_heads), (self.dec_width, self.dec_heads)):
            assert width % heads == 0
        assert (self.llm_width // self.llm_heads) % 2 == 0, "RoPE needs an even head_dim"
        assert self.scorer_vocab >= 0 and self.scorer_width % self.scorer_heads == 0


CONFIGS: Dict[str, Config] = {c.name: c for c in (
    Config(name="tiny", frames=3, cameras=6, image_size=32, patch=8,
           vit_width=64, vit_layers=2, vit_heads=4, vit_mlp=256,
           tfm_layers=1, tfm_heads=4, tfm_mlp=256, pool=1, adapter_bottleneck=32,
           llm_width=128, llm_layers=6, llm_heads=4, llm_ffn=344, vocab=256,
           prefix_len=4, tag_len=2,
           dec_width=64, dec_layers=1, dec_heads=4, dec_ffn=256, traj_len=8,
           default_text_len=24),
    Config(name="bench", frames=3, cameras=6, image_size=224, patch=14,
           vit_width=256, vit_layers=4, vit_heads=4, vit_mlp=1024,
           tfm_layers=1, tfm_heads=4, tfm_mlp=1024, pool=2, adapter_bottleneck=256,
           llm_width=1024, llm_layers=8, llm_heads=16, llm_ffn=2816, vocab=4096,
           prefix_len=8, tag_len=4,
           dec_width=256, dec_layers=2, dec_heads=8, dec_ffn=1024, traj_len=8,
           default_text_len=64),
    # LLaVA-v1.5-7B shapes: ViT-L/14 @ 336 px + Vicuna-7B. Analysis only (graph + sparse weights).
    Config(name="llava7b", frames=3, cameras=6, image_size=336, patch=14,
           vit_width=1024, vit_layers=24, vit_heads=16, vit_mlp=4096,
           tfm_layers=1, tfm_heads=16, tfm_mlp=4096, pool=2, adapter_bottleneck=1024,
           llm_width=4096, llm_layers=32, llm_heads=32, llm_ffn=11008, vocab=32000,
           prefix_len=8, tag_len=4,
           dec_width=256, dec_layers=2, dec_heads=8, dec_ffn=1024, traj_len=8,
           default_text_len=64, graph_only=True),
)}
for _c in CONFIGS.values():
    _c.validate()


def token_layout(cfg: Config) -> dict:
    """LLM input sequence layout (stored as ONNX metadata `etac.token_layout`).

    Segments are listed in sequence order. `offset` is the segment's first position in
    the LLM sequence (= its original position id), `start` indexes its `source`
    (`text_ids` positions, or the camera-major visual token stream of C*T tokens).
    The instruction length is the only dynamic quantity: the string "text_len-N".
    """
    C, T, P, G = cfg.cameras, cfg.tokens_per_view, cfg.prefix_len, cfg.tag_len
    segs = [dict(kind="text", role="prefix", source="text_ids", start=0, length=P, offset=0)]
    for c in range(C):
        off = P + c * (G + T)
        segs.append(dict(kind="text", role="view_tag", view=c, source="text_ids",
                         start=P + c * G, length=G, offset=off))
        segs.append(dict(kind="visual", role="visual", view=c, source="visual",
                         start=c * T, length=T, offset=off + G))
    fixed = cfg.fixed_text_len
    segs.append(dict(kind="text", role="instruction", source="text_ids", start=fixed,
                     length=f"text_len-{fixed}", offset=P + C * (G + T)))
    return {"version": 1, "views": C, "visual_tokens_per_view": T,
            "visual_tokens": cfg.visual_tokens, "visual_grid": [cfg.pooled_grid] * 2,
            "text_len_min": cfg.min_text_len,
            "sequence_length": f"text_len+{cfg.visual_tokens}", "segments": segs}


def view_ids_for(cfg: Config, text_len: int) -> torch.Tensor:
    """Per-position view id of the LLM input sequence: -1 for text, camera index for visual."""
    ids = []
    for seg in token_layout(cfg)["segments"]:
        n = text_len - cfg.fixed_text_len if isinstance(seg["length"], str) else seg["length"]
        ids += [seg["view"] if seg["kind"] == "visual" else -1] * n
    return torch.tensor(ids, dtype=torch.int64)


# --------------------------------------------------------------------------- building blocks
# All parameters are created uninitialised (torch.empty) and filled by `init_weights`, so a
# graph-only model (llava7b) can be built without ever touching ~28 GB of weight memory.

class Linear(nn.Module):
    """y = x @ W + b with W stored as [in, out]: exports as a bare MatMul(+Add) whose weight
    initializer keeps the parameter name (nn.Linear would export a folded transpose)."""

    def __init__(self, fan_in: int, fan_out: int, bias: bool = True, gain: float = 1.0):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(fan_in, fan_out))
        self.bias = nn.Parameter(torch.empty(fan_out)) if bias else None
        self.std = gain / math.sqrt(fan_in)

    def reset_parameters(self):
        nn.init.normal_(self.weight, std=self.std)
        if self.bias is not None:
            nn.init.normal_(self.bias, std=0.02)

    def forward(self, x):
        y = x @ self.weight
        return y if self.bias is None else y + self.bias


class LayerNorm(nn.Module):
    def __init__(self, dim: int, eps: float):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(dim))
        self.bias = nn.Parameter(torch.empty(dim))
        self.eps = eps

    def reset_parameters(self):
        nn.init.normal_(self.weight, mean=1.0, std=0.05)
        nn.init.normal_(self.bias, std=0.02)

    def forward(self, x):
        return F.layer_norm(x, self.weight.shape, self.weight, self.bias, self.eps)


class RMSNorm(nn.Module):
    def __init__(self, dim: int, eps: float):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(dim))
        self.eps = eps

    def reset_parameters(self):
        nn.init.normal_(self.weight, mean=1.0, std=0.05)

    def forward(self, x):
        return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + self.eps) * self.weight


class Mlp(nn.Module):
    """Linear -> GELU (exact, erf) -> Linear."""

    def __init__(self, dim: int, hidden: int, out: Optional[int] = None, out_gain: float = 1.0):
        super().__init__()
        self.fc1 = Linear(dim, hidden)
        self.fc2 = Linear(hidden, out or dim, gain=out_gain)

    def forward(self, x):
        return self.fc2(F.gelu(self.fc1(x)))


class Attention(nn.Module):
    """Multi-head attention with biases, no mask (ViT / TFM / action decoder).

    The batch size is a constructor constant: reshapes then use constants only (no traced
    x.shape), which keeps the exported graph statically shaped."""

    def __init__(self, dim: int, heads: int, batch: int, out_gain: float = 1.0):
        super().__init__()
        self.heads, self.head_dim, self.batch = heads, dim // heads, batch
        self.q, self.k, self.v = Linear(dim, dim), Linear(dim, dim), Linear(dim, dim)
        self.o = Linear(dim, dim, gain=out_gain)

    def _split(self, x):  # [B, N, dim] -> [B, H, N, hd]
        return x.reshape(self.batch, -1, self.heads, self.head_dim).transpose(1, 2)

    def forward(self, x, mem=None):
        mem = x if mem is None else mem
        q, k, v = self._split(self.q(x)), self._split(self.k(mem)), self._split(self.v(mem))
        att = torch.softmax((q @ k.transpose(-1, -2)) / math.sqrt(self.head_dim), dim=-1)
        out = (att @ v).transpose(1, 2)
        return self.o(out.reshape(self.batch, -1, self.heads * self.head_dim))


class PreLNBlock(nn.Module):
    """x += Attn(LN(x)); x += MLP(LN(x))  (ViT blocks and the temporal fusion encoder)."""

    def __init__(self, dim: int, heads: int, mlp: int, batch: int, eps: float, out_gain: float):
        super().__init__()
        self.ln1, self.attn = LayerNorm(dim, eps), Attention(dim, heads, batch, out_gain)
        self.ln2, self.mlp = LayerNorm(dim, eps), Mlp(dim, mlp, out_gain=out_gain)

    def forward(self, x):
        x = x + self.attn(self.ln1(x))
        return x + self.mlp(self.ln2(x))


# --------------------------------------------------------------------------- vision side

class PatchConv(torch.autograd.Function):
    """Conv2d with kernel = stride = p, no padding (inference only), exported through
    `symbolic` as one ONNX Conv. Why not plain F.conv2d: the graph-only export traces on the
    meta device, where torch 1.13 would record the Python meta kernel of convolution
    instead of the convolution; here the meta case just returns an empty output."""

    @staticmethod
    def forward(ctx, x, weight, bias, p: int):
        if x.is_meta:
            n, _, h, w = x.shape
            return x.new_empty(n, weight.shape[0], h // p, w // p)
        return F.conv2d(x, weight, bias, stride=p)

    @staticmethod
    def symbolic(g, x, weight, bias, p: int):
        with warnings.catch_warnings():  # 1.13 flags g.op on a raw Graph as deprecated
            warnings.simplefilter("ignore", FutureWarning)
            return g.op("Conv", x, weight, bias, dilations_i=[1, 1], group_i=1,
                        kernel_shape_i=[p, p], pads_i=[0, 0, 0, 0], strides_i=[p, p])


class VisionEncoder(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        self.cfg = cfg
        w, p = cfg.vit_width, cfg.patch
        self.patch_weight = nn.Parameter(torch.empty(w, 3, p, p))
        self.patch_bias = nn.Parameter(torch.empty(w))
        self.pos_embed = nn.Parameter(torch.empty(cfg.tokens_per_image, w))
        gain = 1 / math.sqrt(2 * cfg.vit_layers)
        n_images = cfg.frames * cfg.cameras
        self.blocks = nn.ModuleList(
            PreLNBlock(w, cfg.vit_heads, cfg.vit_mlp, n_images, cfg.ln_eps, gain)
            for _ in range(cfg.vit_layers))
        self.ln_f = LayerNorm(w, cfg.ln_eps)

    def reset_parameters(self):
        nn.init.normal_(self.patch_weight, std=1 / math.sqrt(self.patch_weight[0].numel()))
        nn.init.normal_(self.patch_bias, std=0.02)
        nn.init.normal_(self.pos_embed, std=0.1)

    def forward(self, images):  # [N, 3, H, W] -> [N, T0, w]
        x = PatchConv.apply(images, self.patch_weight, self.patch_bias, self.cfg.patch)
        c = self.cfg
        x = x.reshape(c.frames * c.cameras, c.vit_width, c.tokens_per_image).transpose(1, 2)
        x = x + self.pos_embed
        for blk in self.blocks:
            x = blk(x)
        return self.ln_f(x)


class TemporalFusion(nn.Module):
    """Paper eq. (1)-(2): V~_f = V_f + E_temp[f]; temporal Transformer over the F frames of
    every (camera, token) pair; V_fused = sum_f w_f V_seq^f / sum_f w_f."""

    def __init__(self, cfg: Config):
        super().__init__()
        w, F_ = cfg.vit_width, cfg.frames
        self.time_embed = nn.Parameter(torch.empty(F_, w))
        gain = 1 / math.sqrt(2 * cfg.tfm_layers)
        n_seq = cfg.cameras * cfg.tokens_per_image  # one length-F sequence per (camera, token)
        self.blocks = nn.ModuleList(
            PreLNBlock(w, cfg.tfm_heads, cfg.tfm_mlp, n_seq, cfg.ln_eps, gain)
            for _ in range(cfg.tfm_layers))
        self.time_weights = nn.Parameter(torch.empty(F_, 1))  # [F, 1]: broadcasts over width

    def reset_parameters(self):
        nn.init.normal_(self.time_embed, std=0.1)
        with torch.no_grad():  # positive: 1 + 0.1 |n|
            self.time_weights.copy_(1 + 0.1 * torch.randn(self.time_weights.shape).abs())

    def forward(self, x):  # [B, F, w] (B = C*T0) -> [B, w]
        x = x + self.time_embed
        for blk in self.blocks:
            x = blk(x)
        return (x * self.time_weights).sum(1) / self.time_weights.sum()


class Adapter(nn.Module):
    """Residual bottleneck adapter: x + up(GELU(down(x)))."""

    def __init__(self, dim: int, bottleneck: int):
        super().__init__()
        self.down, self.up = Linear(dim, bottleneck), Linear(bottleneck, dim)

    def forward(self, x):
        return x + self.up(F.gelu(self.down(x)))


# --------------------------------------------------------------------------- LLM

def rotate_half(x, half: int):
    """[x1, x2] -> [-x2, x1] on the last axis (size 2 * half; constant slice bounds)."""
    return torch.cat((-x[..., half:], x[..., :half]), dim=-1)


def causal_mask(pos: torch.Tensor) -> torch.Tensor:
    """Additive mask [L, L]: -inf where key position > query position. Position ids stay
    increasing after ILSA gathers, so this is the causal mask over the (shorter) sequence."""
    # (torch.where with python-float operands would export double constants and promote the
    # whole attention path to double; masked_fill keeps the float32 dtype of the zeros.)
    future = pos[None, :] > pos[:, None]
    return torch.zeros(future.shape, device=pos.device).masked_fill(future, float("-inf"))


class LlamaAttention(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        D, self.heads = cfg.llm_width, cfg.llm_heads
        self.head_dim = D // self.heads
        gain = 1 / math.sqrt(2 * cfg.llm_layers)
        self.q_proj, self.k_proj, self.v_proj = (Linear(D, D, bias=False) for _ in range(3))
        self.o_proj = Linear(D, D, bias=False, gain=gain)

    def split(self, x):  # [1, L, D] -> [1, H, L, hd]
        return x.reshape(1, -1, self.heads, self.head_dim).transpose(1, 2)

    def forward(self, x, cos, sin, mask, probe: Optional[int] = None):
        q, k, v = self.split(self.q_proj(x)), self.split(self.k_proj(x)), self.split(self.v_proj(x))
        half = self.head_dim // 2
        q = q * cos + rotate_half(q, half) * sin
        k = k * cos + rotate_half(k, half) * sin
        att = torch.softmax((q @ k.transpose(-1, -2)) / math.sqrt(self.head_dim) + mask, dim=-1)
        out = (att @ v).transpose(1, 2).reshape(1, -1, self.heads * self.head_dim)
        # `probe` (ILSA fastv only): head-averaged attention row of query position `probe`
        row = att[0, :, probe, :].mean(0) if probe is not None else None
        return self.o_proj(out), row


class LlamaLayer(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        D = cfg.llm_width
        self.attn_norm, self.attn = RMSNorm(D, cfg.rms_eps), LlamaAttention(cfg)
        self.mlp_norm = RMSNorm(D, cfg.rms_eps)
        gain = 1 / math.sqrt(2 * cfg.llm_layers)
        self.gate = Linear(D, cfg.llm_ffn, bias=False)
        self.up = Linear(D, cfg.llm_ffn, bias=False)
        self.down = Linear(cfg.llm_ffn, D, bias=False, gain=gain)

    def forward(self, h, cos, sin, mask, probe=None):
        a, row = self.attn(self.attn_norm(h), cos, sin, mask, probe)
        h = h + a
        x = self.mlp_norm(h)
        return h + self.down(F.silu(self.gate(x)) * self.up(x)), row


class LLM(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        self.cfg = cfg
        self.embed = nn.Parameter(torch.empty(cfg.vocab, cfg.llm_width))
        self.layers = nn.ModuleList(LlamaLayer(cfg) for _ in range(cfg.llm_layers))
        self.norm = RMSNorm(cfg.llm_width, cfg.rms_eps)
        # RoPE frequencies theta^(-2i/hd), [1, hd/2], as a buffer (an ONNX initializer): a
        # constant computed in forward would be dataless when tracing on the meta device, and
        # the [1, hd/2] shape avoids a parameter-only Unsqueeze (folded only when the values
        # are known, i.e. only in the real-weight export).
        hd = cfg.llm_width // cfg.llm_heads
        self.register_buffer("rope_inv_freq", 1.0 / (
            cfg.rope_theta ** (torch.arange(0, hd, 2, dtype=torch.float32)[None, :] / hd)))

    def reset_parameters(self):
        nn.init.normal_(self.embed, std=1.0)

    def rope(self, pos):  # pos: [L] int64 -> cos, sin: [L, head_dim]
        freqs = pos.to(torch.float32)[:, None] * self.rope_inv_freq
        emb = torch.cat((freqs, freqs), dim=-1)
        return emb.cos(), emb.sin()

    def forward(self, h, view_ids=None, ilsa: Sequence["IlsaSpec"] = ()):
        """h: [1, L, D]. With `ilsa` (eager only) also returns {layer: kept indices}."""
        pos = torch.arange(h.shape[1], device=h.device)
        cos, sin = self.rope(pos)
        mask = causal_mask(pos)
        specs = {s.layer: s for s in ilsa}
        # fastv at layer L scores with layer max(L-1, 1)'s attention row of the last text token
        probe_layers = {max(s.layer - 1, 1) for s in ilsa if s.strategy == "fastv"}
        rows: Dict[int, torch.Tensor] = {}
        kept: Dict[int, torch.Tensor] = {}
        for i, layer in enumerate(self.layers, start=1):
            probe = last_text_index(view_ids) if i in probe_layers else None
            h_in = h
            h, row = layer(h, cos, sin, mask, probe)
            if row is not None:
                rows[i] = row
            spec = specs.get(i)
            if spec is None:
                continue
            keep = ilsa_select(spec, layer, h_in[0], view_ids, rows.get(max(i - 1, 1)))
            kept[i] = keep
            h, pos, view_ids = h[:, keep], pos[keep], view_ids[keep]
            cos, sin, mask = cos[keep], sin[keep], causal_mask(pos)
            if i in rows:  # keep a probed row aligned with the next layer's input
                rows[i] = rows[i][keep]
        h = self.norm(h)
        return (h, kept) if ilsa else h


# --------------------------------------------------------------------------- action decoder

class DecoderLayer(nn.Module):
    """Post-LN, like nn.TransformerDecoderLayer(norm_first=False, activation='gelu'):
    x = LN1(x + SelfAttn(x)); x = LN2(x + CrossAttn(x, mem)); x = LN3(x + FFN(x))."""

    def __init__(self, cfg: Config):
        super().__init__()
        d, eps = cfg.dec_width, cfg.ln_eps
        self.self_attn, self.ln1 = Attention(d, cfg.dec_heads, batch=1), LayerNorm(d, eps)
        self.cross_attn, self.ln2 = Attention(d, cfg.dec_heads, batch=1), LayerNorm(d, eps)
        self.ffn, self.ln3 = Mlp(d, cfg.dec_ffn), LayerNorm(d, eps)

    def forward(self, x, mem):
        x = self.ln1(x + self.self_attn(x))
        x = self.ln2(x + self.cross_attn(x, mem))
        return self.ln3(x + self.ffn(x))


class ActionDecoder(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        self.queries = nn.Parameter(torch.empty(1, cfg.traj_len, cfg.dec_width))  # E_traj
        self.mem_proj = Linear(cfg.llm_width, cfg.dec_width)
        self.layers = nn.ModuleList(DecoderLayer(cfg) for _ in range(cfg.dec_layers))
        self.head = Linear(cfg.dec_width, 3)

    def reset_parameters(self):
        nn.init.normal_(self.queries, std=1.0)

    def forward(self, h):  # h: [1, L, D] final LLM hidden states -> [1, T_r, 3]
        mem = self.mem_proj(h)
        x = self.queries
        for layer in self.layers:
            x = layer(x, mem)
        return self.head(x)


# --------------------------------------------------------------------------- trajectory scorer

def candidate_vocabulary(k: int, traj_len: int, dt: float = 0.5) -> torch.Tensor:
    """K fixed candidate trajectories [K, T_r, 3] of (x, y, heading): constant-speed,
    constant-yaw-rate arcs from the ego pose, a grid of speeds (2..14 m/s) by yaw rates
    (-0.4..0.4 rad/s), integrated exactly. Deterministic (no seed): the vocabulary is part
    of the model, like a scorer's trajectory vocabulary clustered from driving logs."""
    n_speed = max(1, int(math.sqrt(k)))
    out = []
    for i in range(k):
        v = 2.0 + 12.0 * ((i % n_speed) + 0.5) / n_speed
        w = -0.4 + 0.8 * ((i // n_speed) + 0.5) / math.ceil(k / n_speed)
        t = torch.arange(1, traj_len + 1, dtype=torch.float64) * dt
        yaw = w * t
        x = v * torch.sin(yaw) / w if abs(w) > 1e-9 else v * t
        y = v * (1 - torch.cos(yaw)) / w if abs(w) > 1e-9 else torch.zeros_like(t)
        out.append(torch.stack((x, y, yaw), dim=-1))
    return torch.stack(out).to(torch.float32)


class TrajectoryScorer(nn.Module):
    """The paper's §III-D refinement, after the scorers of GTRS / Hydra-MDP: the decoder's
    trajectory (candidate 0) and a fixed vocabulary of K candidates (1..K) are embedded by
    an MLP, attend to the LLM's final hidden states (one cross-attention + MLP layer,
    post-LN), and a head predicts nine EPDMS sub-scores in (0, 1) per candidate (NC, DAC,
    DDC, TLC multiplicative; EP, TTC, LK, HC, EC weighted 5, 5, 2, 2, 2). The score is
    EPDMS's combination: prod(multiplicative) * weighted mean(the rest). The refined
    trajectory is the best-scoring candidate (ArgMax, first on ties, as torch.argmax):
    a score-weighted blend would be a trajectory the scorer never scored (blending a left
    and a right swerve around an obstacle drives into it)."""

    SUB_SCORES = ("NC", "DAC", "DDC", "TLC", "EP", "TTC", "LK", "HC", "EC")
    MULTIPLICATIVE = 4
    WEIGHTS = (5.0, 5.0, 2.0, 2.0, 2.0)

    def __init__(self, cfg: Config):
        super().__init__()
        d, t = cfg.scorer_width, cfg.traj_len
        self.n = cfg.scorer_vocab + 1
        self.register_buffer("vocab", candidate_vocabulary(cfg.scorer_vocab, t))
        self.register_buffer("weights", torch.tensor(self.WEIGHTS) / sum(self.WEIGHTS))
        self.embed = Mlp(3 * t, cfg.scorer_mlp, d)
        self.mem_proj = Linear(cfg.llm_width, d)
        self.cross = Attention(d, cfg.scorer_heads, batch=1)
        self.ln1, self.ln2 = LayerNorm(d, cfg.ln_eps), LayerNorm(d, cfg.ln_eps)
        self.mlp = Mlp(d, cfg.scorer_mlp)
        self.head = Linear(d, len(self.SUB_SCORES))

    def forward(self, traj, h):
        """traj [1, T_r, 3] (the decoder's), h [1, L, D] -> refined [1, T_r, 3],
        scores [1, K+1], chosen index int64 [1], sub-scores [1, K+1, 9]."""
        cands = torch.cat((traj, self.vocab), dim=0)                   # [K+1, T_r, 3]
        # coordinates in units of 10 m (headings in 0.1 rad) for the embedding MLP
        x = self.embed(cands.reshape(1, self.n, -1) * 0.1)              # [1, K+1, d]
        x = self.ln1(x + self.cross(x, self.mem_proj(h)))
        x = self.ln2(x + self.mlp(x))
        sub = torch.sigmoid(self.head(x))                               # [1, K+1, 9]
        m = self.MULTIPLICATIVE
        penalty = sub[..., 0] * sub[..., 1] * sub[..., 2] * sub[..., 3]
        quality = (sub[..., m:] * self.weights).sum(-1)
        scores = penalty * quality                                      # [1, K+1]
        chosen = torch.argmax(scores, dim=1)                            # [1]
        return cands[chosen], scores, chosen, sub


# --------------------------------------------------------------------------- full model

class EtaVla(nn.Module):
    def __init__(self, cfg: Config):
        super().__init__()
        self.cfg = cfg
        self.vision = VisionEncoder(cfg)
        self.tfm = TemporalFusion(cfg)
        self.projector = Mlp(cfg.vit_width, cfg.llm_width, cfg.llm_width)
        self.adapter = Adapter(cfg.llm_width, cfg.adapter_bottleneck)
        self.llm = LLM(cfg)
        self.decoder = ActionDecoder(cfg)
        # created last: without it, every other weight is as before (init order)
        self.scorer = TrajectoryScorer(cfg) if cfg.scorer_vocab else None

    # Names of forward's outputs, in order.
    def output_names(self) -> List[str]:
        if self.scorer is None:
            return ["trajectory"]
        return ["trajectory", "trajectory_decoder", "scores", "chosen", "sub_scores"]

    def _head(self, h):
        traj = self.decoder(h)
        if self.scorer is None:
            return traj
        refined, scores, chosen, sub = self.scorer(traj, h)
        return refined, traj, scores, chosen, sub

    def visual_tokens(self, images):  # [1, F, C, 3, H, W] -> [1, C*T, D] (camera-major)
        c = self.cfg
        C, F_, T0, w = c.cameras, c.frames, c.tokens_per_image, c.vit_width
        x = self.vision(images.reshape(F_ * C, 3, c.image_size, c.image_size))  # batch f*C + c
        x = x.reshape(F_, C, T0, w).permute(1, 2, 0, 3).reshape(C * T0, F_, w)
        x = self.tfm(x)                                                          # [C*T0, w]
        if c.pool > 1:  # p x p average pooling of each camera's grid: reshape + mean
            g, p = c.pooled_grid, c.pool
            x = x.reshape(C, g, p, g, p, w).mean(dim=(2, 4))
        return self.adapter(self.projector(x.reshape(1, c.visual_tokens, w)))

    def assemble(self, text, vis):
        """Interleave [prefix][tag_0][vis_0]...[tag_{C-1}][vis_{C-1}][instruction].
        text: [1, text_len, D], vis: [1, C*T, D] -> [1, text_len + C*T, D]."""
        c = self.cfg
        C, P, G, T = c.cameras, c.prefix_len, c.tag_len, c.tokens_per_view
        tags = text[:, P:c.fixed_text_len].reshape(1, C, G, -1)
        views = torch.cat((tags, vis.reshape(1, C, T, -1)), dim=2).reshape(1, C * (G + T), -1)
        return torch.cat((text[:, :P], views, text[:, c.fixed_text_len:]), dim=1)

    def _sequence(self, images, text_ids):
        return self.assemble(F.embedding(text_ids, self.llm.embed), self.visual_tokens(images))

    def forward(self, images, text_ids):
        """Dense model (the exported graph): -> trajectory [1, T_r, 3]; with the scorer
        (cfg.scorer_vocab > 0) -> (refined trajectory, decoder trajectory, scores [1, K+1],
        chosen index int64 [1], sub-scores [1, K+1, 9]), see output_names()."""
        return self._head(self.llm(self._sequence(images, text_ids)))

    def forward_ilsa(self, images, text_ids, ilsa: Sequence["IlsaSpec"]):
        """ILSA reference (eager): -> (trajectory, {layer: kept indices into that layer's
        input sequence, int64, ascending}); with the scorer, forward's tuple in place of
        the trajectory."""
        check_ilsa_specs(self.cfg, ilsa)
        view_ids = view_ids_for(self.cfg, text_ids.shape[1])
        h, kept = self.llm(self._sequence(images, text_ids), view_ids, ilsa)
        return self._head(h), kept


def init_weights(model: nn.Module, seed: int):
    """Deterministic init: torch.manual_seed(seed), then every module's reset_parameters()
    in `model.modules()` order."""
    torch.manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if hasattr(m, "reset_parameters"):
                m.reset_parameters()


def build_model(cfg: Config, seed: int = 0) -> EtaVla:
    model = EtaVla(cfg)
    init_weights(model, seed)
    return model.eval()


def param_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


# --------------------------------------------------------------------------- ILSA reference

STRATEGIES = ("ilsa", "topk-only", "random", "per-view", "fastv")


@dataclasses.dataclass(frozen=True)
class IlsaSpec:
    layer: int                 # 1-based LLM layer
    prune: float               # P: fraction of the present visual tokens to drop
    recycle: float = 0.1       # R: fraction of the kept budget filled by diversity recycling
    strategy: str = "ilsa"
    seed: int = 0              # only for strategy=random

    @staticmethod
    def parse(text: str) -> "IlsaSpec":
        """'layer=L,prune=P[,recycle=R][,strategy=S][,seed=N]' -> IlsaSpec (ValueError if bad)."""
        kv = {}
        for part in text.split(","):
            key, sep, val = part.strip().partition("=")
            if not sep or not val or key in kv:
                raise ValueError(f"malformed --ilsa item {part!r} in {text!r}")
            kv[key] = val.strip()
        unknown = set(kv) - {"layer", "prune", "recycle", "strategy", "seed"}
        if unknown:
            raise ValueError(f"unknown --ilsa key(s) {sorted(unknown)} in {text!r}")
        if "layer" not in kv or "prune" not in kv:
            raise ValueError(f"--ilsa needs layer= and prune= : {text!r}")
        try:
            spec = IlsaSpec(layer=int(kv["layer"]), prune=float(kv["prune"]),
                            recycle=float(kv.get("recycle", 0.1)),
                            strategy=kv.get("strategy", "ilsa"), seed=int(kv.get("seed", 0)))
        except ValueError as e:
            raise ValueError(f"bad number in --ilsa {text!r}: {e}") from None
        if spec.layer < 1:
            raise ValueError(f"--ilsa layer must be >= 1: {text!r}")
        if not (0.0 <= spec.prune <= 1.0 and 0.0 <= spec.recycle <= 1.0):
            raise ValueError(f"--ilsa prune and recycle must be in [0, 1]: {text!r}")
        if spec.strategy not in STRATEGIES:
            raise ValueError(f"--ilsa strategy must be one of {STRATEGIES}: {text!r}")
        return spec

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def check_ilsa_specs(cfg: Config, specs: Sequence[IlsaSpec]):
    layers = [s.layer for s in specs]
    if len(set(layers)) != len(layers):
        raise ValueError(f"duplicate ILSA layers {layers}")
    for s in specs:
        if s.layer > cfg.llm_layers:
            raise ValueError(f"ILSA layer {s.layer} > number of LLM layers {cfg.llm_layers}")


def floor_frac(frac: float, n: int) -> int:
    """floor(frac * n) with a 1e-9 guard so e.g. 0.29 * 100 gives 29, not 28."""
    return math.floor(frac * n + 1e-9)


def ilsa_budget(prune: float, recycle: float, n_visual: int) -> Tuple[int, int, int]:
    """-> (kept, K top-k by score, k_rec recycled); kept = K + k_rec."""
    kept = n_visual - floor_frac(prune, n_visual)
    k_rec = floor_frac(recycle, kept)
    return kept, kept - k_rec, k_rec


def split_budget(total: int, counts: List[int]) -> List[int]:
    """Largest-remainder split of `total` proportionally to `counts` (ties -> lower view)."""
    n = sum(counts)
    base = [total * c // n for c in counts]
    rem = sorted(range(len(counts)), key=lambda v: (-(total * counts[v] % n), v))
    for v in rem[:total - sum(base)]:
        base[v] += 1
    return base


def stable_topk(scores: torch.Tensor, k: int) -> torch.Tensor:
    """Positions of the k largest scores; ties -> lower position first."""
    return torch.sort(-scores, stable=True).indices[:k]


def last_text_index(view_ids: torch.Tensor) -> int:
    return int(torch.nonzero(view_ids < 0).max())


def text_anchors(h: torch.Tensor, vis: torch.Tensor, txt: torch.Tensor) -> torch.Tensor:
    """Stage 0: S = softmax(H_V H_T^T) over text; anchors = {t : mean_v S[v, t] > mean}."""
    m = torch.softmax(h[vis] @ h[txt].T, dim=-1).mean(0)
    anchors = txt[m > m.mean()]
    return anchors if anchors.numel() else txt


def semantic_scores(layer: LlamaLayer, h: torch.Tensor, anchors: torch.Tensor) -> torch.Tensor:
    """Stage 1: RoPE-free, mask-free attention of the anchor queries over all L keys, averaged
    over heads and anchors -> [L]."""
    attn = layer.attn
    x = layer.attn_norm(h)
    q = attn.split(attn.q_proj(x[anchors])[None])[0]   # [H, A, hd]
    k = attn.split(attn.k_proj(x)[None])[0]            # [H, L, hd]
    a = torch.softmax((q @ k.transpose(-1, -2)) / math.sqrt(attn.head_dim), dim=-1)
    return a.mean(dim=(0, 1))


def diversity(h_vis: torch.Tensor, views: torch.Tensor) -> torch.Tensor:
    """d_i = 1 - 1/(N_v-1) sum_{j != i, same view} cos(h_i, h_j); d_i = 1 if N_v == 1."""
    hn = F.normalize(h_vis, dim=-1)
    same = (views[:, None] == views[None, :]) & ~torch.eye(len(views), dtype=torch.bool)
    cos_sum = (hn @ hn.T).masked_fill(~same, 0.0).sum(1)
    return 1.0 - cos_sum / same.sum(1).clamp(min=1)


def _score_and_recycle(s, d, K, k_rec):
    """Top-K by score s, then top-k_rec by diversity d among the rest (positions into s)."""
    top = stable_topk(s, K)
    rest = torch.ones(len(s), dtype=torch.bool)
    rest[top] = False
    rest_idx = torch.nonzero(rest)[:, 0]
    return torch.cat((top, rest_idx[stable_topk(d[rest_idx], k_rec)]))


def ilsa_select(spec: IlsaSpec, layer: LlamaLayer, h: torch.Tensor, view_ids: torch.Tensor,
                probe_row: Optional[torch.Tensor]) -> torch.Tensor:
    """Kept positions (ascending int64) of the layer's input sequence; h: [L, D] layer input."""
    vis = torch.nonzero(view_ids >= 0)[:, 0]
    txt = torch.nonzero(view_ids < 0)[:, 0]
    n_vis = len(vis)
    kept, K, k_rec = ilsa_budget(spec.prune, spec.recycle, n_vis)
    if spec.strategy == "topk-only":
        K, k_rec = kept, 0

    if kept == n_vis:
        chosen = torch.arange(n_vis)
    elif spec.strategy == "random":
        g = torch.Generator().manual_seed(spec.seed)
        chosen = torch.randperm(n_vis, generator=g)[:kept]
    elif spec.strategy == "fastv":
        chosen = stable_topk(probe_row[vis], kept)
    else:
        s = semantic_scores(layer, h, text_anchors(h, vis, txt))[vis]
        views = view_ids[vis]
        d = diversity(h[vis], views)
        if spec.strategy == "per-view":
            present = sorted(set(views.tolist()))
            members = [torch.nonzero(views == v)[:, 0] for v in present]
            budgets = split_budget(kept, [len(m) for m in members])
            parts = []
            for m, b in zip(members, budgets):
                r = floor_frac(spec.recycle, b)
                parts.append(m[_score_and_recycle(s[m], d[m], b - r, r)])
            chosen = torch.cat(parts)
        else:  # ilsa, topk-only
            chosen = _score_and_recycle(s, d, K, k_rec)

    keep = torch.cat((txt, vis[chosen]))
    return torch.sort(keep).values
