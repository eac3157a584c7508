"""``eef`` mode: end-effector points only (the links rigid with the end-effector frame).

Per frame t a robust PnP (RANSAC, then Levenberg-Marquardt on the inliers) gives the end-effector pose
T_ce(t) from the points' end-effector-frame coordinates, warm-started at the previous frame's; then
damped-least-squares IK, warm-started at q_{t−1}, gives q_t. A frame whose pose its points determine only
poorly (the 3σ position bound of the PnP estimate above ``max_pose_uncertainty_m``) is refused.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from .ik import solve_ik
from .kinematics import eef_pose, frame_poses
from .points import link_points_to_world
from .prepared import PreparedPoints
from .solution import Solution

PNP_MIN_POINTS = 4  # a PnP pose needs at least 4 points
RANSAC_ITERATIONS = 100
RANSAC_THRESHOLD_SCALES = 3.0  # RANSAC's inlier threshold, in units of the loss scale (px)
MIN_RESIDUAL_SIGMA_PX = 0.3  # the PnP covariance assumes at least this much pixel noise
POSITION_SIGMAS = 3.0  # the position bound is this many standard deviations


def solve_eef(prep: PreparedPoints) -> Solution:
    """Solve ``eef`` mode for ``prep``'s (end-effector) points."""
    robot, cam = prep.robot, prep.camera
    t0 = time.perf_counter()
    T_we0 = eef_pose(robot, prep.q0)
    idx = np.flatnonzero(prep.kept)
    X = link_points_to_world(frame_poses(robot, prep.q0), prep.link_of[idx], prep.p_link[idx])
    obj = ((X - T_we0[:3, 3]) @ T_we0[:3, :3]).astype(np.float64)  # end-effector-frame coordinates
    T_ce = np.linalg.inv(cam.T_world_camera) @ T_we0
    rvec, tvec = cv2.Rodrigues(T_ce[:3, :3])[0], T_ce[:3, 3].reshape(3, 1).copy()
    q_prev, qs, spread = prep.q0, [], []
    thr = RANSAC_THRESHOLD_SCALES * prep.options.loss_scale_px
    for t in range(1, prep.T + 1):
        seen = prep.seen[idx, t]
        if seen.sum() < PNP_MIN_POINTS:
            return prep.failed(f"end-effector points occluded at frame {t}: {int(seen.sum())} visible, "
                               f"at least {PNP_MIN_POINTS} needed", "eef")
        img = prep.flow.uv[idx[seen], t].astype(np.float64)
        ok, rvec_t, tvec_t, inliers = cv2.solvePnPRansac(
            obj[seen], img, cam.K, None, rvec.copy(), tvec.copy(), useExtrinsicGuess=True,
            iterationsCount=RANSAC_ITERATIONS, reprojectionError=thr, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok or inliers is None or len(inliers) < PNP_MIN_POINTS:
            return prep.failed(f"end-effector pose estimation (PnP) failed at frame {t}", "eef")
        inl = inliers.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(obj[seen][inl], img[inl], cam.K, None, rvec_t, tvec_t)
        spread.append(pnp_position_bound(obj[seen][inl], img[inl], cam.K, rvec, tvec))
        if spread[-1] > prep.options.max_pose_uncertainty_m:
            return prep.failed(f"untrustworthy: end-effector position at frame {t} is determined only to "
                               f"{1000 * spread[-1]:.0f} mm (3 sigma) by its {len(inl)} points, more than "
                               f"max_pose_uncertainty_m={prep.options.max_pose_uncertainty_m}", "eef")
        T_ce_t = np.eye(4)
        T_ce_t[:3, :3], T_ce_t[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        q_prev, _ = solve_ik(robot, cam.T_world_camera @ T_ce_t, q_prev)
        qs.append(q_prev)
    stats = {"iterations": prep.T, "solve_time_s": time.perf_counter() - t0, "build_time_s": 0.0,
             "pose_3sigma_m": spread}
    return prep.finish(np.array(qs), True, "solved", "eef", stats)


def pnp_position_bound(obj: np.ndarray, img: np.ndarray, K: np.ndarray, rvec, tvec) -> float:
    """3σ bound (m) of a PnP position estimate along its worst direction: σ² (JᵀJ)⁻¹ with J the reprojection
    Jacobian in (rvec, tvec) and σ the residual RMS (at least 0.3 px)."""
    proj, J = cv2.projectPoints(obj, rvec, tvec, K, None)
    sigma = max(float(np.sqrt(np.mean((proj.reshape(-1, 2) - img) ** 2))), MIN_RESIDUAL_SIGMA_PX)
    J = J[:, :6]
    try:
        cov = sigma**2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return float("inf")
    return float(POSITION_SIGMAS * np.sqrt(max(np.linalg.eigvalsh(cov[3:, 3:]).max(), 0.0)))
