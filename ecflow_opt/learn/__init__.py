"""The flow model (needs the ``learn`` extra): a diffusion transformer over point tracks with a goal-image
branch, its training, and :class:`FlowPredictor` for inference."""

from __future__ import annotations

from .config import Config, ModelConfig, TrainConfig, load_config
from .predictor import FlowPredictor
from .train import train

__all__ = ["Config", "ModelConfig", "TrainConfig", "load_config", "FlowPredictor", "train"]
