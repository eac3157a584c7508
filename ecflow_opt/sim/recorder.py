"""Rollout media: the frames an episode showed and the flow of its first plan, saved as a video and an overlay.

``Recorder(scene)`` is an executor ``on_step`` hook: it keeps every ``every``-th RGB frame (plus the first),
and ``save(folder, name, executor)`` writes ``<name>.mp4`` (OpenCV, ``mp4v``) or ``<name>.gif``, and
``<name>_flow.png``, the first plan's flow drawn over the image it was predicted from. Both are shown right
side up (:mod:`ecflow_opt.display`): Meta-World's corner cameras hang upside down.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..display import upright_image
from ..errors import InvalidInputError
from ..plots import plot_flow

VIDEO_FORMATS = ("mp4", "gif")


def write_video(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """Write RGB frames (F, H, W, 3) uint8 as ``.mp4`` (OpenCV's FFmpeg, codec ``mp4v``) or ``.gif``."""
    path = Path(path)
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or len(frames) == 0:
        raise InvalidInputError(f"frames must be (F, H, W, 3) with F >= 1, got {frames.shape}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        import imageio.v3 as iio

        iio.imwrite(path, frames, duration=1000.0 / fps, loop=0)
        return path
    if path.suffix != ".mp4":
        raise InvalidInputError(f"videos are written as .mp4 or .gif, got {path.name!r}")
    import cv2

    h, w = frames.shape[1:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise InvalidInputError(f"OpenCV cannot write {path} (no FFmpeg backend?): save a .gif instead")
    try:
        for frame in frames:
            writer.write(np.ascontiguousarray(frame[..., ::-1]))
    finally:
        writer.release()
    return path


class Recorder:
    """Executor hook keeping every ``every``-th rendered frame; ``then`` is called after each step too."""

    def __init__(self, scene, every: int = 4, then: Callable | None = None):
        if every < 1:
            raise InvalidInputError(f"every must be >= 1, got {every}")
        self.frames: list[np.ndarray] = [scene.render_rgb()]
        self.camera = scene.camera()
        self.every, self.then = int(every), then
        self.fps = 1.0 / (scene.dt * self.every)  # real time

    def __call__(self, scene, plan, i) -> None:
        if scene.steps % self.every == 0:
            self.frames.append(scene.render_rgb())
        if self.then is not None:
            self.then(scene, plan, i)

    def save(self, folder: str | Path, name: str, executor, video_format: str = "mp4") -> dict[str, Path]:
        """Write the rollout (in real time) and the first plan's flow overlay; returns their paths
        (``"video"``, and ``"flow"`` if a plan was made)."""
        if video_format not in VIDEO_FORMATS:
            raise InvalidInputError(f"video_format must be one of {VIDEO_FORMATS}, got {video_format!r}")
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        frames = np.stack([upright_image(f, self.camera) for f in self.frames])
        paths = {"video": write_video(frames, folder / f"{name}.{video_format}", fps=self.fps)}
        flow = executor.first_flow
        if flow is not None:
            paths["flow"] = plot_flow(self.frames[0], flow, folder / f"{name}_flow.png", title=name,
                                      camera=self.camera)
        return paths
