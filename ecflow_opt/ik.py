"""Inverse kinematics of a frame pose by damped least squares (Levenberg-Marquardt), within joint limits.

Each iteration solves  Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e  with the world-aligned frame Jacobian J (6 x n) and the
pose error e = [p* − p ; log(R* Rᵀ)], then clips q + Δq to the joint limits. Converges quadratically
near a reachable target; the damping λ keeps steps bounded near singularities.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .kinematics import pinocchio_configuration
from .robot import Robot


def pose_error(T_target: np.ndarray, T: np.ndarray) -> np.ndarray:
    """6-vector [position error (m); rotation error (rad, world axes)] of T against T_target."""
    e_rot = pin.log3(T_target[:3, :3] @ T[:3, :3].T)
    return np.concatenate([T_target[:3, 3] - T[:3, 3], e_rot])


def solve_ik(
    robot: Robot,
    T_target: np.ndarray,
    q_init: np.ndarray,
    frame: str | None = None,
    *,
    max_iter: int = 100,
    tol: float = 1e-7,
    damping: float = 1e-3,
    rotation_weight: float = 1.0,
) -> tuple[np.ndarray, float]:
    """Joint configuration placing ``frame`` (default the end effector) at ``T_target`` (4x4, world).

    Returns:
        (q, error): the configuration (within limits) and the final weighted pose error norm
        (metres, with rotation in rad times ``rotation_weight`` metres/rad).
    """
    model = robot.model
    fid = robot.frame_id(frame or robot.eef_frame)
    data = model.createData()
    weights = np.array([1.0, 1.0, 1.0, rotation_weight, rotation_weight, rotation_weight])
    q = np.clip(np.asarray(q_init, dtype=float), robot.lower, robot.upper)
    err = np.inf
    for _ in range(max_iter):
        qp = pinocchio_configuration(robot, q)
        pin.framesForwardKinematics(model, data, qp)
        e = weights * pose_error(T_target, data.oMf[fid].homogeneous)
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        J = pin.computeFrameJacobian(model, data, qp, fid, pin.LOCAL_WORLD_ALIGNED)
        J = weights[:, None] * J
        dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
        q_new = np.clip(q + dq, robot.lower, robot.upper)
        if np.allclose(q_new, q, atol=1e-12, rtol=0):
            break  # stuck at a limit
        q = q_new
    return q, err
