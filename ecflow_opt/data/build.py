"""From videos to a flow dataset: mask frame 0, sample points in the mask, track them, store the episode.

:func:`episode_from_video` does one video; :func:`build_dataset` does many (resuming: episodes already in
the dataset are skipped). Recording Meta-World's experts into a dataset is :func:`ecflow_opt.sim.collect_metaworld`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..parallel import JOBS_PER_WORKER, map_jobs
from ..robot import Robot
from .masks import MASK_SOURCES, Sam2Masker, frame0_mask
from .sampling import SPREADS, sample_points
from .store import DEFAULT_SMALL_SIZE, Episode, FlowDataset, downsample
from .trackers import Tracker
from .tracking import TRACKERS, make_tracker
from .video import Video, read_video


@dataclass(frozen=True)
class BuildConfig:
    """How episodes are made.

    Attributes:
        tracker: ``"oracle"`` (simulated videos), ``"lk"`` (any video), ``"lk+kinematic"`` (a video with its camera
            and frame-0 joint state; needs ``robot``) or ``"cotracker"`` (local checkpoint).
        mask: ``"simulator"``, ``"kinematic"``, ``"image"`` or ``"sam2"`` (see :mod:`ecflow_opt.data.masks`).
        n_points: points tracked per episode (a model trains on random subsets of them).
        spread: ``"links"`` or ``"uniform"``; ``"links"`` falls back to uniform for masks without labels.
        seed: seeds the point sampling (per episode it is combined with the episode's name).
        small_size: (w, h) of the model's copy of the frames.
        robot: robot (name, URDF or :class:`~ecflow_opt.robot.Robot`) for kinematic masks and the ``lk+kinematic``
            tracker. mask_dir: folder of ``<name>.png`` masks.
        checkpoint: CoTracker checkpoint. sam2_checkpoint, sam2_config: SAM 2 weights and config.
        depth_sensor: for simulated videos, a sensor model (``measure(depth, rgb, seed)``, e.g.
            :class:`ecflow_opt.sim.depth_noise.DepthSensor`) whose reported depth replaces the video's true
            depth, frame t seeded with t, before the mask and the tracker see it; None keeps the video's depth.
    """

    tracker: str = "lk"
    mask: str = "simulator"
    n_points: int = 1024
    spread: str = "links"
    seed: int = 0
    small_size: tuple[int, int] = DEFAULT_SMALL_SIZE
    robot: str | Robot | None = None
    mask_dir: str | None = None
    checkpoint: str | None = None
    sam2_checkpoint: str | None = None
    sam2_config: str | None = None
    depth_sensor: object | None = None

    def __post_init__(self) -> None:
        if self.tracker not in TRACKERS:
            raise InvalidInputError(f"tracker must be one of {TRACKERS}, got {self.tracker!r}")
        if self.mask not in MASK_SOURCES:
            raise InvalidInputError(f"mask must be one of {MASK_SOURCES}, got {self.mask!r}")
        if self.spread not in SPREADS:
            raise InvalidInputError(f"spread must be one of {SPREADS}, got {self.spread!r}")
        if int(self.n_points) != self.n_points or self.n_points < 1:
            raise InvalidInputError(f"n_points must be a positive integer, got {self.n_points!r}")
        if self.mask == "sam2" and not (self.sam2_checkpoint and self.sam2_config):
            raise InvalidInputError("the sam2 mask needs sam2_checkpoint and sam2_config")


class EpisodeBuilder:
    """Turns videos into :class:`Episode` s under one :class:`BuildConfig` (models load once)."""

    def __init__(self, config: BuildConfig):
        self.config = config
        self.tracker: Tracker = make_tracker(config.tracker, config.checkpoint, robot=config.robot)
        self.sam2 = Sam2Masker(config.sam2_checkpoint, config.sam2_config) if config.mask == "sam2" else None

    def __call__(self, video: Video) -> Episode:
        cfg = self.config
        if cfg.depth_sensor is not None and video.depth is not None:
            seen = [cfg.depth_sensor.measure(d, f, seed=t) for t, (d, f) in enumerate(zip(video.depth, video.frames,
                                                                                            strict=True))]
            video = dataclasses.replace(video, depth=np.stack(seen))
        mask, labels = frame0_mask(video, cfg.mask, robot=cfg.robot, mask_dir=cfg.mask_dir, sam2=self.sam2)
        if video.depth is not None:  # points need a depth where one is known (the simulator's background is inf)
            mask = mask & np.isfinite(video.depth[0]) & (video.depth[0] > 0)
        spread = cfg.spread if labels is not None else "uniform"
        rng = np.random.default_rng([cfg.seed, *video.name.encode()])
        queries = sample_points(mask, cfg.n_points, rng, labels, spread)
        tracks = self.tracker.track(video, queries)
        return Episode(video.name, video.frames, downsample(video.frames, cfg.small_size), tracks, mask,
                       video.instruction, video.fps, video.camera,
                       None if video.q is None else video.q[0], None if video.gripper is None else video.gripper[0],
                       cfg.tracker, cfg.mask, spread, dict(video.meta))


_BUILDER: list[EpisodeBuilder] = []  # this process's last builder (its models stay loaded between jobs)


def builder_for(config: BuildConfig) -> EpisodeBuilder:
    """An :class:`EpisodeBuilder` for ``config``, reused while a process builds under the same config."""
    if not _BUILDER or _BUILDER[0].config != config:
        _BUILDER[:] = [EpisodeBuilder(config)]
    return _BUILDER[0]


def episode_from_video(video: Video, config: BuildConfig | None = None) -> Episode:
    """One :class:`Episode` from ``video`` (see :class:`BuildConfig`)."""
    return EpisodeBuilder(config or BuildConfig())(video)


def build_dataset(videos: Iterable[str | Path | Video], out: str | Path, config: BuildConfig | None = None,
                  instruction: str | None = None, fps: float | None = None, progress: bool = True,
                  command: str | None = None, workers: int = 1, executor: str = "local",
                  ray_address: str | None = None) -> FlowDataset:
    """Build (or resume) the dataset ``out`` from ``videos`` (paths or :class:`Video` s); episodes whose name is
    already in the dataset are skipped. An episode read from a path is named after the file (or folder), without
    its suffix. ``instruction`` / ``fps`` apply to videos that carry none. ``workers``, ``executor`` and
    ``ray_address``: :func:`ecflow_opt.parallel.map_jobs` (each worker writes the episodes it builds)."""
    from tqdm import tqdm

    config = config or BuildConfig()
    ds = FlowDataset.create(out, config.small_size)
    items = list(videos)
    jobs = [(item, str(out), config, instruction, fps) for item in items if _item_name(item) not in ds]
    bar = tqdm(total=len(items), initial=len(items) - len(jobs), unit="video", desc="episodes", disable=not progress)
    for _ in map_jobs(_build_one, jobs, workers, executor, ray_address, fresh_every=JOBS_PER_WORKER):
        bar.update()
    bar.close()
    ds.write_card(command)
    return ds


def _item_name(item: str | Path | Video) -> str:
    return item.name if isinstance(item, Video) else _name_of(Path(item))


def _build_one(job: tuple) -> str:
    """Worker: read one video, build its episode, add it to the dataset; returns its name."""
    item, out, config, instruction, fps = job
    name = _item_name(item)
    video = item if isinstance(item, Video) else read_video(item, fps=fps).replace(name=name)
    if instruction is not None and not video.instruction:
        video = video.replace(instruction=instruction)
    if not video.instruction:
        raise InvalidInputError(f"video {video.name!r} has no instruction; pass one (--instruction)")
    FlowDataset(out, config.small_size).add(builder_for(config)(video))
    return name


def _name_of(path: Path) -> str:
    return path.name if path.is_dir() else path.stem


def list_videos(folder: str | Path) -> list[Path]:
    """The videos in ``folder``: ``.npz`` videos, video files and sub-folders of images, sorted."""
    from .video import VIDEO_SUFFIXES

    folder = Path(folder)
    if not folder.is_dir():
        raise InvalidInputError(f"{folder}: not a folder of videos")
    found = sorted(p for p in folder.iterdir()
                   if p.suffix == ".npz" or p.suffix.lower() in VIDEO_SUFFIXES or p.is_dir())
    if not found:
        raise InvalidInputError(f"{folder}: no videos (.npz, {', '.join(VIDEO_SUFFIXES)} or image folders)")
    return found
