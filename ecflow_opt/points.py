"""From a flow's points to link-attached 3D points: filtering, lifting, and assignment to links.

Filtering (paper 3.3.1) keeps a point when
  1. it is visible at frame 0 and in at least ``min_consistent_pairs`` pairs of consecutive frames,
  2. it moves: max_t ‖uv_t − uv_0‖ ≥ ``min_motion_px`` (static points carry no information on motion),
  3. its frame-0 depth (or given 3D point) is valid: finite and inside ``depth_range``.

Assignment. ``"image_box"`` is the paper's rule: each link's bounding box is projected at q0 to a 2D box,
and a point belongs to a link if it lies in exactly one 2D box. ``"box_3d"`` (default) uses the lifted
3D point instead: a point belongs to a link if it lies inside exactly one of the links' 3D boxes
(inflated by ``margin_m`` for depth noise). In both rules boxes of links rigidly attached to the same
joint (a hand and its fixed fingers) are not in conflict: such a point is given to the smallest of them,
since all of them move alike. A point inside boxes of links on different joints is ambiguous: the paper's
rule drops it; ``box_3d`` gives it to the link whose surface samples lie nearest, when that distance is
less than half the runner-up's, and drops it otherwise. A point inside no box (background picked up by
a segmentation error) is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .errors import InvalidInputError
from .flow import VISIBILITY_THRESHOLD, Flow
from .kinematics import frame_poses, link_poses
from .robot import Robot

NO_LINK = -1
ASSIGNMENT_RULES = ("box_3d", "image_box")
BOX_MARGIN_M = 0.01  # ``box_3d``: link boxes are inflated by this much, for depth noise
NEAREST_SURFACE_RATIO = 0.5  # ``box_3d``: an ambiguous point's nearest link must be this much nearer than the next


@dataclass(frozen=True)
class PointFilter:
    """Thresholds of the point filter; ``PointFilter.off()`` keeps every point with a valid 3D position.

    ``visibility_threshold`` is what "visible" means everywhere in the solver (filtering, the pre-checks,
    residuals, ``eef``'s PnP)."""

    visibility_threshold: float = VISIBILITY_THRESHOLD
    min_consistent_pairs: int = 1
    min_motion_px: float = 1.0
    depth_range: tuple[float, float] = (0.05, 20.0)
    enabled: bool = True

    def __post_init__(self) -> None:
        if not 0.0 <= self.visibility_threshold <= 1.0:
            raise InvalidInputError("visibility_threshold must be in [0, 1]")
        if self.min_consistent_pairs < 0 or self.min_motion_px < 0:
            raise InvalidInputError("min_consistent_pairs and min_motion_px must be >= 0")
        if not 0 < self.depth_range[0] < self.depth_range[1]:
            raise InvalidInputError("depth_range must be (near, far) with 0 < near < far")

    @classmethod
    def off(cls) -> PointFilter:
        return cls(enabled=False)


def lift_points(flow: Flow, camera: Camera, depth: np.ndarray | None, points_3d: np.ndarray | None) -> np.ndarray:
    """World coordinates (N, 3) of the frame-0 points: given 3D points, else depth lookup and unprojection.

    Points without a valid depth (outside the image, NaN, <= 0) get NaN.
    """
    if points_3d is not None:
        return np.asarray(points_3d, dtype=float)
    if depth is None:
        raise InvalidInputError("lifting needs depth (frame-0 depth image) or points_3d (world coordinates)")
    z = camera.sample_depth(depth, flow.uv[:, 0])
    X = np.full((flow.n_points, 3), np.nan)
    good = np.isfinite(z) & (z > 0)
    if np.any(good):
        X[good] = camera.unproject(flow.uv[good, 0], z[good])
    return X


def filter_points(flow: Flow, camera: Camera, X_world: np.ndarray, params: PointFilter,
                  visible: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Boolean mask of kept points and the number removed by each criterion; ``visible`` (N, T+1) replaces
    the flow's visibilities (e.g. zero outside the image)."""
    finite = np.isfinite(X_world[:, 0]) & np.isfinite(X_world[:, 1]) & np.isfinite(X_world[:, 2])
    if not params.enabled:
        return finite, {"invalid_depth": int((~finite).sum())}
    vis = (flow.visible if visible is None else visible) >= params.visibility_threshold
    pairs = np.sum(vis[:, 1:] & vis[:, :-1], axis=1)
    visible_ok = vis[:, 0] & (pairs >= params.min_consistent_pairs)
    du, dv = flow.uv[..., 0] - flow.uv[:, :1, 0], flow.uv[..., 1] - flow.uv[:, :1, 1]
    moving = np.max(du * du + dv * dv, axis=1) >= params.min_motion_px**2
    z = (X_world - camera.T_world_camera[:3, 3]) @ camera.T_world_camera[:3, 2]  # camera-frame depth; NaN stays NaN
    with np.errstate(invalid="ignore"):
        depth_ok = finite & (z >= params.depth_range[0]) & (z <= params.depth_range[1])
    kept = visible_ok & moving & depth_ok
    removed = {
        "not_visible": int((~visible_ok).sum()),
        "static": int((visible_ok & ~moving).sum()),
        "invalid_depth": int((visible_ok & moving & ~depth_ok).sum()),
    }
    return kept, removed


def image_boxes(robot: Robot, camera: Camera, q0: np.ndarray) -> np.ndarray:
    """2D boxes [u_min, v_min, u_max, v_max] (L, 4) of every link's 3D box projected at ``q0``."""
    poses = frame_poses(robot, q0)
    out = np.full((len(robot.links), 4), np.nan)
    for j, (link, T) in enumerate(zip(robot.links, poses, strict=True)):
        uv, z = camera.project(link.corners() @ T[:3, :3].T + T[:3, 3])
        if np.all(z > 0):
            out[j] = [*uv.min(axis=0), *uv.max(axis=0)]
    return out


def assign_points(
    robot: Robot,
    camera: Camera,
    q0: np.ndarray,
    uv0: np.ndarray,
    X_world: np.ndarray,
    rule: str = "box_3d",
    margin_m: float = BOX_MARGIN_M,
    gripper: np.ndarray | None = None,
) -> np.ndarray:
    """Link index (into ``robot.links``) of each point, or ``NO_LINK`` (see the module docstring); the
    fingers at the reference opening, or at ``gripper``'s when given (``box_3d`` only)."""
    lower, upper = robot.link_boxes
    if rule == "image_box":
        boxes = image_boxes(robot, camera, q0)
        with np.errstate(invalid="ignore"):
            inside = (
                (uv0[:, None, 0] >= boxes[None, :, 0]) & (uv0[:, None, 0] <= boxes[None, :, 2])
                & (uv0[:, None, 1] >= boxes[None, :, 1]) & (uv0[:, None, 1] <= boxes[None, :, 3])
            )
    elif rule == "box_3d":
        poses = frame_poses(robot, q0) if gripper is None else link_poses(robot, q0, gripper)
        p = in_link_frames(poses, X_world)
        with np.errstate(invalid="ignore"):  # a NaN point is inside nothing
            near = np.abs(p - (upper + lower) / 2) <= (upper - lower) / 2 + margin_m  # (N, L, 3)
        inside = near[..., 0] & near[..., 1] & near[..., 2]  # (N, L); faster than all() over an axis of 3
    else:
        raise InvalidInputError(f"assignment rule must be one of {ASSIGNMENT_RULES}, got {rule!r}")
    joint_of = robot.link_joints
    volume = np.prod(upper - lower, axis=1)
    # unique up to links rigidly attached to one joint: give the point to the smallest such box
    smallest = np.argmin(np.where(inside, volume[None, :], np.inf), axis=1)
    last_joint = np.where(inside, joint_of[None, :], -1).max(axis=1)
    first_joint = np.where(inside, joint_of[None, :], robot.model.njoints).min(axis=1)
    in_a_box = last_joint >= 0
    unique = in_a_box & (first_joint == last_joint)
    link_of = np.where(unique, smallest, NO_LINK)
    ambiguous = in_a_box & ~unique
    if rule == "box_3d" and np.any(ambiguous):
        # distance of each ambiguous point to the nearest surface sample of each candidate link
        idx = np.flatnonzero(ambiguous)
        dist = np.full((len(idx), len(robot.links)), np.inf)
        row, link = np.nonzero(inside[idx])
        tree, offsets = robot.surface_tree
        dist[row, link] = tree.query(p[idx[row], link] + offsets[link])[0]  # p: in each link's frame
        order = np.sort(dist, axis=1)
        clear = order[:, 0] < NEAREST_SURFACE_RATIO * order[:, 1]
        link_of[idx[clear]] = np.argmin(dist[clear], axis=1)
    return link_of


def in_link_frames(poses: np.ndarray, X_world: np.ndarray) -> np.ndarray:
    """Coordinates (N, L, 3) of world points in each of L frames of world poses (L, 4, 4): p = Rᵀ (X − t),
    as one product X [R_1 … R_L] less the offsets tᵀ R."""
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    L = len(poses)
    return (X_world @ R.transpose(1, 0, 2).reshape(3, 3 * L)).reshape(-1, L, 3) - np.einsum("li,lij->lj", t, R)


def link_coordinates(robot: Robot, q0: np.ndarray, X_world: np.ndarray, link_of: np.ndarray,
                     gripper: np.ndarray | None = None) -> np.ndarray:
    """Coordinates (N, 3) of world points in the frame of their link at ``q0`` (NaN for ``NO_LINK``); the fingers
    at the reference opening, or at ``gripper``'s when given."""
    poses = frame_poses(robot, q0) if gripper is None else link_poses(robot, q0, gripper)
    out = np.full_like(X_world, np.nan)
    on = link_of != NO_LINK
    pose = poses[link_of[on]]
    out[on] = np.einsum("ni,nij->nj", X_world[on] - pose[:, :3, 3], pose[:, :3, :3])
    return out


def link_points_to_world(link_poses: np.ndarray, link_of: np.ndarray, p_link: np.ndarray) -> np.ndarray:
    """World coordinates of link-frame points, X_i = R_j(i) p_i + t_j(i).

    ``link_poses`` is (L, 4, 4), or (T, L, 4, 4) for T configurations; the result is (N, 3) or (T, N, 3).
    """
    T = link_poses[..., link_of, :, :]
    return np.einsum("...nij,nj->...ni", T[..., :3, :3], p_link) + T[..., :3, 3]


def project_link_points(
    robot: Robot, camera: Camera, q: np.ndarray, link_of: np.ndarray, p_link: np.ndarray
) -> np.ndarray:
    """Pixels of link-attached points: (N, 2) at a configuration ``q`` (n,), (T, N, 2) for a batch (T, n)."""
    return camera.project(link_points_to_world(frame_poses(robot, q), link_of, p_link))[0]
