"""Copies an ONNX model without its etac.token_layout metadata (so that
insert-ilsa must trace the layout from the graph). usage: strip_layout.py IN OUT"""
import sys

import onnx

m = onnx.load(sys.argv[1])
keep = [p for p in m.metadata_props if p.key != "etac.token_layout"]
del m.metadata_props[:]
m.metadata_props.extend(keep)
onnx.save(m, sys.argv[2])
