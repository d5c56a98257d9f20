#!/usr/bin/python3
"""Export an ETA-VLA config to ONNX with sample inputs and PyTorch reference outputs.

  /usr/bin/python3 models/export.py --config tiny -o out/tiny [--text-len N] [--seed S]
      [--ilsa layer=L,prune=P[,recycle=R][,strategy=S][,seed=N] ...] [--scorer [K]]
  /usr/bin/python3 models/export.py --variant NAME -o DIR [same options] [--no-constant-folding]
  /usr/bin/python3 models/export.py --list-variants

Writes DIR/model.onnx (always the dense model; opset 17; text_ids axis 1 dynamic),
DIR/inputs/{images,text_ids}.npy, DIR/reference/trajectory.npy (the ILSA forward when
--ilsa is given, plus trajectory_dense.npy and ilsa_kept_layer{L}.npy), DIR/export.json.
Graph-only configs (llava7b) get external-data initializers in a sparse DIR/weights.bin
and no reference outputs. --scorer adds the trajectory scorer (paper §III-D) over K candidate
trajectories (default 64): outputs trajectory (refined), trajectory_decoder, scores, chosen,
sub_scores, each with its reference. --variant exports an independently written variant from
models/variants/ (its own opset, no etac.* metadata). See models/README.md.
"""

import argparse
import contextlib
import dataclasses
import json
import os
import sys
import time

import numpy as np
import onnx
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from eta_vla import (CONFIGS, Config, EtaVla, IlsaSpec, build_model,  # noqa: E402
                     check_ilsa_specs, param_count, token_layout)
import variants  # noqa: E402

OPSET = 17
WEIGHTS_FILE = "weights.bin"
ALIGN = 64  # byte alignment of each tensor in weights.bin


class UsageError(Exception):
    pass


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    which = ap.add_mutually_exclusive_group(required=True)
    which.add_argument("--config", help=f"one of {', '.join(CONFIGS)}")
    which.add_argument("--variant", help=f"an independently written variant: "
                                         f"{', '.join(variants.NAMES)} (models/variants/)")
    which.add_argument("--list-variants", action="store_true",
                       help="print the variants and what each covers, then exit")
    ap.add_argument("-o", "--output", metavar="DIR")
    ap.add_argument("--text-len", type=int, help="length of text_ids (default: per config)")
    ap.add_argument("--seed", type=int, default=0, help="weights and inputs seed (default 0)")
    ap.add_argument("--ilsa", action="append", default=[], metavar="SPEC",
                    help="layer=L,prune=P[,recycle=R][,strategy=S][,seed=N]; repeatable")
    ap.add_argument("--scorer", type=int, nargs="?", const=64, default=0, metavar="K",
                    help="--config only: add the trajectory scorer over K candidate trajectories "
                         "(default 64) plus the decoder's")
    ap.add_argument("--no-constant-folding", action="store_true",
                    help="--variant only: torch.onnx.export(do_constant_folding=False), leaving "
                         "shape subgraphs, weight transposes and constant arithmetic in the graph "
                         "(the neox variant always exports so)")
    args = ap.parse_args(argv)
    if args.list_variants:
        return args, None, []
    if args.output is None:
        raise UsageError("-o/--output DIR is required")
    if args.variant is not None:
        return parse_variant_args(args)
    if args.no_constant_folding:
        raise UsageError("--no-constant-folding applies to --variant exports only")
    if args.config not in CONFIGS:
        raise UsageError(f"unknown config {args.config!r}; choose from {', '.join(CONFIGS)}")
    if args.scorer < 0:
        raise UsageError(f"--scorer K must be >= 1, got {args.scorer}")
    cfg = dataclasses.replace(CONFIGS[args.config], scorer_vocab=args.scorer)
    if args.text_len is None:
        args.text_len = cfg.default_text_len
    if args.text_len < cfg.min_text_len:
        raise UsageError(
            f"--text-len {args.text_len} too short for {cfg.name}: needs > prefix_len + "
            f"cameras*tag_len = {cfg.prefix_len} + {cfg.cameras}*{cfg.tag_len} = "
            f"{cfg.fixed_text_len} (at least one instruction token)")
    try:
        specs = [IlsaSpec.parse(s) for s in args.ilsa]
        check_ilsa_specs(cfg, specs)
    except ValueError as e:
        raise UsageError(str(e)) from None
    return args, cfg, specs


def parse_variant_args(args):
    try:
        module = variants.load(args.variant)
    except KeyError:
        raise UsageError(f"unknown variant {args.variant!r}; choose from "
                         f"{', '.join(variants.NAMES)}") from None
    info = module.INFO
    if args.text_len is None:
        args.text_len = info.default_text_len
    if args.text_len < info.min_text_len:
        raise UsageError(f"--text-len {args.text_len} too short for variant {info.name}: "
                         f"needs >= {info.min_text_len}")
    if info.max_text_len is not None and args.text_len > info.max_text_len:
        raise UsageError(f"--text-len {args.text_len} too long for variant {info.name}: "
                         f"at most {info.max_text_len} (RoPE cache size)")
    try:
        specs = [IlsaSpec.parse(s) for s in args.ilsa]
        variants.common.check_specs(info, specs)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.scorer:
        raise UsageError("--scorer applies to --config exports only")
    return args, module, specs


def export_variant(args, module, specs) -> int:
    """--variant: the variant's own opset, grad-mode export with parameters that still
    require grad (torch 1.13's nn.MultiheadAttention / nn.Transformer*Layer take a fused
    fast path without an ONNX export when no parameter requires grad or grad is off), and
    the references computed in that same mode. No etac.* metadata: etac has to trace the
    token layout from the graph itself, as for any third-party export."""
    info = module.INFO
    folding = info.constant_folding and not args.no_constant_folding
    out = args.output
    os.makedirs(out, exist_ok=True)
    onnx_path = os.path.join(out, "model.onnx")
    t0 = time.time()
    model = module.build(args.seed)
    g = torch.Generator().manual_seed(args.seed)
    images = torch.randn(1, info.frames, info.cameras, 3, info.image_size, info.image_size,
                         generator=g)
    text_ids = torch.randint(0, info.vocab, (1, args.text_len), generator=g, dtype=torch.int64)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"variant {info.name}: {n_params:,} parameters, V={info.visual_tokens}, "
          f"L={args.text_len + info.visual_tokens} (text_len={args.text_len}), opset {info.opset}"
          f"{'' if folding else ', no constant folding'}")
    with torch.enable_grad():
        t1 = time.time()
        torch.onnx.export(model, (images, text_ids), onnx_path, opset_version=info.opset,
                          input_names=["images", "text_ids"], output_names=["trajectory"],
                          dynamic_axes={"text_ids": {1: "text_len"}},
                          do_constant_folding=folding)
        t2 = time.time()
        dense = model(images, text_ids).detach()
        ref = {"trajectory": dense}
        if specs:
            traj, kept = model.forward_ilsa(images, text_ids, specs)
            ref = {"trajectory": traj.detach(), "trajectory_dense": dense}
            for layer, idx in sorted(kept.items()):
                ref[f"ilsa_kept_layer{layer}"] = idx
                print(f"ILSA layer {layer}: kept {len(idx)} positions of its input sequence")
    if not torch.isfinite(ref["trajectory"]).all():
        print("export.py: error: reference trajectory is not finite", file=sys.stderr)
        return 1
    written = [onnx_path]
    for name, t in (("images", images), ("text_ids", text_ids)):
        written.append(os.path.join(out, "inputs", f"{name}.npy"))
        save_npy(written[-1], t)
    for name, t in ref.items():
        written.append(os.path.join(out, "reference", f"{name}.npy"))
        save_npy(written[-1], t)
    written.append(os.path.join(out, "export.json"))
    with open(written[-1], "w") as f:
        json.dump({"argv": sys.argv, "variant": info.to_json(), "text_len": args.text_len,
                   "seed": args.seed, "ilsa": [s.to_json() for s in specs],
                   "opset": info.opset, "constant_folding": folding}, f, indent=2)
    onnx.checker.check_model(onnx_path, full_check=True)
    reloaded = onnx.load(onnx_path)
    assert [i.name for i in reloaded.graph.input] == ["images", "text_ids"]
    assert [o.name for o in reloaded.graph.output] == ["trajectory"]
    assert not any(p.key.startswith("etac.") for p in reloaded.metadata_props)
    print(f"onnx.checker OK; {len(reloaded.graph.node)} nodes, "
          f"{len(reloaded.graph.initializer)} initializers")
    print(f"build {t1 - t0:.1f}s, torch.onnx.export {t2 - t1:.1f}s, total {time.time() - t0:.1f}s")
    for p in written:
        print(f"  {p}  {size_str(p)}")
    return 0


def make_inputs(cfg: Config, text_len: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    images = torch.randn(1, cfg.frames, cfg.cameras, 3, cfg.image_size, cfg.image_size, generator=g)
    text_ids = torch.randint(0, cfg.vocab, (1, text_len), generator=g, dtype=torch.int64)
    return images, text_ids


def build(cfg: Config, seed: int) -> EtaVla:
    if not cfg.graph_only:
        return build_model(cfg, seed)
    # torch.empty parameters only reserve (never touched) virtual memory; moving the module
    # to the meta device releases it. Meta tensors have shapes but no data.
    return EtaVla(cfg).to("meta").eval()


@contextlib.contextmanager
def _no_param_values():
    """torch 1.13's exporter serialises parameter values into every per-node ONNX shape
    inference call (and cannot for meta tensors). Graph-only export needs no values: hide
    the parameters from the exporter's name->tensor map, so they are plain typed graph
    inputs (shapes come from the trace)."""
    original = torch.onnx.utils._get_named_param_dict
    torch.onnx.utils._get_named_param_dict = lambda graph, params: {}
    try:
        yield
    finally:
        torch.onnx.utils._get_named_param_dict = original


def torch_export(model: EtaVla, images, text_ids, path: str, graph_only: bool):
    # Grad mode stays on (torch.no_grad can change traced paths); parameters just don't
    # require grad, so autograd records nothing.
    for p in model.parameters():
        p.requires_grad_(False)
    kwargs = dict(opset_version=OPSET, input_names=["images", "text_ids"],
                  output_names=model.output_names(), dynamic_axes={"text_ids": {1: "text_len"}},
                  do_constant_folding=True)
    if not graph_only:
        torch.onnx.export(model, (images, text_ids), path, export_params=True, **kwargs)
        return
    # Graph-only: trace on the meta device (no compute, no weight memory); parameters
    # become extra graph inputs, turned into external initializers afterwards.
    with _no_param_values():
        torch.onnx.export(model, (images.to("meta"), text_ids.to("meta")), path,
                          export_params=False, **kwargs)


def params_to_sparse_external(model_proto: onnx.ModelProto, out_dir: str) -> int:
    """Graph-only export: parameters arrive as extra graph inputs. Turn each into an
    initializer stored as external data in WEIGHTS_FILE (sparse file of the right size)."""
    graph = model_proto.graph
    real_inputs, params = [], []
    for vi in graph.input:
        copy = onnx.ValueInfoProto()
        copy.CopyFrom(vi)
        (real_inputs if vi.name in ("images", "text_ids") else params).append(copy)
    offset = 0
    for vi in params:
        tt = vi.type.tensor_type
        dims = [d.dim_value for d in tt.shape.dim]
        nbytes = int(np.prod(dims, dtype=np.int64)) * onnx.mapping.TENSOR_TYPE_TO_NP_TYPE[
            tt.elem_type].itemsize
        t = onnx.TensorProto(name=vi.name, dims=dims, data_type=tt.elem_type,
                             data_location=onnx.TensorProto.EXTERNAL)
        for k, v in (("location", WEIGHTS_FILE), ("offset", str(offset)), ("length", str(nbytes))):
            t.external_data.add(key=k, value=v)
        graph.initializer.append(t)
        offset += -(-nbytes // ALIGN) * ALIGN
    del graph.input[:]
    graph.input.extend(real_inputs)
    with open(os.path.join(out_dir, WEIGHTS_FILE), "wb") as f:
        f.truncate(offset)  # sparse: no data blocks written
    return offset


def add_metadata(model_proto: onnx.ModelProto, cfg: Config):
    for key, value in (("etac.token_layout", json.dumps(token_layout(cfg), separators=(",", ":"))),
                       ("etac.config", cfg.name),
                       ("etac.config_json", json.dumps(cfg.to_json(), separators=(",", ":")))):
        model_proto.metadata_props.add(key=key, value=value)


def check_initializer_names(model_proto: onnx.ModelProto, model: EtaVla):
    """Every parameter/buffer should be an initializer of the same name (README promise)."""
    names = {t.name for t in model_proto.graph.initializer}
    missing = [n for n in model.state_dict() if n not in names]
    if missing:
        print(f"note: {len(missing)} parameters have no same-named initializer: "
              f"{missing[:5]}{' ...' if len(missing) > 5 else ''}")


def save_npy(path, tensor):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.save(path, tensor.detach().numpy())


def size_str(path):
    n = os.path.getsize(path)
    return f"{n / 2**20:.2f} MiB" if n >= 2**20 else f"{n} B"


def main(argv=None):
    try:
        args, cfg, specs = parse_args(argv)
    except UsageError as e:
        print(f"export.py: error: {e}", file=sys.stderr)
        return 2
    if args.list_variants:
        for name in variants.NAMES:
            print(f"{name}: {variants.load(name).INFO.summary}")
        return 0
    if args.variant is not None:
        return export_variant(args, cfg, specs)
    out = args.output
    os.makedirs(out, exist_ok=True)
    onnx_path = os.path.join(out, "model.onnx")

    t0 = time.time()
    model = build(cfg, args.seed)
    images, text_ids = make_inputs(cfg, args.text_len, args.seed)
    print(f"config {cfg.name}: {param_count(model):,} parameters, V={cfg.visual_tokens}, "
          f"L={cfg.seq_len(args.text_len)} (text_len={args.text_len})")

    t1 = time.time()
    torch_export(model, images, text_ids, onnx_path, cfg.graph_only)
    t2 = time.time()
    proto = onnx.load(onnx_path)
    weights_bytes = params_to_sparse_external(proto, out) if cfg.graph_only else None
    check_initializer_names(proto, model)
    add_metadata(proto, cfg)
    onnx.save(proto, onnx_path)
    del proto

    written = [onnx_path]
    save_npy(os.path.join(out, "inputs", "images.npy"), images)
    save_npy(os.path.join(out, "inputs", "text_ids.npy"), text_ids)
    written += [os.path.join(out, "inputs", f) for f in ("images.npy", "text_ids.npy")]

    ref_dir = os.path.join(out, "reference")
    if cfg.graph_only:
        written.append(os.path.join(out, WEIGHTS_FILE))
        print(f"note: {cfg.name} is graph-only (weights are a sparse {WEIGHTS_FILE} of "
              f"{weights_bytes / 2**30:.2f} GiB apparent size); no reference outputs written")
    else:
        names = model.output_names()

        def named(outs):
            return dict(zip(names, outs if isinstance(outs, tuple) else (outs,)))

        with torch.no_grad():
            dense = named(model(images, text_ids))
            if specs:
                ilsa, kept = model.forward_ilsa(images, text_ids, specs)
                ref = named(ilsa)
                save_npy(os.path.join(ref_dir, "trajectory_dense.npy"), dense["trajectory"])
                written.append(os.path.join(ref_dir, "trajectory_dense.npy"))
                for layer, idx in sorted(kept.items()):
                    p = os.path.join(ref_dir, f"ilsa_kept_layer{layer}.npy")
                    save_npy(p, idx)
                    written.append(p)
                    print(f"ILSA layer {layer}: kept {len(idx)} positions "
                          f"({len(idx) - args.text_len} visual) of its input sequence")
            else:
                ref = dense
        if not torch.isfinite(ref["trajectory"]).all():
            print("export.py: error: reference trajectory is not finite", file=sys.stderr)
            return 1
        if "scores" in ref:
            top2 = torch.topk(ref["scores"][0], 2).values
            print(f"scorer: {len(ref['scores'][0])} candidates, chosen {int(ref['chosen'][0])}, "
                  f"score {float(top2[0]):.6f} (runner-up {float(top2[1]):.6f})")
        for name, t in ref.items():
            save_npy(os.path.join(ref_dir, f"{name}.npy"), t)
            written.append(os.path.join(ref_dir, f"{name}.npy"))

    with open(os.path.join(out, "export.json"), "w") as f:
        json.dump({"argv": sys.argv if argv is None else ["export.py", *argv],
                   "config": cfg.to_json(), "text_len": args.text_len, "seed": args.seed,
                   "ilsa": [s.to_json() for s in specs], "opset": OPSET,
                   "graph_only": cfg.graph_only}, f, indent=2)
    written.append(os.path.join(out, "export.json"))

    # Verification (no onnxruntime here): checker on the file (resolves external data) with
    # strict type/shape inference, then a re-load.
    onnx.checker.check_model(onnx_path, full_check=True)
    reloaded = onnx.load(onnx_path, load_external_data=False)
    assert [i.name for i in reloaded.graph.input] == ["images", "text_ids"]
    assert [o.name for o in reloaded.graph.output] == model.output_names()
    print(f"onnx.checker OK; {len(reloaded.graph.node)} nodes, "
          f"{len(reloaded.graph.initializer)} initializers")
    print(f"build {t1 - t0:.1f}s, torch.onnx.export {t2 - t1:.1f}s, total {time.time() - t0:.1f}s")
    for p in written:
        print(f"  {p}  {size_str(p)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
