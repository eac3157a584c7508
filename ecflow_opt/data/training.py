"""The training view of a flow dataset: a PyTorch ``Dataset`` of (first frame, instruction, tracks, goal frame).

A sample starts at frame s of an episode (``start``: s = 0, uniform over the frames that leave T more, or
either with probability ½)
and takes T+1 uniformly spaced frames from s to the episode's last frame, k_j = round(s + j (F−1−s)/T).
It holds the tracks of ``n_points`` points drawn at random among those visible at frame s (with
repetition only when fewer are visible), the model's copy of frame s as the image, and the last frame as
the goal. With ``shift`` > 0 the image, the goal and the tracks move together by a random whole number of
pixels of the model copy, up to ``shift`` each way (edge pixels repeat): an augmentation that asks the model
to find things in the image rather than remember where they were.
Coordinates are normalised as the model sees them (the library's API stays in pixels):

    ũ = 2 (u + ½) / W − 1,   ṽ = 2 (v + ½) / H − 1,

so the image's outer pixel edges map to ±1 (pixel centres at integers, see :mod:`ecflow_opt.camera`);
visibility stays in [0, 1]; images are float in [−1, 1], channels first.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidInputError, MissingDependencyError

STARTS = ("first", "random", "mixed")


def frame_indices(n_frames: int, start: int, horizon: int) -> np.ndarray:
    """T+1 frame indices from ``start`` to an episode's last frame, uniformly spaced:
    k_j = round(s + j (F−1−s)/T)."""
    return np.round(np.linspace(start, n_frames - 1, horizon + 1)).astype(int)


def longest_frame_interval_s(dataset, horizon: int = 8) -> float:
    """The longest time between two of a sample's T+1 frames over the episodes of ``dataset`` (a
    :class:`~ecflow_opt.data.store.FlowDataset`), in s: a sample from frame 0 spans the whole episode, so
    max_e max_j (k_{j+1} − k_j) / fps_e. A learned flow's frames lie no farther apart than this, and no joint of
    the demos' arm moved farther between two of them than its velocity limit times it."""
    if int(horizon) != horizon or horizon < 1:
        raise InvalidInputError(f"horizon must be a positive integer, got {horizon}")
    gaps = [np.diff(frame_indices(ep.n_frames, 0, int(horizon))).max() / ep.fps for ep in dataset]
    if not gaps:
        raise InvalidInputError("the dataset has no episodes")
    return float(max(gaps))


try:
    import torch
    from torch.utils.data import Dataset
except ImportError:  # the class below needs the learn extra; the normalisation helpers do not
    torch, Dataset = None, object


def normalise_uv(uv: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Pixels (..., 2) to [-1, 1] coordinates for an image of ``size`` = (W, H)."""
    wh = np.asarray(size, dtype=float)
    return 2.0 * (np.asarray(uv, dtype=float) + 0.5) / wh - 1.0


def pixels_from_normalised(x: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`normalise_uv`."""
    wh = np.asarray(size, dtype=float)
    return (np.asarray(x, dtype=float) + 1.0) * wh / 2.0 - 0.5


def translate(image: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``image`` (H, W, ...) with its content moved ``dx`` pixels right and ``dy`` down; edge pixels repeat."""
    h, w = image.shape[:2]
    rows = np.clip(np.arange(h) - dy, 0, h - 1)
    cols = np.clip(np.arange(w) - dx, 0, w - 1)
    return image[rows[:, None], cols[None, :]]


def image_tensor(rgb: np.ndarray):
    """(..., H, W, 3) uint8 to a float tensor (..., 3, H, W) in [-1, 1]."""
    t = torch.as_tensor(np.ascontiguousarray(rgb)).float().div(127.5).sub(1.0)
    return t.movedim(-1, -3)


class FlowTrainingSet(Dataset):
    """Samples of a flow dataset for training (see the module docstring); the model copies of the frames and
    the tracks are held in memory.

    Args:
        dataset: a :class:`~ecflow_opt.data.FlowDataset` or its path.
        horizon: T, future frames per sample.
        n_points: points per sample.
        start: ``"first"`` (every sample starts at frame 0), ``"random"`` or ``"mixed"``.
        samples_per_episode: the epoch length is this times the number of episodes.
        episodes: names of the episodes to use (default all), e.g. a training split.
        seed: with :meth:`set_epoch`, makes every sample reproducible.
        shift: largest random translation, in pixels of the model copy (0: none).

    Each item is a dict: ``image`` (3, h, w) and ``goal`` (3, h, w) float in [-1, 1]; ``tracks``
    (n_points, T+1, 3) float (ũ, ṽ, visibility); ``instruction`` str; ``frames`` (T+1,) int frame indices;
    ``episode`` str.
    """

    def __init__(self, dataset, horizon: int = 8, n_points: int = 128, start: str = "first",
                 samples_per_episode: int = 1, episodes: list[str] | None = None, seed: int = 0,
                 shift: int = 0):
        if torch is None:
            raise MissingDependencyError("torch", "learn")
        from .store import FlowDataset, open_dataset

        ds = dataset if isinstance(dataset, FlowDataset) else open_dataset(Path(dataset))
        if start not in STARTS:
            raise InvalidInputError(f"start must be one of {STARTS}, got {start!r}")
        if int(horizon) != horizon or horizon < 1 or int(n_points) != n_points or n_points < 1:
            raise InvalidInputError("horizon and n_points must be positive integers")
        if int(shift) != shift or shift < 0:
            raise InvalidInputError(f"shift must be a non-negative integer (pixels), got {shift!r}")
        names = ds.names if episodes is None else list(episodes)
        unknown = [n for n in names if n not in ds]
        if unknown or not names:
            raise InvalidInputError(f"episodes not in {ds.path}: {unknown}" if unknown else "no episodes to train on")
        self.horizon, self.n_points, self.start = int(horizon), int(n_points), start
        self.samples_per_episode, self.seed, self.epoch = int(samples_per_episode), int(seed), 0
        self.shift = int(shift)
        self.episodes = [ds.load(n, frames=False) for n in names]  # the model copy and tracks only
        short = [ep.name for ep in self.episodes if ep.n_frames < self.horizon + 1]
        if short:
            raise InvalidInputError(f"episodes shorter than horizon + 1 = {self.horizon + 1} frames: {short}")
        self.size = self.episodes[0].size
        if any(ep.size != self.size for ep in self.episodes):
            raise InvalidInputError("all episodes must share one image size")

    def set_epoch(self, epoch: int) -> None:
        """Draw a new set of samples (points, starts) for ``epoch``."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.episodes) * self.samples_per_episode

    def frame_indices(self, n_frames: int, start: int) -> np.ndarray:
        """T+1 frame indices from ``start`` to the last frame, uniformly spaced (:func:`frame_indices`)."""
        return frame_indices(n_frames, start, self.horizon)

    def __getitem__(self, i: int) -> dict:
        if not 0 <= i < len(self):
            raise IndexError(i)
        ep = self.episodes[i % len(self.episodes)]
        rng = np.random.default_rng([self.seed, self.epoch, i])
        F = ep.n_frames
        first = self.start == "first" or (self.start == "mixed" and rng.random() < 0.5)
        s = 0 if first else int(rng.integers(0, F - self.horizon))
        frames = self.frame_indices(F, s)
        visible = np.flatnonzero(ep.tracks[:, s, 2] > 0.5)
        pool = visible if len(visible) else np.arange(len(ep.tracks))
        pick = rng.choice(pool, self.n_points, replace=len(pool) < self.n_points)
        tr = ep.tracks[pick][:, frames].astype(np.float64)
        tr[..., :2] = normalise_uv(tr[..., :2], self.size)
        image, goal = ep.frames_small[s], ep.frames_small[-1]
        if self.shift:
            dx, dy = (int(d) for d in rng.integers(-self.shift, self.shift + 1, 2))
            image, goal = translate(image, dx, dy), translate(goal, dx, dy)
            h, w = image.shape[:2]
            tr[..., 0] += 2.0 * dx / w
            tr[..., 1] += 2.0 * dy / h
        return {"image": image_tensor(image), "goal": image_tensor(goal),
                "tracks": torch.from_numpy(tr.astype(np.float32)), "instruction": ep.instruction,
                "frames": torch.from_numpy(frames), "episode": ep.name}
