"""Baselines with the predictor's interface: replay the nearest training demo's flow, or predict no motion.

``NearestDemoFlow(dataset).predict(rgb, instruction, query_points, camera)`` picks, among the training episodes with
the same instruction seen from the same camera (the demos whose calibrated camera centre is nearest the given
camera's, within 1 cm), the one whose first image (model copy) is nearest to ``rgb`` in mean squared pixel
difference, and gives each query point the tracks of the demo point that started nearest to it, shifted to
start at the query: uv_i(k) = q_i + (uv_j(k) − uv_j(0)) over T+1 frames uniformly spaced through the demo.
It is the honest yardstick for a learned model on few demos: it needs no training and already adapts to
where the objects are through the choice of demo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..errors import InvalidInputError
from ..flow import Flow
from .text import check_instruction

SAME_CAMERA_M = 0.01  # demos whose camera centre lies this close to the nearest demo camera's count as the same camera


def same_camera(demos: list, camera: Camera | None) -> list:
    """The demos seen from the camera nearest ``camera`` (all of them when a camera is missing)."""
    if camera is None or any(d.camera is None for d in demos):
        return demos
    dist = [float(np.linalg.norm(d.camera.T_world_camera[:3, 3] - camera.T_world_camera[:3, 3])) for d in demos]
    return [d for d, r in zip(demos, dist, strict=True) if r <= min(dist) + SAME_CAMERA_M]


@dataclass
class _Demo:
    """What the yardstick keeps of a training episode: its first image (model copy) and its tracks at the T+1
    frames it replays (not the whole episode: a 50 fps robosuite demo's model copies alone are 14 MB)."""

    name: str
    instruction: str
    camera: Camera | None
    first_small: np.ndarray
    size: tuple[int, int]
    tracks: np.ndarray

    @classmethod
    def of(cls, episode, horizon: int) -> _Demo:
        """From a lazily read episode (``FlowDataset[name]``): only the first model copy and the tracks are read."""
        frames = np.round(np.linspace(0, episode.n_frames - 1, horizon + 1)).astype(int)
        return cls(episode.name, episode.instruction, episode.camera, np.array(episode.frames_small[0]),
                   tuple(episode.size), np.asarray(episode.tracks[:])[:, frames].astype(float))


class NearestDemoFlow:
    """Replay the flow of the most similar training demo of the same instruction.

    Args:
        dataset: a :class:`~ecflow_opt.data.FlowDataset` (or its path).
        horizon: T.
        episodes: the names of the training episodes to choose from (default all).
    """

    def __init__(self, dataset, horizon: int = 8, episodes: list[str] | None = None):
        from ..data.store import FlowDataset, open_dataset

        ds = dataset if isinstance(dataset, FlowDataset) else open_dataset(dataset)
        self.horizon = int(horizon)
        self.demos = [_Demo.of(ds[n], self.horizon) for n in (episodes or ds.names)]
        if not self.demos:
            raise InvalidInputError(f"{ds.path}: no demos to copy from")
        self.last_demo: str | None = None

    def predict(self, rgb: np.ndarray, instruction: str, query_points: np.ndarray, camera: Camera | None = None,
                q0: np.ndarray | None = None, depth: np.ndarray | None = None, **_) -> Flow:
        import cv2

        text = check_instruction(instruction)
        same = [d for d in self.demos if d.instruction == text]
        if not same:
            raise InvalidInputError(f"no training demo has the instruction {text!r}")
        same = same_camera(same, camera)
        h, w = same[0].first_small.shape[:2]
        small = cv2.resize(np.asarray(rgb), (w, h), interpolation=cv2.INTER_AREA).astype(float)
        demo = min(same, key=lambda d: float(np.mean((d.first_small.astype(float) - small) ** 2)))
        self.last_demo = demo.name
        W, H = np.asarray(rgb).shape[1], np.asarray(rgb).shape[0]
        q = np.asarray(query_points, dtype=float)
        scale = np.array([W, H], dtype=float) / np.array(demo.size, dtype=float)  # demo pixels to rgb pixels
        tracks = demo.tracks  # (n, T+1, 3) at the replayed frames
        start = tracks[:, 0, :2] * scale
        nearest = np.argmin(((q[:, None] - start[None]) ** 2).sum(-1), axis=1)
        uv = q[:, None] + (tracks[nearest, :, :2] - tracks[nearest, :1, :2]) * scale
        return Flow(uv, tracks[nearest, :, 2], camera, q0, depth, instruction=text)


def zero_motion_flow(query_points: np.ndarray, horizon: int, camera: Camera | None = None,
                     q0: np.ndarray | None = None, depth: np.ndarray | None = None) -> Flow:
    """Every point stays where it is, visible (the trivial baseline)."""
    q = np.asarray(query_points, dtype=float)
    return Flow(np.repeat(q[:, None], horizon + 1, axis=1), np.ones((len(q), horizon + 1)), camera, q0, depth)
