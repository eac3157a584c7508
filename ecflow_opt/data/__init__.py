"""Flow datasets from videos: embodiment masks, point sampling, trackers, storage, and the training view.

``video -> frame0_mask -> sample_points -> tracker.track -> Episode -> FlowDataset`` (see DESIGN.md).
"""

from __future__ import annotations

from ..errors import DatasetError
from .build import BuildConfig, EpisodeBuilder, build_dataset, episode_from_video, list_videos
from .kinematic_tracker import KinematicRefinedTracker
from .masks import MASK_SOURCES, Sam2Masker, frame0_mask, iou, kinematic_mask, mask_from_image, simulator_mask
from .sampling import SPREADS, sample_points
from .store import Episode, FlowDataset, open_dataset
from .trackers import CoTrackerTracker, LucasKanadeTracker, OracleTracker, Tracker
from .tracking import TRACKERS, make_tracker
from .video import Video, read_video, save_video

__all__ = [
    "BuildConfig", "EpisodeBuilder", "build_dataset", "episode_from_video", "list_videos",
    "MASK_SOURCES", "Sam2Masker", "frame0_mask", "iou", "kinematic_mask", "mask_from_image", "simulator_mask",
    "SPREADS", "sample_points", "DatasetError", "Episode", "FlowDataset", "open_dataset",
    "TRACKERS", "CoTrackerTracker", "KinematicRefinedTracker", "LucasKanadeTracker", "OracleTracker", "Tracker",
    "make_tracker",
    "Video", "read_video", "save_video", "FlowTrainingSet", "normalise_uv", "pixels_from_normalised",
]


def __getattr__(name: str):
    """The training view needs torch (the ``learn`` extra); it is imported on first use."""
    if name in ("FlowTrainingSet", "normalise_uv", "pixels_from_normalised"):
        from . import training

        return getattr(training, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
