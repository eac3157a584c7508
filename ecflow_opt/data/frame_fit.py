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
    link_of, p_link, uv = np.asarray(link_of)[on], np.asarray(p_link)[on], np.asarray(uv, dtype=float)[on]
    start, n = np.asarray(q, dtype=float), robot.n_dof
    q, hand = start.copy(), np.full(4, robot.eef_link)
    damping = DAMPING_PX2_PER_RAD2 * np.eye(n)
    for _ in range(STEPS):
        X = link_points_to_world(frame_poses(robot, q), link_of, p_link)
        r = camera.project(X)[0] - uv
        J = (camera.project_jacobian(X) @ point_jacobians(robot, q, link_of, p_link)).reshape(-1, n)
        w = np.repeat(1.0 / (1.0 + np.sum(r**2, axis=1) / FEATURE_ROBUST_PX**2), 2)
        Jh = point_jacobians(robot, q, hand, _AXES)
        J_all = np.vstack([J, (Jh[1:] - Jh[0]).reshape(9, n)])
        r_all = np.concatenate([r.ravel(), hand_axes(robot, q) - hand_reference])
        w_all = np.concatenate([w, np.full(9, prior)])
        q = np.clip(q + damped_step(J_all, r_all, w_all, damping, q - start), robot.lower, robot.upper)
    return q
