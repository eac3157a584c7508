"""ecflow_opt: embodiment-centric flow (EC-Flow) to robot motion by optimisation over the robot's kinematics.

Public API::

    from ecflow_opt import load_robot, Camera, Flow, solve_horizon
    robot = load_robot("franka")          # or "sawyer", or a path to a URDF
    poses = frame_poses(robot, q)         # numeric FK of every link (pinocchio)
    fk = casadi_fk(robot)                 # symbolic FK (CasADi), q -> 4x4 per link
    sol = solve_horizon(Flow(uv=uv, visible=vis), robot="franka", camera=cam, q0=q0, depth=depth0)
    traj = time_parameterize(sol, "franka")        # TOPP-RA through q0, q1..qT; refuses a failed solve
    t, q, qd, qdd = traj.resample(0.001)                         # 1 kHz for a controller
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
from .flow import Flow
from .kinematics import casadi_fk, frame_poses
from .points import PointFilter
from .robot import BUILTIN_ROBOTS, Gripper, Link, Robot, load_robot
from .sim import headless_rendering  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from .solve import Solution, SolveOptions, solve_horizon
from .timing import JointTrajectory, time_parameterize, transition

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_ROBOTS",
    "Camera",
    "ECFlowError",
    "Flow",
    "Gripper",
    "InvalidInputError",
    "JointTrajectory",
    "Link",
    "MissingDependencyError",
    "PointFilter",
    "Robot",
    "RobotModelError",
    "Solution",
    "SolveOptions",
    "SolverError",
    "UnknownRobotError",
    "casadi_fk",
    "frame_poses",
    "load_robot",
    "solve_horizon",
    "time_parameterize",
    "transition",
]
