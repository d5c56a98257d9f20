"""Zoo of independently written ETA-VLA variants (see models/README.md, "Variants").

Each module NAME.py defines INFO (common.VariantInfo), view_ids(text_len) and
build(seed) -> nn.Module with forward(images, text_ids) -> trajectory and
forward_ilsa(images, text_ids, specs) -> (trajectory, {layer: kept indices}).
"""

import importlib

NAMES = ("hf_llama", "gptj", "qwen2", "neox")


def load(name: str):
    """The variant module; KeyError for an unknown name."""
    if name not in NAMES:
        raise KeyError(name)
    return importlib.import_module(f"{__name__}.{name}")
