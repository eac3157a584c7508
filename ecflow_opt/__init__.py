"""ecflow_opt: embodiment-centric flow (EC-Flow) to robot motion by optimisation over the robot's kinematics.

Public API::

    from ecflow_opt import load_robot, Camera, Flow, solve_horizon, time_parameterize
    robot = load_robot("franka")          # or "sawyer", or a path to a URDF
    poses = frame_poses(robot, q)         # numeric FK of every link (pinocchio)
    fk = casadi_fk(robot)                 # symbolic FK (CasADi), q -> 4x4 per link
    sol = solve_horizon(Flow(uv=uv, visible=vis), robot="franka", camera=cam, q0=q0, depth=depth0)
    traj = time_parameterize(sol, "franka")        # TOPP-RA through q0, q1..qT; refuses a failed solve
    t, q, qd, qdd = traj.resample(0.001)                         # 1 kHz for a controller

Importing the package sets ``MUJOCO_GL=osmesa`` on a headless Linux machine where the user has not set
``MUJOCO_GL`` (:func:`ecflow_opt.optional.headless_rendering`), so that MuJoCo renders without a display.
"""

from .optional import headless_rendering

headless_rendering()  # before anything imports mujoco

from .camera import Camera  # noqa: E402
from .errors import (  # noqa: E402
    CompilationError,
    DatasetError,
    ECFlowError,
    ExecutorError,
    InvalidInputError,
    JointLimitError,
    MissingDependencyError,
    PlanRejectedError,
    ReachError,
    RenderingError,
    RobotModelError,
    SolverError,
    TimeParameterizationError,
    TransitionError,
    UnknownRobotError,
)
from .flow import Flow  # noqa: E402
from .kinematics import casadi_fk, frame_poses  # noqa: E402
from .points import PointFilter  # noqa: E402
from .robot import Gripper, Link, Robot  # noqa: E402
from .robot_loading import BUILTIN_ROBOTS, load_robot  # noqa: E402
from .solve import Solution, SolveOptions, solve_horizon  # noqa: E402
from .timing import JointTrajectory, time_parameterize, transition  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "BUILTIN_ROBOTS",
    "Camera",
    "CompilationError",
    "DatasetError",
    "ECFlowError",
    "ExecutorError",
    "Flow",
    "Gripper",
    "InvalidInputError",
    "JointLimitError",
    "JointTrajectory",
    "Link",
    "MissingDependencyError",
    "PlanRejectedError",
    "ReachError",
    "PointFilter",
    "RenderingError",
    "Robot",
    "RobotModelError",
    "Solution",
    "SolveOptions",
    "SolverError",
    "TimeParameterizationError",
    "TransitionError",
    "UnknownRobotError",
    "casadi_fk",
    "frame_poses",
    "load_robot",
    "solve_horizon",
    "time_parameterize",
    "transition",
]
