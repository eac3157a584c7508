"""Choosing a tracker by name, as ``ecflow data build --tracker NAME`` does."""

from __future__ import annotations

from pathlib import Path

from ..errors import InvalidInputError
from ..robot import Robot
from .kinematic_tracker import KinematicRefinedTracker
from .trackers import CoTrackerTracker, LucasKanadeTracker, OracleTracker, Tracker

TRACKERS = ("oracle", "lk", "lk+kinematic", "cotracker")


def make_tracker(name: str, checkpoint: str | Path | None = None, robot: str | Robot | None = None,
                 **options) -> Tracker:
    """A tracker by name: ``"oracle"``, ``"lk"``, ``"lk+kinematic"`` (with ``robot``) or ``"cotracker"`` (with
    ``checkpoint``)."""
    if name == "oracle":
        return OracleTracker(**options)
    if name == "lk":
        return LucasKanadeTracker(**options)
    if name == "lk+kinematic":
        if robot is None:
            raise InvalidInputError("the lk+kinematic tracker needs the robot of the video (--robot NAME_OR_URDF)")
        return KinematicRefinedTracker(robot, **options)
    if name == "cotracker":
        if checkpoint is None:
            raise InvalidInputError("the cotracker tracker needs a local checkpoint (--checkpoint PATH)")
        return CoTrackerTracker(checkpoint, **options)
    raise InvalidInputError(f"unknown tracker {name!r}; choose one of {TRACKERS}")
