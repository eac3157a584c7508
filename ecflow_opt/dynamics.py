"""Inverse dynamics of a robot's arm: the joint torques that produce a given motion.

τ = M(q) q̈ + C(q, q̇) q̇ + g(q) + D q̇, by the recursive Newton-Euler algorithm (pinocchio's RNEA, whose M
includes the joints' armature) plus viscous joint damping D. The model is the full one, the gripper's joints at
their measured opening, so the fingers' mass sits where it is; the gripper's own joints are not driven here.
Dry friction and contact forces are not modelled: feedback absorbs them.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from .kinematics import full_configuration
from .robot import Robot
from .validate import as_array


@functools.cache
def _model_of(robot: Robot) -> tuple:
    """The model, its data and the arm joints' velocity indices: built once per robot (a control loop calls
    :func:`inverse_dynamics` every tick)."""
    model = robot.full_model if robot.full_model is not None else robot.model
    idx = np.array([model.joints[model.getJointId(name)].idx_v for name in robot.joint_names])
    return model, model.createData(), idx


def inverse_dynamics(robot: Robot, q: object, v: object, a: object, g: object | None = None) -> np.ndarray:
    """Arm joint torques (n,), N·m or N, for positions ``q``, velocities ``v`` and accelerations ``a`` (n,),
    the gripper joints at ``g`` (default the reference opening) and at rest."""
    n = robot.n_dof
    q, v, a = (as_array(x, name, (n,)) for x, name in ((q, "q"), (v, "v"), (a, "a")))
    model, data, idx = _model_of(robot)
    qf = full_configuration(robot, q, g) if robot.full_model is not None else q
    vf, af = np.zeros(model.nv), np.zeros(model.nv)
    vf[idx], af[idx] = v, a
    tau = pin.rnea(model, data, qf, vf, af)[idx]
    return tau + model.damping[idx] * v
