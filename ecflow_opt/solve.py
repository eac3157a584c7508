"""solve_horizon: from EC-Flow to joint waypoints q_1..q_T.

Every mode starts alike (:mod:`ecflow_opt.points`): points outside the image lose their visibility, the
frame-0 points are lifted to 3D (depth or given points), filtered, assigned to links and expressed in their
link's frame at q0 (:class:`~ecflow_opt.prepared.PreparedPoints`). Then:

``full`` (default, :mod:`ecflow_opt.horizon_problem`): one NLP over the whole horizon, IPOPT through CasADi.
``eef`` (:mod:`ecflow_opt.eef_mode`): end-effector points only; per frame a robust PnP, then IK.
``per_step`` (:mod:`ecflow_opt.per_step_mode`): the paper's Algorithm 1, L-BFGS-B over the end-effector pose
frame by frame.

The maths of each is in its module and in ``docs/solver.md``.
"""

from __future__ import annotations

import numpy as np

from .camera import Camera
from .eef_mode import PNP_MIN_POINTS, solve_eef
from .errors import InvalidInputError
from .flow import Flow
from .free_space import check_surface
from .horizon_problem import jit_preparation, solve_full
from .kinematics import frame_poses, link_poses
from .per_step_mode import solve_per_step
from .points import NO_LINK, assign_points, filter_points, lift_points, link_coordinates
from .prepared import PreparedPoints
from .robot import Robot
from .robot_loading import load_robot
from .solution import Solution
from .solve_options import MODES, SolveOptions, check_options_for_mode

# a measured q0 may sit this far past a limit (encoder noise, a simulator's soft joint limits); it is clipped
Q0_TOLERANCE_RAD = 0.01

__all__ = ["MODES", "Solution", "SolveOptions", "solve_horizon"]


def solve_horizon(
    flow: Flow,
    robot: str | Robot = "franka",
    camera: Camera | None = None,
    q0: np.ndarray | None = None,
    depth: np.ndarray | None = None,
    points_3d: np.ndarray | None = None,
    mode: str = "full",
    q_init: np.ndarray | None = None,
    free_space: np.ndarray | None = None,
    options: SolveOptions | None = None,
    **option_overrides,
) -> Solution:
    """Joint waypoints that reproduce a predicted EC-Flow (see the module docstring and ``docs/solver.md``).

    Args:
        flow: the flow [N, T+1]; it may carry ``camera``, ``q0``, ``depth`` or ``points_3d``, and ``gripper0``
            (the fingers' joints, for giving points to links).
        robot: a built-in robot name, a URDF path or a :class:`Robot`.
        camera, q0, depth, points_3d: the observation; each overrides what the flow carries.
            ``points_3d`` (N, 3) world coordinates take precedence over ``depth`` (H, W) metres.
        mode: ``"full"``, ``"eef"`` or ``"per_step"``.
        q_init: warm start (T, n) for ``full`` mode, e.g. a previous solution; default q0 repeated.
        free_space: ``full`` mode: the scene's surfaces seen at frame 0 (H, W), camera-frame depth in metres,
            NaN where unknown (the robot's own pixels: :func:`ecflow_opt.free_space.surface_depth`); a visible
            point is then held in front of them (:mod:`ecflow_opt.free_space`).
        options: :class:`SolveOptions`; keyword arguments override single fields. An option the mode does
            not read, set away from its default, is refused.

    Returns:
        A :class:`Solution`; check ``ok`` before executing ``q``.
    """
    if not isinstance(flow, Flow):
        raise InvalidInputError(f"flow must be a Flow, got {type(flow).__name__}")
    options = options or SolveOptions()
    if option_overrides:
        try:
            options = SolveOptions(**{**options.__dict__, **option_overrides})
        except TypeError as exc:
            raise InvalidInputError(f"unknown solve option: {exc}") from None
    check_options_for_mode(options, mode)
    if q_init is not None and mode != "full":
        raise InvalidInputError(f"q_init warm-starts mode 'full' only; mode {mode!r} starts from q0")
    if free_space is not None and mode != "full":
        raise InvalidInputError(f"free_space is a term of mode 'full' only, not of mode {mode!r}")
    robot = load_robot(robot)
    camera, q0, depth, points_3d = _observation(flow, robot, camera, q0, depth, points_3d)
    prep = _prepare(flow, robot, camera, q0, depth, points_3d, mode, options)
    if free_space is not None:
        prep.free_space = check_surface(free_space, camera)
    failure, frame = prep.precheck(min_points=PNP_MIN_POINTS if mode == "eef" else options.min_points)
    if failure:
        return prep.failed(failure, mode, frame)
    if mode == "full":
        return solve_full(prep, q_init)
    if mode == "eef":
        return solve_eef(prep)
    return solve_per_step(prep)


def _observation(flow: Flow, robot: Robot, camera, q0, depth, points_3d):
    """The camera, q0 (clipped into the limits) and the depth or 3D points, from the arguments or the flow."""
    camera = camera if camera is not None else flow.camera
    if camera is None:
        raise InvalidInputError("a camera is needed: pass camera= or use a flow that carries one")
    if not isinstance(camera, Camera):
        raise InvalidInputError(f"camera must be a Camera, got {type(camera).__name__}")
    q0 = q0 if q0 is not None else flow.q0
    if q0 is None:
        raise InvalidInputError("the frame-0 joint state is needed: pass q0= or use a flow that carries it")
    q0 = np.clip(robot.check_configuration(q0, "q0", tol=Q0_TOLERANCE_RAD), robot.lower, robot.upper)
    if points_3d is None and depth is None:
        points_3d, depth = flow.points_3d, flow.depth
    if points_3d is not None:
        points_3d = np.asarray(points_3d, dtype=float)
        if points_3d.shape != (flow.n_points, 3):
            raise InvalidInputError(f"points_3d must have shape [{flow.n_points}, 3], got {list(points_3d.shape)}")
    elif depth is not None:
        depth = np.asarray(depth, dtype=float)
        if depth.shape != (camera.height, camera.width):
            raise InvalidInputError(
                f"depth must have shape [{camera.height}, {camera.width}] (the camera's), got {list(depth.shape)}"
            )
    else:
        raise InvalidInputError("lifting needs depth= (frame-0 depth image) or points_3d= (world coordinates)")
    return camera, q0, depth, points_3d


def _prepare(flow: Flow, robot: Robot, camera: Camera, q0: np.ndarray, depth, points_3d, mode: str,
             options: SolveOptions) -> PreparedPoints:
    """Visibility (none outside the image), lifting, filtering, link assignment and the mode's point set;
    compiled with ``jit`` in ``full`` mode's structured solve (:mod:`ecflow_opt.prepare_kernels`)."""
    X = lift_points(flow, camera, depth, points_3d)
    compiled = (options.jit and mode == "full" and options.backend == "structured" and options.assignment == "box_3d"
                and jit_preparation())
    if compiled:
        ref = frame_poses(robot, q0)
        poses = ref if flow.gripper0 is None else link_poses(robot, q0, flow.gripper0)
        arrays = compiled.prepare_arrays(robot, camera, flow, X, poses, ref, options)
        return PreparedPoints(robot, camera, flow, q0=q0, options=options, **arrays)
    vis = np.where(camera.in_image(flow.uv), flow.visible, 0.0)
    kept, removed = filter_points(flow, camera, X, options.point_filter, visible=vis)
    link_of = np.full(flow.n_points, NO_LINK)
    link_of[kept] = assign_points(robot, camera, q0, flow.uv[kept, 0], X[kept], options.assignment,
                                  gripper=flow.gripper0)
    removed["no_link"] = int(np.sum(kept & (link_of == NO_LINK)))
    kept &= link_of != NO_LINK
    link_of[~kept] = NO_LINK
    # every assigned point, used in the solve or not; at the reference opening, as the solve and the gripper's
    # closure (gripper.gripper_closure) hold the fingers, so that frame 0 is reproduced exactly
    p_link = link_coordinates(robot, q0, X, link_of)
    if options.exclude_links:
        excluded = np.isin(link_of, [robot.link_index(name) for name in options.exclude_links])
        removed["excluded_link"] = int(np.sum(kept & excluded))
        kept &= ~excluded
    if mode == "eef":
        eef = np.isin(link_of, robot.eef_links)
        removed["not_end_effector"] = int(np.sum(kept & ~eef))
        kept &= eef
    return PreparedPoints(robot, camera, flow, vis, q0, kept, link_of, p_link, options, removed)
