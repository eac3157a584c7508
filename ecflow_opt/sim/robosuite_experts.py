"""Scripted experts for robosuite tasks, executed at the joint level like every other motion.

An expert is a list of legs, each a target for the tool centre point (``gripper0_right_eef``, between the
fingertips), at the hand's current orientation or a given one, with a finger opening and a hold. Each leg's
joint goal comes from inverse kinematics (:func:`ecflow_opt.ik.solve_ik`), its motion from TOPP-RA, and the
:class:`~ecflow_opt.sim.joint_control.JointController` runs it. The legs read the objects' poses: privileged
state, for experts only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ReachError
from ..grasp import FINGER_DEPTH_M
from ..ik import solve_ik
from ..kinematics import frame_poses
from ..timing import time_parameterize
from .joint_control import JointController, inside_limits

TCP_FRAME = "gripper0_right_eef"
OPEN_M, CLOSED_M = 0.08, 0.0
PLAN_SCALE = 0.3
"""Fraction of the Panda's velocity and acceleration limits the plans use: robosuite's arm has heavy armature
(5 kg·m² at joint 1), so faster plans saturate its ±80 / ±12 N·m motors."""
IK_TOLERANCE_M = 1e-3
REACH_ROTATION_WEIGHTS = (1.0, 0.3, 0.1)
IK_TURN_STEP_RAD = 0.3
LIFT_APPROACH_M, LIFT_HEIGHT_M, GRASP_HOLD_TICKS = 0.10, 0.20, 300


@dataclass(frozen=True)
class Leg:
    """Move the tool centre point to ``target`` (m, world) with the fingers at ``opening`` (m), then hold
    ``hold_ticks``; the hand turned to ``rotation`` (3x3, world), or kept as it is (None)."""

    target: np.ndarray
    opening: float
    hold_ticks: int = 0
    rotation: np.ndarray | None = None


UP = np.array([0.0, 0.0, 1.0])
CARRY_HEIGHT_M, RELEASE_HOLD_TICKS = 0.15, 200
STACK_CARRY_M = 0.05  # the arm stays in agentview's image (validation: 0.15 lost it on 3 of 3 seeds, 0.08 on 29, 31)
BIN_MARGIN_M = 0.05
DOOR_GRASP_LOCAL_M = np.array([0.11, -0.10, 0.0])  # on the lever, in the latch's frame (the lever: x 0..0.15)
# the lever turned up: the latch clears the frame past ±1.2 rad; turned down, the wrist meets its limit. Turned
# to 1.45 of its 1.57 rad range: a plan that follows a demo's turn 0.2 rad short still clears the frame
DOOR_UNLATCH_RAD = -1.45
DOOR_UNLATCH_STEP_RAD = 0.45
DOOR_STEP_RAD, DOOR_OPEN_RAD = 0.1, 0.45  # robosuite's success: the hinge past 0.3 rad (its stop: 0.4)
DOOR_OPENED_RAD = 0.05  # past this the latch is clear of the frame
HOLD_RADIUS_M, HOLD_SEPARATION_RATIO = 0.03, 0.8


def _grasp(scene, body: str, obj) -> np.ndarray:
    """Where the fingers close on the robosuite object ``obj`` (its body ``body``): at the body's position,
    raised to at most ``FINGER_DEPTH_M`` below the object's top (``top_offset``)."""
    at = scene.data.body(body).xpos.copy()
    at[2] = max(at[2], at[2] + float(obj.top_offset[2]) - FINGER_DEPTH_M)
    return at


def _pick(at: np.ndarray) -> list[Leg]:
    """Above the grasp, down to it, close and hold."""
    return [Leg(at + LIFT_APPROACH_M * UP, OPEN_M), Leg(at, OPEN_M), Leg(at, CLOSED_M, GRASP_HOLD_TICKS)]


def _carry_and_release(start: np.ndarray, place: np.ndarray, lift_m: float = CARRY_HEIGHT_M) -> list[Leg]:
    """Up, over the place (at the higher of the two heights plus ``lift_m``), down to it, open, and away."""
    top = max(start[2], place[2]) + lift_m
    return [Leg(np.append(start[:2], top), CLOSED_M), Leg(np.append(place[:2], top), CLOSED_M),
            Leg(place, CLOSED_M), Leg(place, OPEN_M, RELEASE_HOLD_TICKS), Leg(place + LIFT_APPROACH_M * UP, OPEN_M)]


def _tcp(scene) -> np.ndarray:
    return frame_poses(scene.robot, scene.joint_state()[0], [TCP_FRAME])[0]


def holding(scene, point: np.ndarray) -> bool:
    """Whether the fingers are closed on something at ``point`` (within ``HOLD_RADIUS_M`` of the tool centre
    point and short of the open separation): an expert restarted mid-task goes on from its grasp."""
    near = np.linalg.norm(_tcp(scene)[:3, 3] - point) < HOLD_RADIUS_M
    return bool(near and scene.gripper_separation() < HOLD_SEPARATION_RATIO * OPEN_M)


def lift_legs(scene) -> list[Leg]:
    """Lift: pick the cube, lift it 20 cm."""
    cube = _grasp(scene, "cube_main", scene.env.cube)
    pick = [] if holding(scene, cube) else _pick(cube)
    return [*pick, Leg(cube + LIFT_HEIGHT_M * UP, CLOSED_M)]


def stack_legs(scene) -> list[Leg]:
    """Stack: pick cube A, set it on cube B (their half heights apart, plus 5 mm), let go."""
    env = scene.env
    a, b = _grasp(scene, "cubeA_main", env.cubeA), scene.data.body("cubeB_main").xpos.copy()
    place = b + (env.cubeA.size[2] + env.cubeB.size[2] + 0.005) * UP
    return [*([] if holding(scene, a) else _pick(a)), *_carry_and_release(a, place, STACK_CARRY_M)]


def pick_place_can_legs(scene) -> list[Leg]:
    """PickPlaceCan: pick the can, carry it into its quadrant of the target bin at the corner nearest the
    arm (``BIN_MARGIN_M`` inside: the far spots lie beyond a down-pointing hand's reach), lower it to 2 cm
    above its resting height there, let go."""
    env = scene.env
    can = _grasp(scene, "Can_main", env.objects[env.object_to_id["can"]])
    spot = env.target_bin_placements[env.object_to_id["can"]]
    half = np.asarray(env.bin_size[:2]) / 4.0  # a quadrant's half extent
    base = scene.data.body("robot0_base").xpos[:2]
    corner = spot[:2] - np.sign(spot[:2] - base) * (half - BIN_MARGIN_M)
    place = np.array([*corner, spot[2] + (can[2] - env.bin1_pos[2]) + 0.02])  # both bins at one height
    return [*([] if holding(scene, can) else _pick(can)), *_carry_and_release(can, place)]


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def _about(point: np.ndarray, anchor: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    return anchor + _rotation(axis, angle) @ (point - anchor)


def door_legs(scene) -> list[Leg]:
    """Door: the hand level, pointing into the door, its fingers closing vertically on the lever near its free
    end (a vertical hand across the lever would press its palm into the panel); turn the lever
    ``DOOR_UNLATCH_RAD`` (up) about the latch's axis, the wrist rolling with it, then pull the door open about
    its hinge in ``DOOR_STEP_RAD`` steps to ``DOOR_OPEN_RAD``, the hand turning with the door."""
    d = scene.data
    latch, hinge = d.joint("Door_latch_joint"), d.joint("Door_hinge")
    lever = d.body("Door_latch")
    frame = lever.xmat.reshape(3, 3)
    grasp = lever.xpos + frame @ DOOR_GRASP_LOCAL_M
    into = frame[:, 1]  # from the lever towards the panel
    tcp = _tcp(scene)
    if holding(scene, grasp):  # restarted mid-task: on from where the fingers hold the lever, at its angles now
        return _unlatch_and_pull(scene, tcp[:3, 3], tcp[:3, :3], float(latch.qpos[0]), float(hinge.qpos[0]))
    # the fingers slide along the TCP frame's x axis: up or down, whichever turns the hand less
    r_grasp = max((np.column_stack([f, np.cross(into, f), into]) for f in (UP, -UP)),
                  key=lambda r: np.trace(tcp[:3, :3].T @ r))
    before = grasp - LIFT_APPROACH_M * into
    legs = [Leg(np.append(tcp[:2, 3], before[2]), OPEN_M, rotation=r_grasp), Leg(before, OPEN_M, rotation=r_grasp),
            Leg(grasp, OPEN_M, rotation=r_grasp), Leg(grasp, CLOSED_M, GRASP_HOLD_TICKS, rotation=r_grasp)]
    return legs + _unlatch_and_pull(scene, grasp, r_grasp, 0.0, 0.0)


def _unlatch_and_pull(scene, grasp: np.ndarray, hand: np.ndarray, latch_rad: float, hinge_rad: float) -> list[Leg]:
    """From the lever held at ``grasp`` (the tool centre point, m) with the hand at ``hand`` (3x3), the lever at
    ``latch_rad`` and the door at ``hinge_rad``: the rest of the lever's turn in steps of at most
    ``DOOR_UNLATCH_STEP_RAD`` (the wrist rolls with it), then the door's. The held point turns rigidly with
    the lever: a target that pulls it towards any other point of the lever (the nominal grasp, 5 mm away after
    the executor's own grasp) presses the hand against the lever's spring."""
    d = scene.data
    latch, hinge = d.joint("Door_latch_joint"), d.joint("Door_hinge")
    legs, point = [], grasp
    if hinge_rad < DOOR_OPENED_RAD:  # the latch still holds the door: turn the lever
        rest = DOOR_UNLATCH_RAD - latch_rad
        for theta in np.linspace(0.0, rest, int(np.ceil(abs(rest) / DOOR_UNLATCH_STEP_RAD)) + 1)[1:]:
            legs.append(Leg(_about(grasp, latch.xanchor, latch.xaxis, theta), CLOSED_M,
                            rotation=_rotation(latch.xaxis, theta) @ hand))
        if legs:
            point, hand = legs[-1].target, legs[-1].rotation
    for phi in np.arange(DOOR_STEP_RAD, DOOR_OPEN_RAD - hinge_rad + 1e-9, DOOR_STEP_RAD):
        legs.append(Leg(_about(point, hinge.xanchor, hinge.xaxis, phi), CLOSED_M,
                        rotation=_rotation(hinge.xaxis, phi) @ hand))
    return legs


EXPERTS = {"Lift": lift_legs, "Door": door_legs, "Stack": stack_legs, "PickPlaceCan": pick_place_can_legs}


def _reach(robot, T: np.ndarray, q: np.ndarray) -> np.ndarray:
    """IK for the tool centre point at ``T``, by continuation from ``q``: the pose is approached in turns of at
    most ``IK_TURN_STEP_RAD`` (slerp), each solved from the last, so that the arm stays on its branch (one
    jump to a far turn can land on a wrapped-around elbow that strikes the scene). Where the hand cannot keep
    its orientation (the arm's edge of reach), the orientation counts less (weights
    ``REACH_ROTATION_WEIGHTS``) but the position must still be met to ``IK_TOLERANCE_M``."""
    from scipy.spatial.transform import Rotation, Slerp

    start = frame_poses(robot, q, [TCP_FRAME])[0]
    ends = Rotation.from_matrix(np.stack([start[:3, :3], T[:3, :3]]))
    turn = float((ends[0].inv() * ends[1]).magnitude())
    for s in np.linspace(0.0, 1.0, int(np.ceil(turn / IK_TURN_STEP_RAD)) + 1)[1:-1]:
        T_s = np.eye(4)
        T_s[:3, :3] = Slerp([0.0, 1.0], ends)(s).as_matrix()
        T_s[:3, 3] = (1.0 - s) * start[:3, 3] + s * T[:3, 3]
        q = solve_ik(robot, T_s, q, TCP_FRAME, max_iter=100)[0]
    for weight in REACH_ROTATION_WEIGHTS:
        q_goal, _ = solve_ik(robot, T, q, TCP_FRAME, rotation_weight=weight, max_iter=300)
        if np.linalg.norm(frame_poses(robot, q_goal, [TCP_FRAME])[0][:3, 3] - T[:3, 3]) < IK_TOLERANCE_M:
            return q_goal
    raise ReachError(f"the tool centre point's target {np.round(T[:3, 3], 3)} is out of the arm's reach",
                     T[:3, 3].copy())


def run_legs(controller: JointController, legs: list[Leg], scale: float = PLAN_SCALE, margin_rad: float = 0.0
             ) -> bool:
    """Execute the legs, each goal at least ``margin_rad`` inside the position limits; False when a command was
    refused."""
    robot = controller.robot
    for leg in legs:
        q = controller.q_c
        T = frame_poses(robot, q, [TCP_FRAME])[0]
        T[:3, 3] = leg.target
        if leg.rotation is not None:
            T[:3, :3] = leg.rotation
        q_goal = inside_limits(robot, _reach(robot, T, q), margin_rad)
        if np.linalg.norm(q_goal - q) > 1e-6:
            if not controller.follow(time_parameterize(np.stack([q, q_goal]), robot, scale, scale), leg.opening):
                return False
        controller.hold(max(leg.hold_ticks, 1), leg.opening)
    return True
