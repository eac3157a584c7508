"""Embodiment-centric flow: tracks of N points on the robot over T+1 frames, with what was observed."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .errors import InvalidInputError
from .validate import as_array

VISIBILITY_THRESHOLD = 0.5  # a point counts as visible in a frame where its visibility is at least this


@dataclass(frozen=True, eq=False)
class Flow:
    """Point tracks ``uv`` [N, T+1, 2] in pixels with visibility [N, T+1] in [0, 1]; frame 0 is now.

    A flow may carry the observation it was predicted from (camera, arm state ``q0``, the frame-0
    depth image or the points' 3D world coordinates, the gripper's joints), so that
    ``solve_horizon(flow, robot=...)`` needs nothing else.

    Attributes:
        uv: pixel coordinates, (N, T+1, 2).
        visible: visibility, (N, T+1), 1 = visible (seen where >= ``VISIBILITY_THRESHOLD``). Defaults to all ones.
        camera: the calibrated camera of the images.
        q0: arm configuration at frame 0, (n,).
        depth: frame-0 depth image, (H, W), metres along the optical axis (NaN or <= 0 = invalid).
        points_3d: frame-0 world coordinates of the points, (N, 3), metres (NaN = unknown).
        instruction: the language instruction, if any.
        gripper0: gripper joint positions at frame 0, (k,), from proprioception: where the fingers stand when
            points are given to links (None: the robot's reference opening).
    """

    uv: np.ndarray
    visible: np.ndarray | None = None
    camera: Camera | None = None
    q0: np.ndarray | None = None
    depth: np.ndarray | None = None
    points_3d: np.ndarray | None = None
    instruction: str | None = None
    gripper0: np.ndarray | None = None

    def __post_init__(self) -> None:
        uv = as_array(self.uv, "flow.uv", (None, None, 2))
        n, f = uv.shape[:2]
        if n < 1 or f < 2:
            raise InvalidInputError(f"flow.uv needs at least 1 point and 2 frames, got N={n}, frames={f}")
        vis = np.ones((n, f)) if self.visible is None else as_array(self.visible, "flow.visible", (n, f))
        if np.any((vis < 0) | (vis > 1)):
            raise InvalidInputError("flow.visible must lie in [0, 1]")
        object.__setattr__(self, "uv", uv)
        object.__setattr__(self, "visible", vis)
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise InvalidInputError(f"flow.camera must be a Camera, got {type(self.camera).__name__}")
        if self.q0 is not None:
            object.__setattr__(self, "q0", as_array(self.q0, "flow.q0", (None,)))
        if self.depth is not None:
            d = as_array(self.depth, "flow.depth", (None, None), finite=False)
            if self.camera is not None and d.shape != (self.camera.height, self.camera.width):
                raise InvalidInputError(
                    f"flow.depth must be [{self.camera.height}, {self.camera.width}] like the camera, "
                    f"got {list(d.shape)}"
                )
            object.__setattr__(self, "depth", d)
        if self.points_3d is not None:
            object.__setattr__(self, "points_3d", as_array(self.points_3d, "flow.points_3d", (n, 3), finite=False))
        if self.gripper0 is not None:
            object.__setattr__(self, "gripper0", as_array(self.gripper0, "flow.gripper0", (None,)))

    @property
    def n_points(self) -> int:
        return int(self.uv.shape[0])

    @property
    def horizon(self) -> int:
        """T, the number of future frames."""
        return int(self.uv.shape[1] - 1)

    def replace(self, **changes) -> Flow:
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    def truncated(self, horizon: int) -> Flow:
        """The flow up to future frame ``horizon`` (1 <= horizon <= T)."""
        if not 1 <= int(horizon) <= self.horizon:
            raise InvalidInputError(f"horizon must lie in [1, {self.horizon}], got {horizon}")
        k = int(horizon) + 1
        return self.replace(uv=self.uv[:, :k], visible=self.visible[:, :k])

    def subset(self, index: np.ndarray) -> Flow:
        """The flow of a subset of points (boolean mask or indices)."""
        idx = np.asarray(index)
        return self.replace(
            uv=self.uv[idx],
            visible=self.visible[idx],
            points_3d=None if self.points_3d is None else self.points_3d[idx],
        )
