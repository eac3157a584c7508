"""Synthetic EC-Flow scenes from a robot's own geometry, with known ground truth.

Points are drawn from the links' surface samples (uniform by area on the collision / visual meshes), the
arm follows a random smooth joint trajectory, a camera looks at the arm, and the flow is the exact
projection of the body-attached points plus pixel noise, occlusions and outlier tracks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import Camera
from .errors import InvalidInputError
from .flow import Flow
from .kinematics import eef_pose, frame_poses
from .points import link_points_to_world
from .robot import Robot
from .robot_loading import load_robot


@dataclass(frozen=True, eq=False)
class SyntheticScene:
    """A synthetic flow and its ground truth.

    Attributes:
        flow: the flow, carrying camera, q0 and the true frame-0 3D points.
        q_true: joint trajectory, frames 0..T, (T+1, n).
        link_true: the link (index into robot.links) each point was sampled on, (N,).
        outlier: which tracks were replaced by outliers, (N,).
    """

    robot: Robot
    flow: Flow
    q_true: np.ndarray
    link_true: np.ndarray
    outlier: np.ndarray

    def eef_positions(self) -> np.ndarray:
        """True end-effector positions at frames 1..T, (T, 3)."""
        return np.stack([eef_pose(self.robot, q)[:3, 3] for q in self.q_true[1:]])


def look_at(eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera pose (OpenCV axes) at ``eye`` looking at ``target`` with world ``up`` pointing up in the image."""
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise InvalidInputError("look_at: viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def random_trajectory(robot: Robot, T: int, rng: np.random.Generator, amplitude: float = 0.3) -> np.ndarray:
    """A smooth joint trajectory (T+1, n): q0 well inside the limits, then a smooth-step move to a random
    offset of up to ``amplitude`` rad with a sinusoidal wobble, kept inside the limits."""
    lo, hi = robot.finite_limits()
    q0 = robot.random_configuration(rng, margin=0.2)
    s = np.linspace(0.0, 1.0, T + 1)[:, None]
    ease = s * s * (3 - 2 * s)
    delta = rng.uniform(-amplitude, amplitude, robot.n_dof)
    wobble = 0.1 * amplitude * np.sin(np.pi * s) * rng.uniform(-1, 1, robot.n_dof)
    return np.clip(q0 + ease * delta + wobble, lo, hi)


def synthetic_scene(
    robot: str | Robot = "franka",
    horizon: int = 8,
    n_points: int = 400,
    noise_px: float = 0.5,
    occluded: float = 0.0,
    outliers: float = 0.0,
    occlude_eef: bool = False,
    seed: int = 0,
    width: int = 640,
    height: int = 480,
) -> SyntheticScene:
    """Make a scene, with points on the links that move (a static base carries no information).

    ``occluded``: fraction of points hidden over a random span of future frames;
    ``outliers``: fraction of tracks replaced by wrong motion (5-40 px off); ``occlude_eef``: hide every
    point on the end-effector links in every frame."""
    robot = load_robot(robot)
    if not (0 <= occluded <= 1 and 0 <= outliers <= 1) or noise_px < 0 or n_points < 1 or horizon < 1:
        raise InvalidInputError("need 0 <= occluded, outliers <= 1, noise_px >= 0, n_points >= 1, horizon >= 1")
    rng = np.random.default_rng(seed)
    for _ in range(100):  # a configuration and camera that keep every link in view over the horizon
        q = random_trajectory(robot, horizon, rng)
        poses = [frame_poses(robot, qt) for qt in q]
        moving = np.flatnonzero(robot.link_joints > 0).tolist()
        origins = poses[0][moving, :3, 3]  # frame the moving arm, not a pedestal
        center = origins.mean(axis=0)
        radius = np.max(np.linalg.norm(origins - center, axis=1)) + 0.2
        az, el = rng.uniform(0, 2 * np.pi), rng.uniform(0.2, 0.7)
        dist = radius / np.tan(np.deg2rad(22.0))
        eye = center + dist * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        camera = Camera.from_fov(55.0, width, height, look_at(eye, center))
        area = np.array([_box_area(robot.links[j]) for j in moving])
        link_of = np.asarray(moving)[rng.choice(len(moving), size=n_points, p=area / area.sum())]
        sample = rng.integers(0, len(robot.links[0].surface_points), n_points)
        p_link = np.stack([robot.links[j].surface_points[k] for j, k in zip(link_of, sample, strict=True)])
        X = np.stack([link_points_to_world(P, link_of, p_link) for P in poses])
        uv = np.stack([camera.project(Xt)[0] for Xt in X], axis=1)  # N, T+1, 2
        if np.all(camera.in_image(uv, margin=5)):
            break
    else:
        raise InvalidInputError(f"could not frame robot {robot.name!r} in a {width}x{height} image")
    true_uv = uv.copy()
    uv = uv + rng.normal(0.0, noise_px, uv.shape)
    uv[:, 0] = true_uv[:, 0]  # query points are given exactly
    visible = np.ones(uv.shape[:2])
    n_occ = int(round(occluded * n_points))
    for i in rng.choice(n_points, n_occ, replace=False):
        start = rng.integers(1, horizon + 1)
        visible[i, start : start + rng.integers(1, horizon + 1)] = 0.0
    outlier = np.zeros(n_points, dtype=bool)
    outlier[rng.choice(n_points, int(round(outliers * n_points)), replace=False)] = True
    for i in np.flatnonzero(outlier):
        direction = rng.normal(size=2)
        direction /= np.linalg.norm(direction)
        offset = rng.uniform(5.0, 40.0) * direction
        uv[i, 1:] += np.linspace(0.2, 1.0, horizon)[:, None] * offset
    if occlude_eef:
        visible[np.isin(link_of, robot.eef_links)] = 0.0
    flow = Flow(uv=uv, visible=visible, camera=camera, q0=q[0], points_3d=X[0])
    return SyntheticScene(robot, flow, q, link_of, outlier)


def _box_area(link) -> float:
    d = link.upper - link.lower
    return float(2 * (d[0] * d[1] + d[1] * d[2] + d[0] * d[2]))
