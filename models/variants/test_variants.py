#!/usr/bin/python3
"""Self-checks of the variant zoo (`/usr/bin/python3 models/variants/test_variants.py`, ~1 min).

- every export is faithful: the numpy ONNX interpreter (onnx_numpy.py) on the exported
  graph matches PyTorch at the export's text length and at another one (dynamic axis);
- the graphs carry the spellings the variant promises (If, Trilu, Einsum, opset 14 ->
  no LayerNormalization, ...) and no etac.* metadata;
- the shared ILSA selection equals models/eta_vla.py's on the tiny config, and each
  variant's ILSA forward keeps the documented budget (prune=0 -> dense bit for bit);
- the model code of a variant never imports eta_vla;
- export.py --variant errors.
"""

import collections
import io
import os
import re
import sys
import tempfile
import unittest
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import onnx
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
MODELS = os.path.dirname(HERE)
sys.path.insert(0, MODELS)
import eta_vla  # noqa: E402
import export  # noqa: E402
import variants  # noqa: E402
from variants import common, onnx_numpy  # noqa: E402

TOL = 1e-4


def rel_err(got, ref):
    got, ref = np.asarray(got, np.float64), np.asarray(ref, np.float64)
    return float(np.abs(got - ref).max() / np.abs(ref).max())


def op_types(graph, acc=None):
    acc = collections.Counter() if acc is None else acc
    for n in graph.node:
        acc[n.op_type] += 1
        for a in n.attribute:
            if a.type == onnx.AttributeProto.GRAPH:
                op_types(a.g, acc)
    return acc


def quiet_main(argv):
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        try:
            return export.main(argv)
        except SystemExit as e:   # argparse errors
            return e.code


# what each variant's graph must (or must not) contain
EXPECT = {
    "hf_llama": dict(opset=17, has={"If", "Trilu", "Einsum", "Expand", "Conv", "Gather"}),
    "gptj": dict(opset=14, has={"Trilu", "Where", "Not", "Tanh", "Split"},
                 lacks={"LayerNormalization", "If", "Einsum"}),
    "qwen2": dict(opset=17, has={"Where", "Expand", "Erf", "Conv", "Greater"},
                  lacks={"Trilu", "If"}),
    # the ViT and decoder softmaxes are written out (Exp, ReduceMax, ReduceSum, Div); no
    # constant folding: the weight transposes stay Transpose nodes of initializers
    "neox": dict(opset=13, has={"Einsum", "Exp", "ReduceMax", "ReduceSum", "Where",
                                "ConstantOfShape", "Erf", "Sqrt"},
                 lacks={"LayerNormalization", "Trilu", "If", "Conv", "Sigmoid"}, softmax=5,
                 unfolded=True),
}


class VariantExports(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.dirs = {}
        for name in variants.NAMES:
            d = os.path.join(cls.tmp.name, name)
            rc = quiet_main(["--variant", name, "-o", d, "--text-len", "24",
                             "--ilsa", "layer=2,prune=0.35,recycle=0.1"])
            assert rc == 0, f"export of {name} failed ({rc})"
            cls.dirs[name] = d

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_onnx_matches_torch_at_two_text_lengths(self):
        for name in variants.NAMES:
            with self.subTest(variant=name):
                d = self.dirs[name]
                proto = onnx.load(os.path.join(d, "model.onnx"))
                feeds = {k: np.load(os.path.join(d, "inputs", k + ".npy"))
                         for k in ("images", "text_ids")}
                got = onnx_numpy.run(proto, feeds)[0]
                ref = np.load(os.path.join(d, "reference", "trajectory_dense.npy"))
                self.assertLessEqual(rel_err(got, ref), TOL)
                # another text length through the same graph
                module = variants.load(name)
                model = module.build(0)
                ids = torch.randint(0, module.INFO.vocab, (1, 41),
                                    generator=torch.Generator().manual_seed(5))
                with torch.enable_grad():
                    ref41 = model(torch.from_numpy(feeds["images"]), ids).detach().numpy()
                got41 = onnx_numpy.run(proto, {"images": feeds["images"],
                                               "text_ids": ids.numpy()})[0]
                self.assertEqual(got41.shape, (1, module.INFO.traj_len, 3))
                self.assertLessEqual(rel_err(got41, ref41), TOL)
                self.assertGreater(rel_err(ref41, ref), 1e-3)  # the text matters

    def test_graph_spellings_and_no_layout_metadata(self):
        for name in variants.NAMES:
            with self.subTest(variant=name):
                proto = onnx.load(os.path.join(self.dirs[name], "model.onnx"))
                ops = op_types(proto.graph)
                exp = EXPECT[name]
                self.assertEqual(proto.opset_import[0].version, exp["opset"])
                self.assertFalse(exp["has"] - set(ops), f"missing ops in {name}")
                self.assertFalse(exp.get("lacks", set()) & set(ops), f"unexpected ops in {name}")
                # 2 ViT + 1 TFM + 3 LLM + 2 decoder, unless written out
                self.assertEqual(ops["Softmax"], exp.get("softmax", 8))
                inits = {t.name for t in proto.graph.initializer}
                transposed = any(n.op_type == "Transpose" and n.input[0] in inits
                                 for n in proto.graph.node)
                self.assertEqual(transposed, exp.get("unfolded", False))
                self.assertFalse([p.key for p in proto.metadata_props if p.key.startswith("etac.")])
                dim = proto.graph.input[1].type.tensor_type.shape.dim[1]
                self.assertEqual(dim.dim_param, "text_len")

    def test_ilsa_reference_files(self):
        for name in variants.NAMES:
            with self.subTest(variant=name):
                ref = os.path.join(self.dirs[name], "reference")
                info = variants.load(name).INFO
                kept = np.load(os.path.join(ref, "ilsa_kept_layer2.npy"))
                self.assertEqual(kept.dtype, np.int64)
                self.assertTrue((np.diff(kept) > 0).all())
                n_kept, _, _ = eta_vla.ilsa_budget(0.35, 0.1, info.visual_tokens)
                self.assertEqual(len(kept), 24 + n_kept)
                vids = variants.load(name).view_ids(24)
                self.assertTrue((vids[torch.from_numpy(kept)] < 0).sum() == 24)  # text all kept
                traj = np.load(os.path.join(ref, "trajectory.npy"))
                dense = np.load(os.path.join(ref, "trajectory_dense.npy"))
                self.assertGreater(rel_err(traj, dense), 1e-4)


class VariantIlsa(unittest.TestCase):
    def test_shared_selection_equals_eta_vla(self):
        """common.ilsa_select with eta_vla's own modules plugged in == eta_vla.ilsa_select."""
        cfg = eta_vla.CONFIGS["tiny"]
        model = eta_vla.build_model(cfg, 0)
        seq = model._sequence(*export.make_inputs(cfg, 24, 0))
        vids = eta_vla.view_ids_for(cfg, 24)
        h = seq[0]
        layer = model.llm.layers[1]
        with torch.no_grad():
            h = layer(h[None], *model.llm.rope(torch.arange(len(vids))),
                      eta_vla.causal_mask(torch.arange(len(vids))))[0][0]
            a = layer.attn
            for spec in ("layer=2,prune=0.35", "layer=2,prune=0.6,recycle=0.3",
                         "layer=2,prune=0.5,strategy=topk-only",
                         "layer=2,prune=0.35,strategy=per-view",
                         "layer=2,prune=0.5,strategy=random,seed=3"):
                s = eta_vla.IlsaSpec.parse(spec)
                ours = common.ilsa_select(s, h, vids, layer.attn_norm, a.q_proj, a.k_proj,
                                          a.heads, a.heads, a.head_dim)
                theirs = eta_vla.ilsa_select(s, layer, h, vids, None)
                self.assertTrue(torch.equal(ours, theirs), spec)

    def test_gqa_scores_use_kv_groups(self):
        """With kv heads repeated explicitly (MHA weights), GQA scoring is unchanged."""
        torch.manual_seed(0)
        L, H, KV, hd = 10, 4, 2, 8
        x = torch.randn(L, H * hd)
        wq, wk = torch.nn.Linear(H * hd, H * hd), torch.nn.Linear(H * hd, KV * hd)
        wk_full = torch.nn.Linear(H * hd, H * hd)
        with torch.no_grad():  # query head j uses kv head j // 2
            wk_full.weight.copy_(wk.weight.view(KV, 1, hd, -1).expand(KV, 2, hd, -1).reshape(H * hd, -1))
            wk_full.bias.copy_(wk.bias.view(KV, 1, hd).expand(KV, 2, hd).reshape(-1))
        anchors = torch.tensor([1, 4, 7])
        gqa = common.semantic_scores(x, anchors, wq, wk, H, KV, hd)
        mha = common.semantic_scores(x, anchors, wq, wk_full, H, H, hd)
        self.assertTrue(torch.allclose(gqa, mha, atol=1e-6))

    def test_variant_ilsa_budgets(self):
        for name in variants.NAMES:
            module = variants.load(name)
            info, model = module.INFO, module.build(0)
            g = torch.Generator().manual_seed(1)
            images = torch.randn(1, info.frames, info.cameras, 3, info.image_size,
                                 info.image_size, generator=g)
            ids = torch.randint(0, info.vocab, (1, 30), generator=g)
            vids = module.view_ids(30)
            self.assertEqual(len(vids), 30 + info.visual_tokens)
            self.assertEqual(int((vids < 0).sum()), 30)
            with self.subTest(variant=name), torch.enable_grad():
                dense = model(images, ids)
                same, kept = model.forward_ilsa(images, ids, [eta_vla.IlsaSpec(2, 0.0)])
                self.assertTrue(torch.equal(same, dense))
                self.assertEqual(len(kept[2]), len(vids))
                specs = [eta_vla.IlsaSpec(1, 0.6), eta_vla.IlsaSpec(2, 0.35)]
                traj, kept = model.forward_ilsa(images, ids, specs)
                v1 = eta_vla.ilsa_budget(0.6, 0.1, info.visual_tokens)[0]
                v2 = eta_vla.ilsa_budget(0.35, 0.1, v1)[0]
                self.assertEqual(len(kept[1]), 30 + v1)
                self.assertEqual(len(kept[2]), 30 + v2)
                self.assertTrue(torch.isfinite(traj).all())


class VariantSources(unittest.TestCase):
    def test_weights_follow_the_seed(self):
        for name in variants.NAMES:
            module = variants.load(name)
            a, b, c = (module.build(s).state_dict() for s in (0, 0, 1))
            self.assertTrue(all(torch.equal(a[k], b[k]) for k in a), name)
            self.assertFalse(all(torch.equal(a[k], c[k]) for k in a), name)
            # no parameter left at a constant value (the exporter would merge them)
            for k, p in module.build(0).named_parameters():
                self.assertGreater(float(p.std()) if p.numel() > 1 else 1.0, 0.0, k)


    def test_model_code_is_independent(self):
        for name in variants.NAMES:
            src = open(os.path.join(HERE, name + ".py")).read()
            self.assertIsNone(re.search(r"\beta_vla\b", src), name)
            self.assertIn("from . import common", src)

    def test_cli_errors(self):
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "x")
            for argv in (["--variant", "nope", "-o", out],
                         ["--variant", "gptj", "--config", "tiny", "-o", out],
                         ["--variant", "hf_llama", "-o", out, "--text-len", "8"],
                         ["--variant", "qwen2", "-o", out, "--ilsa", "layer=4,prune=0.5"],
                         ["--variant", "gptj", "-o", out, "--ilsa", "layer=1,prune=0.5,strategy=fastv"],
                         ["--variant", "gptj"],
                         ["--config", "tiny", "-o", out, "--no-constant-folding"]):
                self.assertEqual(quiet_main(argv), 2, argv)
            self.assertFalse(os.path.exists(out))
            self.assertEqual(quiet_main(["--list-variants"]), 0)


if __name__ == "__main__":
    unittest.main(verbosity=2)
