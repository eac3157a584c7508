"""Point trackers behind one interface: ``tracker.track(video, queries) -> tracks``.

``queries`` are (N, 2) pixels (u, v) in frame 0; ``tracks`` is (N, F, 3): u, v (pixels) and visibility in
[0, 1] for every frame of the video, frame 0 being the queries themselves (visible).

- :class:`OracleTracker`: the simulator's truth. Each query pixel is lifted with the frame-0 depth and
  attached to the robot body seen there, p_b = T_b(0)⁻¹ X; at frame f it is at X(f) = T_b(f) p_b, projected
  through the camera; it is visible when the depth image of frame f agrees with its own depth to within a
  tolerance (neither occluded nor out of the image).
- :class:`LucasKanadeTracker`: OpenCV's pyramidal Lucas-Kanade from frame to frame, on any video. A point is
  visible in a frame when the forward track, tracked back, returns to where it started (forward-backward
  error below a threshold) and it lies inside the image.
- :class:`~ecflow_opt.data.kinematic_tracker.KinematicRefinedTracker` (``lk+kinematic``): Lucas-Kanade refined
  through the robot's kinematics, from the camera and the frame-0 joint state.
- :class:`CoTrackerTracker`: CoTracker with a local checkpoint, when the user has it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from ..camera import Camera
from ..errors import InvalidInputError, MissingDependencyError
from ..validate import local_weights
from .video import Video


class Tracker(Protocol):
    name: str

    def track(self, video: Video, queries: np.ndarray) -> np.ndarray:
        """(N, F, 3) tracks (u, v, visibility) of the frame-0 ``queries`` (N, 2) through ``video``."""
        ...


def check_queries(video: Video, queries: np.ndarray) -> np.ndarray:
    """(N, 2) float queries inside the image, or :class:`InvalidInputError`."""
    q = np.asarray(queries, dtype=float)
    if q.ndim != 2 or q.shape[1] != 2 or len(q) == 0 or not np.all(np.isfinite(q)):
        raise InvalidInputError(f"queries must be finite pixels [N >= 1, 2], got {list(q.shape)}")
    W, H = video.size
    if np.any((q < -0.5) | (q > np.array([W, H]) - 0.5)):
        raise InvalidInputError(f"queries must lie inside the {W}x{H} image")
    return q


def follow_attached_points(camera: Camera, X0: np.ndarray, pose0: np.ndarray, poses: np.ndarray,
                           depths: np.ndarray, depth_tolerance_m: float) -> np.ndarray:
    """Tracks of world points X0 (N, 3) rigidly attached to bodies at poses ``pose0`` (N, 4, 4), through the
    frames' body poses ``poses`` (F, N, 4, 4), visible where ``depths`` (F, H, W) agrees (see the module
    docstring). Returns (N, F, 3); frame 0 is marked visible."""
    p_body = np.einsum("nji,nj->ni", pose0[:, :3, :3], X0 - pose0[:, :3, 3])
    X = np.einsum("fnij,nj->fni", poses[:, :, :3, :3], p_body) + poses[:, :, :3, 3]
    uv, z = camera.project(X)  # (F, N, 2), (F, N)
    seen = np.zeros(z.shape, dtype=bool)
    inside = camera.in_image(uv)
    f, n = np.nonzero(inside)
    pix = np.clip(np.rint(uv[f, n]).astype(int), 0, [camera.width - 1, camera.height - 1])
    seen[f, n] = np.abs(depths[f, pix[:, 1], pix[:, 0]] - z[f, n]) < depth_tolerance_m
    seen[0] = True
    return np.concatenate([uv, seen[..., None]], axis=-1).transpose(1, 0, 2).astype(np.float32)


class OracleTracker:
    """Simulator-truth tracks (needs a video with camera, depth, body_index and body_pose)."""

    name = "oracle"

    def __init__(self, depth_tolerance_m: float = 0.01):
        self.depth_tolerance_m = float(depth_tolerance_m)

    def track(self, video: Video, queries: np.ndarray) -> np.ndarray:
        missing = [k for k in ("camera", "depth", "body_index", "body_pose") if getattr(video, k) is None]
        if missing:
            raise InvalidInputError(
                f"the oracle tracker needs simulator truth; video {video.name!r} lacks {', '.join(missing)} "
                "(record it with ecflow_opt.sim.record_demo, or use the 'lk' tracker)"
            )
        q = check_queries(video, queries)
        cam = video.camera
        u, v = np.rint(q).astype(int).T
        u, v = np.clip(u, 0, cam.width - 1), np.clip(v, 0, cam.height - 1)
        body = video.body_index[0][v, u].astype(int)
        if np.any(body < 0):
            raise InvalidInputError(f"{int((body < 0).sum())} queries are not on the robot in frame 0; the oracle "
                                    "tracks robot points only")
        X0 = cam.unproject(q, video.depth[0][v, u])
        poses = video.body_pose[:, body]  # (F, N, 4, 4)
        tracks = follow_attached_points(cam, X0, poses[0], poses, video.depth, self.depth_tolerance_m)
        tracks[:, 0, :2] = q
        return tracks


class LucasKanadeTracker:
    """OpenCV pyramidal Lucas-Kanade, frame to frame, with a forward-backward check for visibility.

    Args:
        window: side of the square search window, pixels.
        levels: pyramid levels above the full image.
        fb_threshold_px: a point is visible where its forward-backward error is below this (pixels).
    """

    name = "lk"

    def __init__(self, window: int = 15, levels: int = 3, fb_threshold_px: float = 1.0):
        if window < 3 or levels < 0 or fb_threshold_px <= 0:
            raise InvalidInputError("window must be >= 3, levels >= 0 and fb_threshold_px > 0")
        self.window, self.levels, self.fb_threshold_px = int(window), int(levels), float(fb_threshold_px)

    def track(self, video: Video, queries: np.ndarray) -> np.ndarray:
        import cv2

        q = check_queries(video, queries)
        W, H = video.size
        lk = {"winSize": (self.window, self.window), "maxLevel": self.levels,
              "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
        tracks = np.zeros((len(q), video.n_frames, 3), dtype=np.float32)
        tracks[:, 0, :2], tracks[:, 0, 2] = q, 1.0
        p = q.astype(np.float32).reshape(-1, 1, 2)
        prev = cv2.cvtColor(video.frames[0], cv2.COLOR_RGB2GRAY)
        for f in range(1, video.n_frames):
            cur = cv2.cvtColor(video.frames[f], cv2.COLOR_RGB2GRAY)
            fwd, st, _ = cv2.calcOpticalFlowPyrLK(prev, cur, p, None, **lk)
            back, st_back, _ = cv2.calcOpticalFlowPyrLK(cur, prev, fwd, None, **lk)
            ok = (st[:, 0] == 1) & (st_back[:, 0] == 1)
            fb = np.linalg.norm((back - p)[:, 0], axis=1)
            p = np.where(ok[:, None, None], fwd, p)  # hold a point where LK did not converge
            uv = p[:, 0]
            inside = (uv[:, 0] >= -0.5) & (uv[:, 0] <= W - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= H - 0.5)
            tracks[:, f, :2] = uv
            tracks[:, f, 2] = ok & (fb < self.fb_threshold_px) & inside
            prev = cur
        return tracks


class CoTrackerTracker:
    """CoTracker (offline model) from a local checkpoint; the ``cotracker`` package is not a dependency.

    Args:
        checkpoint: path of a CoTracker checkpoint (``.pth``).
        device: torch device.
    """

    name = "cotracker"
    INSTALL = "pip install 'git+https://github.com/facebookresearch/co-tracker' and download a checkpoint"

    def __init__(self, checkpoint: str | Path, device: str = "cpu"):
        checkpoint = local_weights(checkpoint, "CoTracker")
        try:
            import torch
            from cotracker.predictor import CoTrackerPredictor
        except ImportError as exc:
            raise MissingDependencyError("cotracker", install=self.INSTALL) from exc
        self.torch, self.device = torch, device
        self.model = CoTrackerPredictor(checkpoint=str(checkpoint)).to(device).eval()

    def track(self, video: Video, queries: np.ndarray) -> np.ndarray:
        q = check_queries(video, queries)
        torch = self.torch
        frames = torch.from_numpy(video.frames).permute(0, 3, 1, 2)[None].float().to(self.device)
        query = torch.from_numpy(np.column_stack([np.zeros(len(q)), q])).float()[None].to(self.device)
        with torch.no_grad():
            uv, vis = self.model(frames, queries=query)
        uv = uv[0].permute(1, 0, 2).cpu().numpy()
        vis = vis[0].permute(1, 0).float().cpu().numpy()
        return np.concatenate([uv, vis[..., None]], axis=-1).astype(np.float32)
