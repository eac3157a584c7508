"""ecflow_opt: embodiment-centric flow (EC-Flow) to robot motion by optimisation over the robot's kinematics.

Public API::

    from ecflow_opt import load_robot, Camera
    robot = load_robot("franka")          # or "sawyer", or a path to a URDF
    poses = frame_poses(robot, q)         # numeric FK of every link (pinocchio)
    fk = casadi_fk(robot)                 # symbolic FK (CasADi), q -> 4x4 per link
"""

from .camera import Camera
from .errors import (
    ECFlowError,
    InvalidInputError,
    MissingDependencyError,
    RobotModelError,
    SolverError,
    UnknownRobotError,
)
from .kinematics import casadi_fk, frame_poses
from .robot import BUILTIN_ROBOTS, Gripper, Link, Robot, load_robot

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_ROBOTS",
    "Camera",
    "ECFlowError",
    "Gripper",
    "InvalidInputError",
    "Link",
    "MissingDependencyError",
    "Robot",
    "RobotModelError",
    "SolverError",
    "UnknownRobotError",
    "casadi_fk",
    "frame_poses",
    "load_robot",
]
