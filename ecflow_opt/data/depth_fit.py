"""The arm configuration whose rendered surface lies on what a depth sensor sees.

An image fixes where the arm appears, not how far along the camera's rays it stands: a fit to pixels alone may
slide the hand along them, and a chain of such fits drifts in depth. A depth sensor measures that distance.
Each round renders the fitted arm at q, lifts its pixels onto their links (X_i, from the render's depth), and
pairs each with the sensor's point at the same pixel, S_i = π⁻¹(u_i, D(u_i)), and the sensor surface's normal
n_i there (projective association, as in depth-camera ICP). Pairs further apart than :data:`GATE_M` along the
ray (an occluder in front, the scene behind) and pixels at a depth edge are left out. Gauss-Newton then solves

    min_q (1/M) Σ_i ρ(n_iᵀ(X_i(q) − S_i)) + μ ‖q − q_start‖²

with a Cauchy ρ (iteratively reweighted least squares); the arm's surface moves, the sensor's points stay.
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..kinematics import frame_poses, point_jacobians
from ..points import link_coordinates, link_points_to_world
from ..robot import Robot
from .frame_fit import damped_step
from .masks import kinematic_render

GATE_M = 0.03  # a rendered and a sensed depth further apart than this are not the same surface
EDGE_M = 0.02  # a pixel whose sensed depth jumps by more than this to a neighbour lies on a depth edge
STRIDE_PX = 2  # every this-many-th pixel of the render, each way
MIN_PAIRS = 50  # fewer pairs, and the configuration is left as it was
ROUNDS = 3  # render-associate-fit rounds
GAUSS_NEWTON_STEPS = 4  # per round
CAUCHY_SCALE_M = 0.005  # robust loss scale of the point-to-plane residuals (a D400-class sensor's σ at 1 m ≈ 2 mm)
DAMPING_M2_PER_RAD2 = 1e-4  # μ: a 0.1 rad step costs as much as 1 mm on every pair


def sensor_points(camera: Camera, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sensor's world points (H, W, 3), unit surface normals (H, W, 3, facing the camera) and where both are
    defined (H, W): a finite, positive depth whose four neighbours lie within :data:`EDGE_M` of it."""
    D = np.asarray(depth, dtype=float)
    h, w = D.shape
    good = np.isfinite(D) & (D > 0)
    v, u = np.mgrid[0:h, 0:w]
    P = camera.unproject(np.stack([u, v], -1).astype(float), np.where(good, D, 1.0))
    du, dv = np.zeros_like(P), np.zeros_like(P)
    du[:, 1:-1], dv[1:-1] = P[:, 2:] - P[:, :-2], P[2:] - P[:-2]
    n = np.cross(dv, du)
    length = np.linalg.norm(n, axis=-1)
    n /= np.maximum(length, 1e-12)[..., None]
    ray = P - camera.T_world_camera[:3, 3]
    n *= -np.sign(np.sum(n * ray, axis=-1))[..., None]  # towards the camera
    smooth = good.copy()
    smooth[:, [0, -1]] = smooth[[0, -1]] = False
    with np.errstate(invalid="ignore"):
        for shift in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            smooth &= np.abs(np.roll(D, shift, axis=(0, 1)) - D) < EDGE_M
    return P, n, smooth & (length > 1e-12)


def depth_pairs(robot: Robot, camera: Camera, q: np.ndarray, gripper, links: np.ndarray, points: np.ndarray,
                normals: np.ndarray, usable: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The render of ``links`` at ``q`` paired with the sensor (:func:`sensor_points`' output) pixel by pixel:
    (link_of (M,), p_link (M, 3), S (M, 3), n (M, 3)) for every :data:`STRIDE_PX`-th pixel whose rendered and
    sensed points lie within :data:`GATE_M` of each other along the ray."""
    labels, zbuf = kinematic_render(robot, camera, q, gripper, depth=True)
    grid = np.zeros(labels.shape, dtype=bool)
    grid[::STRIDE_PX, ::STRIDE_PX] = True
    v, u = np.nonzero(grid & np.isin(labels, links) & usable)
    z_model = zbuf[v, u].astype(float)
    S = points[v, u]
    z_sensor = (S - camera.T_world_camera[:3, 3]) @ camera.T_world_camera[:3, 2]
    keep = np.abs(z_model - z_sensor) < GATE_M
    u, v, z_model = u[keep], v[keep], z_model[keep]
    link_of = labels[v, u].astype(int)
    X = camera.unproject(np.stack([u, v], 1).astype(float), z_model)
    return link_of, link_coordinates(robot, q, X, link_of), S[keep], normals[v, u]


def align_to_depth(robot: Robot, camera: Camera, q: np.ndarray, gripper, depth: np.ndarray, links: np.ndarray,
                   rounds: int = ROUNDS) -> np.ndarray:
    """The configuration near ``q`` whose rendered surface of ``links`` lies on the sensor's ``depth`` image
    (H, W, metres along the optical axis; NaN or 0 where it saw nothing); ``q`` itself where too few pixels
    pair (see the module docstring)."""
    q = np.asarray(q, dtype=float)
    points, normals, usable = sensor_points(camera, depth)
    for _ in range(rounds):
        link_of, p_link, S, n = depth_pairs(robot, camera, q, gripper, links, points, normals, usable)
        if len(link_of) < MIN_PAIRS:
            break
        q = _gauss_newton(robot, q, link_of, p_link, S, n)
    return q


def _gauss_newton(robot: Robot, q: np.ndarray, link_of, p_link, S, n) -> np.ndarray:
    """min_q (1/M) Σ ρ(n_iᵀ(X_i(q) − S_i)) + μ‖q − q_start‖², Cauchy ρ by iteratively reweighted least squares."""
    start, m = q.copy(), len(link_of)
    damping = DAMPING_M2_PER_RAD2 * m * np.eye(robot.n_dof)  # μ per pair: the data term is a mean
    for _ in range(GAUSS_NEWTON_STEPS):
        X = link_points_to_world(frame_poses(robot, q), link_of, p_link)
        r = np.einsum("ij,ij->i", X - S, n)
        J = np.einsum("ij,ijk->ik", n, point_jacobians(robot, q, link_of, p_link))
        w = 1.0 / (1.0 + (r / CAUCHY_SCALE_M) ** 2)
        q = np.clip(q + damped_step(J, r, w, damping, q - start), robot.lower, robot.upper)
    return q
