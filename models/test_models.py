#!/usr/bin/python3
"""Self-checks for models/: /usr/bin/python3 models/test_models.py [-v]

Includes a small numpy ONNX interpreter (onnxruntime is not available) that runs the
exported tiny graph at two text lengths and compares it with the PyTorch model.
"""

import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np
import onnx
import torch
from onnx import numpy_helper

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from eta_vla import (CONFIGS, IlsaSpec, build_model, floor_frac, ilsa_budget,  # noqa: E402
                     split_budget, token_layout, view_ids_for)
import export  # noqa: E402
from export import make_inputs  # noqa: E402

TINY = CONFIGS["tiny"]


# --------------------------------------------------------------------------- numpy ONNX runner

def _attrs(node):
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def _conv(x, w, b, a):
    k = w.shape[-1]
    assert list(a["kernel_shape"]) == [k, k] and list(a["strides"]) == [k, k]
    assert not any(a.get("pads", [0])) and a.get("group", 1) == 1
    n, c, h, wd = x.shape
    p = x.reshape(n, c, h // k, k, wd // k, k)
    return np.einsum("ncyixj,ocij->noyx", p, w) + b[None, :, None, None]


def _layer_norm(x, w, b, a):
    axis = a.get("axis", -1)
    axes = tuple(range(axis % x.ndim, x.ndim))
    mu = x.mean(axes, keepdims=True)
    var = ((x - mu) ** 2).mean(axes, keepdims=True)
    return (x - mu) / np.sqrt(var + a.get("epsilon", 1e-5)) * w + b


def _softmax(x, a):
    e = np.exp(x - x.max(a.get("axis", -1), keepdims=True))
    return e / e.sum(a.get("axis", -1), keepdims=True)


def _reshape(x, shape):
    shape = [x.shape[i] if s == 0 else s for i, s in enumerate(shape)]
    return x.reshape(shape)


def _slice(x, starts, ends, axes=None, steps=None):
    axes = range(len(starts)) if axes is None else axes
    steps = [1] * len(starts) if steps is None else steps
    idx = [slice(None)] * x.ndim
    for s, e, ax, st in zip(starts, ends, axes, steps):
        idx[ax] = slice(int(s), int(e), int(st))
    return x[tuple(idx)]


def _div(a, b):
    return a // b if np.issubdtype(a.dtype, np.integer) else a / b


_erf = np.vectorize(math.erf, otypes=[np.float32])

OPS = {
    "Add": lambda a, x, y: x + y, "Mul": lambda a, x, y: x * y, "Div": lambda a, x, y: _div(x, y),
    "Pow": lambda a, x, y: np.power(x, y), "MatMul": lambda a, x, y: np.matmul(x, y),
    "Sqrt": lambda a, x: np.sqrt(x), "Neg": lambda a, x: -x, "Erf": lambda a, x: _erf(x),
    "Sigmoid": lambda a, x: 1 / (1 + np.exp(-x)), "Cos": lambda a, x: np.cos(x),
    "Sin": lambda a, x: np.sin(x), "Greater": lambda a, x, y: x > y,
    "Where": lambda a, c, x, y: np.where(c, x, y),
    "Softmax": lambda a, x: _softmax(x, a), "Conv": lambda a, x, w, b: _conv(x, w, b, a),
    "LayerNormalization": lambda a, x, w, b: _layer_norm(x, w, b, a),
    "Reshape": lambda a, x, s: _reshape(x, s), "Transpose": lambda a, x: x.transpose(a["perm"]),
    "Slice": lambda a, x, *r: _slice(x, *r), "Concat": lambda a, *xs: np.concatenate(xs, a["axis"]),
    "Gather": lambda a, x, i: np.take(x, i, axis=a.get("axis", 0)),
    "Shape": lambda a, x: np.array(x.shape, np.int64),
    "Unsqueeze": lambda a, x, ax: np.expand_dims(x, tuple(int(i) for i in ax)),
    "ReduceMean": lambda a, x: x.mean(tuple(a["axes"]), keepdims=bool(a.get("keepdims", 1))),
    "ReduceSum": lambda a, x, ax=None: x.sum(None if ax is None else tuple(ax),
                                             keepdims=bool(a.get("keepdims", 1))),
    "Cast": lambda a, x: x.astype(onnx.mapping.TENSOR_TYPE_TO_NP_TYPE[a["to"]]),
    "Range": lambda a, s, l, d: np.arange(s, l, d, dtype=s.dtype),
    "ConstantOfShape": lambda a, s: np.full(s, numpy_helper.to_array(a["value"])[0]),
    "Constant": lambda a: numpy_helper.to_array(a["value"]),
}


def run_onnx(model: onnx.ModelProto, feeds: dict) -> list:
    env = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    env.update(feeds)
    for node in model.graph.node:
        args = [env[i] if i else None for i in node.input]
        out = OPS[node.op_type](_attrs(node), *args)
        env[node.output[0]] = np.asarray(out)
    return [env[o.name] for o in model.graph.output]


# --------------------------------------------------------------------------- tests

class Budget(unittest.TestCase):
    def test_kept_formula(self):
        self.assertEqual(ilsa_budget(0.35, 0.1, 96), (63, 57, 6))   # 96-33, floor(6.3)
        self.assertEqual(ilsa_budget(0.6, 0.1, 96), (39, 36, 3))    # 96-57, floor(3.9)
        self.assertEqual(ilsa_budget(0.6, 0.1, 63), (26, 24, 2))    # second layer on survivors
        self.assertEqual(ilsa_budget(0.0, 0.1, 96), (96, 87, 9))
        self.assertEqual(ilsa_budget(1.0, 0.1, 96), (0, 0, 0))
        self.assertEqual(floor_frac(0.29, 100), 29)                 # 0.29*100 = 28.999999...
        self.assertEqual(floor_frac(0.35, 384), 134)

    def test_split_budget(self):
        self.assertEqual(split_budget(63, [16] * 6), [11, 11, 11, 10, 10, 10])
        self.assertEqual(split_budget(10, [5, 3, 2]), [5, 3, 2])
        self.assertEqual(split_budget(7, [5, 3, 2]), [4, 2, 1])     # 3.5, 2.1, 1.4
        for total in range(0, 30):
            self.assertEqual(sum(split_budget(total, [9, 7, 13])), total)

    def test_parse(self):
        s = IlsaSpec.parse("layer=4,prune=0.6,recycle=0.2,strategy=per-view")
        self.assertEqual(s, IlsaSpec(4, 0.6, 0.2, "per-view"))
        self.assertEqual(IlsaSpec.parse("layer=2,prune=0.35"), IlsaSpec(2, 0.35))
        for bad in ("layer=2", "prune=0.3", "layer=0,prune=0.3", "layer=2,prune=1.5",
                    "layer=2,prune=x", "layer=2,prune=0.3,strategy=foo", "layer=2,prune=0.3,k=1",
                    "layer=2,,prune=0.3", "layer=2,layer=3,prune=0.1"):
            with self.assertRaises(ValueError, msg=bad):
                IlsaSpec.parse(bad)


class Layout(unittest.TestCase):
    def test_layout_matches_assembly(self):
        model = build_model(TINY)
        text_len = 30
        seq_len = TINY.seq_len(text_len)
        # code every token by its source: text k -> k, visual k -> 1000 + k
        text = torch.arange(text_len, dtype=torch.float32).reshape(1, -1, 1)
        vis = 1000 + torch.arange(TINY.visual_tokens, dtype=torch.float32).reshape(1, -1, 1)
        seq = model.assemble(text, vis)[0, :, 0].long().tolist()
        expect = []
        for seg in token_layout(TINY)["segments"]:
            n = text_len - TINY.fixed_text_len if isinstance(seg["length"], str) else seg["length"]
            self.assertEqual(seg["offset"], len(expect))
            base = 1000 if seg["source"] == "visual" else 0
            expect += range(base + seg["start"], base + seg["start"] + n)
        self.assertEqual(seq, expect)
        view_ids = view_ids_for(TINY, text_len)
        self.assertEqual(len(view_ids), seq_len)
        self.assertEqual([v for v, s in zip(view_ids.tolist(), seq) if s >= 1000],
                         [k // TINY.tokens_per_view for k in range(TINY.visual_tokens)])
        self.assertTrue(all(v == -1 for v, s in zip(view_ids.tolist(), seq) if s < 1000))


class Forward(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = build_model(TINY)
        cls.images, cls.text_ids = make_inputs(TINY, 24, 0)
        with torch.no_grad():
            cls.dense = cls.model(cls.images, cls.text_ids)

    def ilsa(self, *specs):
        with torch.no_grad():
            return self.model.forward_ilsa(self.images, self.text_ids, list(specs))

    def test_dense_deterministic_and_sane(self):
        with torch.no_grad():
            again = self.model(self.images, self.text_ids)
        self.assertTrue(torch.equal(again, self.dense))
        self.assertEqual(tuple(self.dense.shape), (1, TINY.traj_len, 3))
        self.assertTrue(torch.isfinite(self.dense).all())
        self.assertTrue(0.1 < self.dense.abs().max() < 10)
        self.assertTrue(torch.equal(build_model(TINY, 0)(self.images, self.text_ids), self.dense))

    def test_prune_zero_is_dense(self):
        for strategy in ("ilsa", "topk-only", "random", "per-view", "fastv"):
            traj, kept = self.ilsa(IlsaSpec(2, 0.0, strategy=strategy), IlsaSpec(4, 0.0))
            self.assertTrue(torch.equal(traj, self.dense), strategy)
            self.assertEqual(kept[2].tolist(), list(range(TINY.seq_len(24))))

    def test_kept_counts(self):
        text_len, V = 24, TINY.visual_tokens
        view_ids = view_ids_for(TINY, text_len)
        for strategy in ("ilsa", "topk-only", "random", "per-view", "fastv"):
            for layer in (1, 2, 6):
                traj, kept = self.ilsa(IlsaSpec(layer, 0.35, strategy=strategy))
                idx = kept[layer]
                self.assertTrue(torch.isfinite(traj).all())
                self.assertEqual(idx.dtype, torch.int64)
                self.assertTrue(bool((idx[1:] > idx[:-1]).all()), "ascending, unique")
                self.assertEqual(int((view_ids[idx] < 0).sum()), text_len, "all text kept")
                self.assertEqual(int((view_ids[idx] >= 0).sum()), ilsa_budget(0.35, 0.1, V)[0])
                if strategy == "per-view":
                    counts = torch.bincount(view_ids[idx][view_ids[idx] >= 0], minlength=6)
                    self.assertEqual(counts.tolist(), split_budget(63, [16] * 6))
        # two ILSA layers: the second one's budget uses the surviving visual count
        _, kept = self.ilsa(IlsaSpec(2, 0.35), IlsaSpec(4, 0.6))
        v2 = view_ids[kept[2]]
        self.assertEqual(len(kept[4]), text_len + ilsa_budget(0.6, 0.1, 63)[0])
        self.assertEqual(int((v2[kept[4]] < 0).sum()), text_len)

    def test_strategies_differ_and_random_seed(self):
        kept = {s: self.ilsa(IlsaSpec(2, 0.6, strategy=s))[1][2].tolist()
                for s in ("ilsa", "topk-only", "random", "per-view", "fastv")}
        self.assertEqual(len({tuple(v) for v in kept.values()}), 5)
        a = self.ilsa(IlsaSpec(2, 0.6, strategy="random", seed=1))[1][2]
        b = self.ilsa(IlsaSpec(2, 0.6, strategy="random", seed=1))[1][2]
        self.assertTrue(torch.equal(a, b))
        self.assertNotEqual(a.tolist(), kept["random"])

    def test_recycling_extends_topk(self):
        # ilsa's top-K is the first K of topk-only's ranking; recycling adds k_rec others.
        _, k_ilsa = self.ilsa(IlsaSpec(3, 0.6))
        _, k_top = self.ilsa(IlsaSpec(3, 0.6, strategy="topk-only"))
        _, k_top_k = self.ilsa(IlsaSpec(3, 0.6, recycle=0.0))
        self.assertTrue(torch.equal(k_top[3], k_top_k[3]))
        kept, K, k_rec = ilsa_budget(0.6, 0.1, TINY.visual_tokens)
        _, k_small = self.ilsa(IlsaSpec(3, 1 - K / TINY.visual_tokens, recycle=0.0))
        self.assertTrue(set(k_small[3].tolist()) <= set(k_ilsa[3].tolist()))
        self.assertEqual(len(set(k_ilsa[3].tolist()) - set(k_small[3].tolist())), k_rec)


class OnnxExport(unittest.TestCase):
    def test_export_matches_torch_at_two_text_lengths(self):
        with tempfile.TemporaryDirectory() as d:
            r = subprocess.run([sys.executable, os.path.join(HERE, "export.py"), "--config", "tiny",
                                "-o", d, "--text-len", "24"], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            proto = onnx.load(os.path.join(d, "model.onnx"))
            ref = np.load(os.path.join(d, "reference", "trajectory.npy"))
            images = np.load(os.path.join(d, "inputs", "images.npy"))
            text_ids = np.load(os.path.join(d, "inputs", "text_ids.npy"))
        (out,) = run_onnx(proto, {"images": images, "text_ids": text_ids})
        np.testing.assert_allclose(out, ref, rtol=1e-4, atol=1e-4)
        model = build_model(TINY)
        images, text_ids = make_inputs(TINY, 40, 3)         # dynamic text_len
        with torch.no_grad():
            ref40 = model(images, text_ids).numpy()
        (out40,) = run_onnx(proto, {"images": images.numpy(), "text_ids": text_ids.numpy()})
        np.testing.assert_allclose(out40, ref40, rtol=1e-4, atol=1e-4)
        meta = {p.key: p.value for p in proto.metadata_props}
        self.assertEqual(meta["etac.config"], "tiny")
        self.assertIn('"visual_tokens_per_view":16', meta["etac.token_layout"])

    def test_graph_only_export_matches_real_export(self):
        """The meta-device (llava7b) path gives the same graph as a real-weight export."""
        graphs = []
        with tempfile.TemporaryDirectory() as d:
            for graph_only in (False, True):
                cfg = dataclasses.replace(TINY, graph_only=graph_only)
                path = os.path.join(d, f"{graph_only}.onnx")
                export.torch_export(export.build(cfg, 0), *make_inputs(cfg, 24, 0), path, graph_only)
                proto = onnx.load(path)
                if graph_only:
                    export.params_to_sparse_external(proto, d)
                graphs.append(proto.graph)
        real, meta = graphs
        self.assertEqual([n.SerializeToString() for n in real.node],
                         [n.SerializeToString() for n in meta.node])
        self.assertEqual(sorted((t.name, tuple(t.dims), t.data_type) for t in real.initializer),
                         sorted((t.name, tuple(t.dims), t.data_type) for t in meta.initializer))
        self.assertEqual([i.SerializeToString() for i in real.input],
                         [i.SerializeToString() for i in meta.input])

    def test_cli_errors(self):
        with tempfile.TemporaryDirectory() as d:
            for bad in (["--config", "huge"], ["--config", "tiny", "--text-len", "16"],
                        ["--config", "tiny", "--ilsa", "layer=2"],
                        ["--config", "tiny", "--ilsa", "layer=7,prune=0.3"],
                        ["--config", "tiny", "--ilsa", "layer=2,prune=0.3", "--ilsa",
                         "layer=2,prune=0.5"]):
                r = subprocess.run([sys.executable, os.path.join(HERE, "export.py"), "-o", d, *bad],
                                   capture_output=True, text=True)
                self.assertEqual(r.returncode, 2, bad)
                self.assertIn("error", r.stderr)


if __name__ == "__main__":
    torch.set_num_threads(2)
    unittest.main()
