"""Scripted experts for robosuite tasks, executed at the joint level like every other motion.

An expert is a list of legs, each a target for the tool centre point (``gripper0_right_eef``, between the
fingertips) at the hand's current orientation with a finger opening and a hold. Each leg's joint goal comes
from inverse kinematics (:func:`ecflow_opt.ik.solve_ik`), its motion from TOPP-RA, and the
:class:`~ecflow_opt.sim.joint_control.JointController` runs it. The legs read the objects' poses: privileged
state, for experts only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ECFlowError
from ..ik import solve_ik
from ..kinematics import frame_poses
from ..timing import time_parameterize
from .joint_control import JointController

TCP_FRAME = "gripper0_right_eef"
OPEN_M, CLOSED_M = 0.08, 0.0
PLAN_SCALE = 0.3
"""Fraction of the Panda's velocity and acceleration limits the plans use: robosuite's arm has heavy armature
(5 kg·m² at joint 1), so faster plans saturate its ±80 / ±12 N·m motors."""
IK_TOLERANCE_M = 1e-3
LIFT_APPROACH_M, LIFT_HEIGHT_M, GRASP_HOLD_TICKS = 0.10, 0.20, 300


@dataclass(frozen=True)
class Leg:
    """Move the tool centre point to ``target`` (m, world) with the fingers at ``opening`` (m), then hold
    ``hold_ticks``."""

    target: np.ndarray
    opening: float
    hold_ticks: int = 0


def lift_legs(scene) -> list[Leg]:
    """Lift: above the cube, down to it, close, lift it."""
    cube = scene.data.body("cube_main").xpos.copy()
    up = np.array([0.0, 0.0, 1.0])
    return [Leg(cube + LIFT_APPROACH_M * up, OPEN_M), Leg(cube, OPEN_M),
            Leg(cube, CLOSED_M, GRASP_HOLD_TICKS), Leg(cube + LIFT_HEIGHT_M * up, CLOSED_M)]


EXPERTS = {"Lift": lift_legs}


def run_legs(controller: JointController, legs: list[Leg], scale: float = PLAN_SCALE) -> bool:
    """Execute the legs; False when a command was refused."""
    robot = controller.robot
    for leg in legs:
        q = controller.q_c
        T = frame_poses(robot, q, [TCP_FRAME])[0]
        T[:3, 3] = leg.target
        q_goal, err = solve_ik(robot, T, q, TCP_FRAME)
        if err > IK_TOLERANCE_M:
            raise ECFlowError(f"the expert's target {np.round(leg.target, 3)} is out of reach ({err:.4f})")
        if np.linalg.norm(q_goal - q) > 1e-6:
            if not controller.follow(time_parameterize(np.stack([q, q_goal]), robot, scale, scale), leg.opening):
                return False
        controller.hold(max(leg.hold_ticks, 1), leg.opening)
    return True
