"""Inference: ``FlowPredictor.from_checkpoint(path).predict(rgb, instruction, query_points) -> Flow``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from ..camera import Camera
from ..data.training import image_tensor, normalise_uv, pixels_from_normalised
from ..errors import InvalidInputError
from ..flow import Flow
from .checkpoint import file_sha256, read_release, release_path
from .config import Config
from .model import FlowModel
from .schedule import CosineSchedule
from .text import check_instruction, make_text_encoder

COMBINE = ("mean", "each")  # what predict returns of several samples: their mean, or each of them
DEFAULT_STEPS = 5  # measured: held-out EPE 1.45 px at 5 steps, 1.48 at 10, 1.53 at 50 (benchmarks/flow_model.py)


class FlowPredictor:
    """A trained flow model ready to sample.

    Args:
        model: the network (EMA weights). config: its configuration. text_encoder: its instruction encoder.
        steps: default DDIM steps. trained: facts about the training run (from the checkpoint).
        sha256: the SHA-256 of the checkpoint file it was loaded from (None for a model built in memory).
    """

    def __init__(self, model: FlowModel, config: Config, text_encoder, steps: int = DEFAULT_STEPS,
                 trained: dict | None = None, sha256: str | None = None):
        self.model = model.eval()
        self.config = config
        self.text_encoder = text_encoder
        self.schedule = CosineSchedule(config.model.diffusion_steps)
        self.steps = int(steps)
        self.trained = trained or {}
        self.sha256 = sha256

    @classmethod
    def from_checkpoint(cls, path: str | Path, steps: int = DEFAULT_STEPS) -> FlowPredictor:
        """Load a released ``model.pt`` (written by ``ecflow train``)."""
        ckpt = read_release(path)
        config = Config.from_dict(ckpt["config"])
        encoder = make_text_encoder(ckpt["text_encoder"])
        if hasattr(encoder, "remember"):
            encoder.remember(ckpt.get("instructions", {}))
        model = FlowModel(config.model, ckpt["text_dim"])
        model.load_state_dict(ckpt["state_dict"])
        return cls(model, config, encoder, steps, ckpt.get("trained"), file_sha256(release_path(path)))

    @property
    def horizon(self) -> int:
        return self.config.model.horizon

    def predict(self, rgb: np.ndarray, instruction: str, query_points: np.ndarray, camera: Camera | None = None,
                q0: np.ndarray | None = None, depth: np.ndarray | None = None, steps: int | None = None,
                seed: int = 0, samples: int = 1, return_goal: bool = False, combine: str = "mean"):
        """Sample the EC-Flow of ``query_points`` over the model's T future frames.

        Args:
            rgb: (H, W, 3) uint8 current image; any size with the training images' aspect ratio.
            instruction: the language instruction.
            query_points: (N, 2) pixels (u, v) on the robot in ``rgb``.
            camera, q0, depth: carried into the returned :class:`Flow` for :func:`solve_horizon`.
            steps: DDIM steps (default the predictor's). seed: seeds the sampling noise.
            samples: draw this many flows in one batch (less variance, more time).
            return_goal: also return the predicted goal image, (h, w, 3) uint8.
            combine: ``"mean"`` returns the samples' mean, ``"each"`` the list of the ``samples`` flows.

        Returns:
            The :class:`Flow` (N, T+1) in pixels of ``rgb`` (frame 0 = the queries), or the list of them
            (``combine="each"``); with ``return_goal``, (that, goal image).
        """
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise InvalidInputError(f"rgb must be a uint8 image [H, W, 3], got {rgb.dtype} {list(rgb.shape)}")
        H, W = rgb.shape[:2]
        w, h = self.config.model.image_size
        if abs(W / H - w / h) > 0.01:
            raise InvalidInputError(f"the image is {W}x{H}; the model was trained on {w}x{h} images "
                                    f"(aspect {w / h:.3f})")
        text = self.text_encoder([check_instruction(instruction)])
        q = np.asarray(query_points, dtype=float)
        if q.ndim != 2 or q.shape[1] != 2 or len(q) == 0 or not np.all(np.isfinite(q)):
            raise InvalidInputError(f"query_points must be finite pixels [N >= 1, 2], got {list(q.shape)}")
        if np.any((q < -0.5) | (q > np.array([W, H]) - 0.5)):
            raise InvalidInputError(f"query_points must lie inside the {W}x{H} image")
        import cv2

        small = rgb if (W, H) == (w, h) else cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
        start = torch.from_numpy(normalise_uv(q, (W, H))).float()[None]
        gen = torch.Generator().manual_seed(int(seed))
        if int(samples) != samples or samples < 1:
            raise InvalidInputError(f"samples must be a positive integer, got {samples!r}")
        k = int(samples)
        if combine not in COMBINE:
            raise InvalidInputError(f"combine must be one of {COMBINE}, got {combine!r}")
        tracks, goal = self.model.sample(image_tensor(small)[None].expand(k, -1, -1, -1),
                                         torch.from_numpy(text).expand(k, -1), start.expand(k, -1, -1),
                                         self.schedule, steps or self.steps, gen, with_goal=return_goal)
        flows = [self._flow(tr, q, (W, H), camera, q0, depth, instruction)
                 for tr in (tracks.double().mean(dim=0, keepdim=True) if combine == "mean" else tracks.double())]
        flow = flows[0] if combine == "mean" else flows
        if not return_goal:
            return flow
        img = None if goal is None else ((goal[0].permute(1, 2, 0).numpy() + 1) * 127.5).round().astype(np.uint8)
        return flow, img

    @staticmethod
    def _flow(tracks: torch.Tensor, queries: np.ndarray, size: tuple[int, int], camera, q0, depth,
              instruction: str) -> Flow:
        """The :class:`Flow` of one sample's normalised tracks (N, T+1, 3: u, v, visibility)."""
        uv = pixels_from_normalised(tracks.numpy()[..., :2], size)
        uv[:, 0] = queries
        return Flow(uv, tracks.numpy()[..., 2], camera, q0, depth, instruction=instruction)
