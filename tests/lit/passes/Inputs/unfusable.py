"""Writes a small ONNX model that etac cannot fuse, on purpose, for the
--remarks lit test: an attention whose scale is a graph input (not a
constant), a softmax over a non-last axis, and an RMSNorm whose mean is over
the sequence axis instead of the features. Usage: unfusable.py OUT.onnx"""
import sys

import torch
from torch import nn


class Unfusable(nn.Module):
    def __init__(self):
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.wq = nn.Parameter(torch.randn(8, 8, generator=g) * 0.3)
        self.wk = nn.Parameter(torch.randn(8, 8, generator=g) * 0.3)
        self.wv = nn.Parameter(torch.randn(8, 8, generator=g) * 0.3)
        self.g = nn.Parameter(torch.ones(8))

    def forward(self, x, scale):
        b, n, d = x.shape
        q = (x @ self.wq).reshape(b, n, 2, 4).transpose(1, 2)
        k = (x @ self.wk).reshape(b, n, 2, 4).transpose(1, 2)
        v = (x @ self.wv).reshape(b, n, 2, 4).transpose(1, 2)
        att = torch.softmax((q @ k.transpose(-1, -2)) * scale, dim=-1)  # scale: an input
        y = (att @ v).transpose(1, 2).reshape(b, n, d)
        side = torch.softmax(y, dim=1)  # over the sequence, not the last axis
        # RMSNorm with the mean over the sequence axis (dim 1), not the features
        norm = side * torch.rsqrt(side.pow(2).mean(1, keepdim=True) + 1e-6) * self.g
        return norm


if __name__ == "__main__":
    torch.onnx.export(Unfusable(), (torch.randn(1, 5, 8), torch.tensor(0.5)), sys.argv[1],
                      input_names=["x", "scale"], output_names=["y"], opset_version=14)
