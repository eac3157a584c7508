"""The flow model (needs the ``learn`` extra): a diffusion transformer over point tracks with a goal-image
branch, its training, and :class:`FlowPredictor` for inference.

``FlowPredictor`` and ``train`` are imported on first use: they bring torch (about 180 MB of a process), which
the baselines of this package (``nearest``) and the configs do not need."""

from __future__ import annotations

import sys
from importlib import import_module

from .config import Config, ModelConfig, TrainConfig, load_config

_LAZY = {"FlowPredictor": ".predictor", "train": ".train"}

__all__ = ["Config", "ModelConfig", "TrainConfig", "load_config", "FlowPredictor", "train"]


def __getattr__(name: str):
    """``FlowPredictor`` or ``train`` on first use; the submodule ``train``'s import binds the package's ``train``
    to the module, so every loaded name is bound again to what it names."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import_module(_LAZY[name], __name__)
    for other, module in _LAZY.items():
        loaded = sys.modules.get(__name__ + module)
        if loaded is not None:
            globals()[other] = getattr(loaded, other)
    return globals()[name]
