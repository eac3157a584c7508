"""One frame's arm configuration from its tracked features, with a prior on the hand's world orientation.

A window fit explains a stretch of tracks at once; the hand's roll is seen by few features, and by none while
the hand hides behind the arm, so the fit may turn it freely along a valley of equal cost (measured on
Meta-World's training videos: the fitted hand had turned by 90-130° after hiding behind the forearm, and the
features then seeded on it were lifted through that wrong configuration). Each frame is therefore refitted to
the window's feature tracks at that frame with a prior that the hand keeps frame 0's world orientation R_0 where
the image does not say otherwise, by Gauss-Newton with a Cauchy loss (iteratively reweighted least squares):

    min_q Σ_i ρ(‖π(X_i(q)) − uv_i‖²) + λ ‖R(q) − R_0‖²_F + μ ‖q − q_start‖²,

where ‖R − R_0‖²_F = 4 (1 − cos θ) ≈ 2θ² for a turn θ, and R's columns are differentiated as the offsets of
three points a unit away from the hand's origin along its axes.
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..kinematics import frame_poses, point_jacobians
from ..points import link_points_to_world
from ..robot import Robot

ORIENTATION_PRIOR_PX2 = 100.0
"""λ: a turn of the hand by θ costs ≈ 2λθ² (px²), one feature 14 px off per radian. Chosen on the training
videos' track errors against the oracle (docs/perception.md)."""
FEATURE_ROBUST_PX = 2.0  # Cauchy scale of the feature residuals
DAMPING_PX2_PER_RAD2 = 1.0  # μ: keeps the normal equations well posed where few features are seen
STEPS = 6
_AXES = np.vstack([np.zeros(3), np.eye(3)])  # the hand's origin and unit offsets along its axes (link frame, m)


def hand_axes(robot: Robot, q: np.ndarray) -> np.ndarray:
    """The hand's rotation matrix columns at ``q``, stacked (9,): the offsets X_k − X_0 of :data:`_AXES`."""
    X = link_points_to_world(frame_poses(robot, q), np.full(4, robot.eef_link), _AXES)
    return (X[1:] - X[0]).ravel()


def damped_step(J: np.ndarray, r: np.ndarray, w: np.ndarray, damping: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """The step δ minimising Σ w_i (r_i + J_i δ)² + (offset + δ)ᵀ D (offset + δ): one reweighted Gauss-Newton
    step towards a configuration ``offset`` away from the damping's centre."""
    return np.linalg.solve(J.T @ (J * w[:, None]) + damping, -(J.T @ (w * r)) - damping @ offset)


def fit_frame(robot: Robot, camera: Camera, q: np.ndarray, uv: np.ndarray, visible: np.ndarray,
              link_of: np.ndarray, p_link: np.ndarray, hand_reference: np.ndarray,
              prior: float = ORIENTATION_PRIOR_PX2) -> np.ndarray:
    """The configuration near ``q`` whose projections of the visible features (link ``link_of``, link-frame
    ``p_link``) explain their pixels ``uv`` (N, 2), the hand held near the orientation ``hand_reference``
    (:func:`hand_axes` of the reference configuration) with weight ``prior`` (0: no prior)."""
    on = np.asarray(visible) > 0.5
    n_seen, n = int(on.sum()), robot.n_dof
    links = np.concatenate([np.asarray(link_of)[on], np.full(4, robot.eef_link)])  # the hand's axes last
    points = np.vstack([np.asarray(p_link)[on].reshape(-1, 3), _AXES])
    uv, start = np.asarray(uv, dtype=float)[on], np.asarray(q, dtype=float)
    q, damping = start.copy(), DAMPING_PX2_PER_RAD2 * np.eye(n)
    for _ in range(STEPS):  # one forward kinematics and one Jacobian per step for features and hand alike
        X, J = link_points_to_world(frame_poses(robot, q), links, points), point_jacobians(robot, q, links, points)
        r = camera.project(X[:n_seen])[0] - uv
        J_uv = (camera.project_jacobian(X[:n_seen]) @ J[:n_seen]).reshape(-1, n)
        w = np.repeat(1.0 / (1.0 + np.sum(r**2, axis=1) / FEATURE_ROBUST_PX**2), 2)
        J_all = np.vstack([J_uv, (J[n_seen + 1 :] - J[n_seen]).reshape(9, n)])
        r_all = np.concatenate([r.ravel(), (X[n_seen + 1 :] - X[n_seen]).ravel() - hand_reference])
        w_all = np.concatenate([w, np.full(9, prior)])
        q = np.clip(q + damped_step(J_all, r_all, w_all, damping, q - start), robot.lower, robot.upper)
    return q
