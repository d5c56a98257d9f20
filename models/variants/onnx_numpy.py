"""A small numpy ONNX interpreter: just the ops the variant exports use (If included), so
the exports can be checked against PyTorch without onnxruntime or etac.

  outputs = run(model_proto, {"images": ..., "text_ids": ...})   # list, graph output order

Float math is float32 like the graph (Erf via math.erf in float64). An op outside OPS
raises NotImplementedError naming the node.
"""

import math
from typing import Dict

import numpy as np
import onnx
from onnx import numpy_helper

_erf = np.vectorize(math.erf, otypes=[np.float64])


def _attrs(node) -> dict:
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def _axes(x, axes):
    return tuple(int(a) % x.ndim for a in axes)


def _slice(x, starts, ends, axes=None, steps=None):
    axes = range(len(starts)) if axes is None else _axes(x, axes)
    steps = [1] * len(starts) if steps is None else steps
    for s, e, a, st in zip(starts, ends, axes, steps):
        n, s, e, st = x.shape[a], int(s), int(e), int(st)
        s, e = (s + n if s < 0 else s), (e + n if e < 0 else e)
        if st > 0:
            s, e = min(max(s, 0), n), min(max(e, 0), n)
        else:
            s, e = min(max(s, 0), n - 1), min(max(e, -1), n - 1)
        x = np.take(x, np.arange(s, e, st, dtype=np.int64), axis=a)
    return x


def _reshape(x, shape, allowzero=0):
    shape = [int(d) for d in shape]
    if not allowzero:
        shape = [x.shape[i] if d == 0 else d for i, d in enumerate(shape)]
    return x.reshape(shape)


def _softmax(x, axis):
    e = np.exp(x - x.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def _layer_norm(x, w, b=None, axis=-1, epsilon=1e-5, **_):
    axes = tuple(range(axis % x.ndim, x.ndim))
    mu = x.mean(axes, keepdims=True)
    var = ((x - mu) ** 2).mean(axes, keepdims=True)
    y = (x - mu) / np.sqrt(var + np.float32(epsilon)) * w
    return y if b is None else y + b


def _conv(x, w, b=None, strides=(1, 1), pads=(0, 0, 0, 0), dilations=(1, 1), group=1, **_):
    if group != 1 or tuple(dilations) != (1, 1):
        raise NotImplementedError("Conv with groups or dilations")
    x = np.pad(x, ((0, 0), (0, 0), (pads[0], pads[2]), (pads[1], pads[3])))
    kh, kw = w.shape[2:]
    win = np.lib.stride_tricks.sliding_window_view(x, (kh, kw), axis=(2, 3))
    win = win[:, :, ::strides[0], ::strides[1]]               # [N, C, OH, OW, kh, kw]
    y = np.einsum("nchwij,ocij->nohw", win, w, optimize=True).astype(x.dtype)
    return y if b is None else y + b[None, :, None, None]


def _gemm(a, b, c=None, alpha=1.0, beta=1.0, transA=0, transB=0):
    y = np.float32(alpha) * ((a.T if transA else a) @ (b.T if transB else b))
    return y if c is None else y + np.float32(beta) * c


def _div(a, b):
    if np.issubdtype(a.dtype, np.integer):
        return (np.trunc(a / b)).astype(a.dtype)
    return a / b


def _split(x, split=None, axis=0, n_out=1):
    if split is None:
        split = [x.shape[axis] // n_out] * n_out
    return np.split(x, np.cumsum(split)[:-1], axis=axis)


def _reduce(fn, x, axes=None, keepdims=1, noop_with_empty_axes=0):
    if axes is None or len(axes) == 0:
        if noop_with_empty_axes:
            return x
        axes = range(x.ndim)
    return fn(x, axis=_axes(x, axes), keepdims=bool(keepdims))


def _constant(value=None, value_float=None, value_int=None, value_ints=None, value_floats=None):
    if value is not None:
        return numpy_helper.to_array(value)
    if value_float is not None:
        return np.array(value_float, np.float32)
    if value_int is not None:
        return np.array(value_int, np.int64)
    if value_ints is not None:
        return np.array(value_ints, np.int64)
    return np.array(value_floats, np.float32)


def _trilu(x, k=None, upper=1):
    k = 0 if k is None else int(k)
    return np.triu(x, k) if upper else np.tril(x, k)


def _pad(x, pads, value=None, axes=None, mode="constant"):
    if mode != "constant" or axes is not None:
        raise NotImplementedError(f"Pad mode {mode} / axes")
    n = x.ndim
    width = [(int(pads[i]), int(pads[i + n])) for i in range(n)]
    return np.pad(x, width, constant_values=0 if value is None else value.item())


OPS = {
    "Add": lambda a, x, y: x + y, "Sub": lambda a, x, y: x - y, "Mul": lambda a, x, y: x * y,
    "Div": lambda a, x, y: _div(x, y), "Pow": lambda a, x, y: np.power(x, y).astype(x.dtype),
    "MatMul": lambda a, x, y: np.matmul(x, y), "Sqrt": lambda a, x: np.sqrt(x),
    "Neg": lambda a, x: -x, "Relu": lambda a, x: np.maximum(x, 0).astype(x.dtype), "Not": lambda a, x: ~x, "Tanh": lambda a, x: np.tanh(x),
    "Erf": lambda a, x: _erf(x).astype(x.dtype),
    "Sigmoid": lambda a, x: (1 / (1 + np.exp(-x))).astype(x.dtype),
    "Exp": lambda a, x: np.exp(x), "Cos": lambda a, x: np.cos(x), "Sin": lambda a, x: np.sin(x),
    "Equal": lambda a, x, y: x == y, "Greater": lambda a, x, y: x > y,
    "Where": lambda a, c, x, y: np.where(c, x, y), "Identity": lambda a, x: x,
    "Softmax": lambda a, x: _softmax(x, a.get("axis", -1)),
    "LayerNormalization": lambda a, *xs: _layer_norm(*xs, **a),
    "Conv": lambda a, *xs: _conv(*xs, **{k: v for k, v in a.items() if k != "kernel_shape"}),
    "Gemm": lambda a, *xs: _gemm(*xs, **a),
    "Einsum": lambda a, *xs: np.einsum(a["equation"], *xs).astype(xs[0].dtype),
    "Reshape": lambda a, x, s: _reshape(x, s, a.get("allowzero", 0)),
    "Transpose": lambda a, x: x.transpose(a.get("perm")),
    "Slice": lambda a, x, *r: _slice(x, *r), "Concat": lambda a, *xs: np.concatenate(xs, a["axis"]),
    "Gather": lambda a, x, i: np.take(x, i, axis=a.get("axis", 0)),
    "Shape": lambda a, x: np.array(x.shape, np.int64),
    "Unsqueeze": lambda a, x, ax: np.expand_dims(x, tuple(int(i) for i in ax)),
    "Squeeze": lambda a, x, ax=None: np.squeeze(x, None if ax is None else _axes(x, ax)),
    "ReduceMean": lambda a, x: _reduce(np.mean, x, a.get("axes"), a.get("keepdims", 1)),
    "ReduceMax": lambda a, x: _reduce(np.max, x, a.get("axes"), a.get("keepdims", 1)),
    "ReduceSum": lambda a, x, ax=None: _reduce(np.sum, x, ax, a.get("keepdims", 1),
                                              a.get("noop_with_empty_axes", 0)),
    "Cast": lambda a, x: x.astype(onnx.mapping.TENSOR_TYPE_TO_NP_TYPE[a["to"]]),
    "Range": lambda a, s, l, d: np.arange(s, l, d, dtype=s.dtype),
    "ConstantOfShape": lambda a, s: np.full(
        [int(d) for d in s], numpy_helper.to_array(a["value"])[0] if "value" in a else np.float32(0)),
    "Constant": lambda a: _constant(**a),
    "Expand": lambda a, x, s: np.broadcast_to(
        x, np.broadcast_shapes(x.shape, tuple(int(d) for d in s))).copy(),
    "Trilu": lambda a, x, k=None: _trilu(x, k, a.get("upper", 1)),
    "Pad": lambda a, x, p, v=None, ax=None: _pad(x, p, v, ax, a.get("mode", "constant")),
}


def _run_graph(graph, env: Dict[str, np.ndarray]) -> list:
    env = dict(env)
    for t in graph.initializer:
        env[t.name] = numpy_helper.to_array(t)
    for node in graph.node:
        a = _attrs(node)
        if node.op_type == "If":
            branch = a["then_branch"] if bool(env[node.input[0]].item()) else a["else_branch"]
            outs = _run_graph(branch, env)
        elif node.op_type == "Split":
            split = env[node.input[1]] if len(node.input) > 1 and node.input[1] else None
            outs = _split(env[node.input[0]], split, a.get("axis", 0), len(node.output))
        elif node.op_type in OPS:
            args = [env[i] if i else None for i in node.input]
            outs = OPS[node.op_type](a, *args)
        else:
            raise NotImplementedError(f"onnx_numpy: unsupported op {node.op_type} ({node.name})")
        if not isinstance(outs, (list, tuple)):
            outs = [outs]
        for name, v in zip(node.output, outs):
            v = np.asarray(v)
            if v.dtype == np.float64:   # python-scalar arithmetic must not widen the graph
                v = v.astype(np.float32)
            env[name] = v
    return [env[o.name] for o in graph.output]


def run(model: onnx.ModelProto, feeds: Dict[str, np.ndarray]) -> list:
    return _run_graph(model.graph, feeds)
