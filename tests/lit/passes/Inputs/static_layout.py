"""For layout_vla.py's `after` model ([text][camera 0: 4][camera 1: 4]) at one
text length: a copy with etac.token_layout metadata giving the visual
segments at static offsets (text_len, text_len + 4), and inputs of that
length, so that ILSA with the traced end-relative offsets can be checked
against the same layout given statically.
usage: static_layout.py IN.onnx OUT.onnx TEXT_LEN INPUT_DIR"""
import json
import os
import sys

import numpy as np
import onnx

src, dst, text_len, inputs = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
m = onnx.load(src)
segments = [{"kind": "text", "offset": 0, "length": text_len}]
segments += [{"kind": "visual", "offset": text_len + 4 * c, "length": 4, "view": c} for c in range(2)]
m.metadata_props.add(key="etac.token_layout", value=json.dumps({"segments": segments}))
onnx.save(m, dst)
os.makedirs(inputs, exist_ok=True)
rng = np.random.default_rng(0)
np.save(os.path.join(inputs, "images.npy"), rng.standard_normal((1, 1, 2, 3, 8, 8)).astype(np.float32))
np.save(os.path.join(inputs, "text_ids.npy"), rng.integers(0, 32, (1, text_len)).astype(np.int64))
