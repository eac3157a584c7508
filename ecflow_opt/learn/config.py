"""Model and training configuration, read from YAML (``models/<name>.yaml``: ``model:`` and ``train:``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import yaml

from ..errors import InvalidInputError

TEXT_ENCODERS = ("minilm", "hash")
STARTS = ("first", "random", "mixed")


@dataclass(frozen=True)
class ModelConfig:
    """The flow model's shape.

    Attributes:
        horizon: T, future frames predicted.
        image_size: (w, h) of the conditioning image (the dataset's model copy).
        width, depth, heads, mlp_ratio: the flow transformer (tokens are points).
        goal_branch: co-train the goal-image branch (switch off for the ablation).
        goal_size: (w, h) of the predicted goal image; goal_patch: its patch side (px).
        goal_width, goal_depth: the goal-image transformer.
        text_encoder: ``"minilm"`` (the offline sentence encoder of the ``learn`` extra) or ``"hash"``
            (character-trigram hashing, no weights: for tests and machines without the extra).
        diffusion_steps: discrete steps of the cosine schedule.
        image_weights: optional path of local weights (a ``state_dict``) for the image encoder, loaded before
            training instead of training it from scratch.
    """

    horizon: int = 8
    image_size: tuple[int, int] = (128, 96)
    width: int = 128
    depth: int = 4
    heads: int = 4
    mlp_ratio: float = 4.0
    goal_branch: bool = True
    goal_size: tuple[int, int] = (64, 48)
    goal_patch: int = 8
    goal_width: int = 128
    goal_depth: int = 2
    text_encoder: str = "minilm"
    diffusion_steps: int = 1000
    image_weights: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "image_size", tuple(int(x) for x in self.image_size))
        object.__setattr__(self, "goal_size", tuple(int(x) for x in self.goal_size))
        for name in ("horizon", "width", "depth", "heads", "goal_patch", "goal_width", "goal_depth",
                     "diffusion_steps"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise InvalidInputError(f"model.{name} must be a positive integer, got {getattr(self, name)!r}")
        if self.width % self.heads or self.goal_width % self.heads:
            raise InvalidInputError("model.width and model.goal_width must be multiples of model.heads")
        if any(s % self.goal_patch for s in self.goal_size):
            raise InvalidInputError(f"model.goal_size {self.goal_size} must be multiples of goal_patch "
                                    f"{self.goal_patch}")
        if self.text_encoder not in TEXT_ENCODERS:
            raise InvalidInputError(f"model.text_encoder must be one of {TEXT_ENCODERS}, got {self.text_encoder!r}")


@dataclass(frozen=True)
class TrainConfig:
    """How the model is trained (AdamW, linear warm-up, EMA of the weights).

    Attributes:
        steps: optimiser steps. batch_size: samples per step. n_points: points per sample.
        lr, goal_lr: learning rates of the flow branch (with the shared encoders) and the goal-image branch.
        weight_decay, warmup: AdamW decay and linear warm-up steps. grad_clip: max gradient norm.
        ema_decay: decay of the exponential moving average of the weights (what is released).
        goal_loss_weight: λ in L = L_flow + λ L_image.
        start: where samples start: ``"first"`` frame, ``"random"``, or ``"mixed"`` (half each).
        samples_per_episode: epoch length in samples per episode.
        shift_px: random translation augmentation: image, goal and tracks move together by up to this many
            pixels of the model image each way (0: none; see :class:`~ecflow_opt.data.FlowTrainingSet`).
        seed: seeds everything. threads: torch CPU threads.
        log_every, checkpoint_every: steps between loss-log lines and between checkpoints.
    """

    steps: int = 6000
    batch_size: int = 16
    n_points: int = 128
    lr: float = 3e-4
    goal_lr: float = 3e-4
    weight_decay: float = 0.01
    warmup: int = 200
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    goal_loss_weight: float = 0.4
    start: str = "mixed"
    samples_per_episode: int = 8
    shift_px: int = 0
    seed: int = 0
    threads: int = 2
    log_every: int = 25
    checkpoint_every: int = 250

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "n_points", "samples_per_episode", "threads", "log_every",
                     "checkpoint_every"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise InvalidInputError(f"train.{name} must be a positive integer, got {getattr(self, name)!r}")
        if int(self.shift_px) != self.shift_px or self.shift_px < 0:
            raise InvalidInputError(f"train.shift_px must be a non-negative integer, got {self.shift_px!r}")
        if self.start not in STARTS:
            raise InvalidInputError(f"train.start must be one of {STARTS}, got {self.start!r}")
        if not 0.0 <= self.ema_decay < 1.0 or self.lr <= 0 or self.goal_lr <= 0:
            raise InvalidInputError("train.ema_decay must be in [0, 1) and the learning rates positive")


@dataclass(frozen=True)
class Config:
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict:
        return {"model": asdict(self.model), "train": asdict(self.train)}

    @classmethod
    def from_dict(cls, d: dict) -> Config:
        unknown = set(d) - {"model", "train"}
        if unknown:
            raise InvalidInputError(f"config: unknown sections {sorted(unknown)}; expected model and train")
        return cls(_build(ModelConfig, d.get("model") or {}, "model"),
                   _build(TrainConfig, d.get("train") or {}, "train"))


def _build(kind, values: dict, section: str):
    names = {f.name for f in fields(kind)}
    unknown = set(values) - names
    if unknown:
        raise InvalidInputError(f"config: unknown {section} keys {sorted(unknown)}; allowed {sorted(names)}")
    return kind(**values)


def load_config(path: str | Path) -> Config:
    """Read a YAML config (``model:`` and ``train:`` sections; omitted keys take their defaults)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise InvalidInputError(f"{path}: cannot read the config ({exc})") from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"{path}: a config is a mapping with model and train sections")
    return Config.from_dict(data)
