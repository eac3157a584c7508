"""A robosuite scene with the Franka Panda, stepped at the joint level like a real arm.

The environment gives the compiled MuJoCo model, the seeded layout and the task's success check
(:mod:`ecflow_opt.sim.robosuite_env`); the scene steps MuJoCo itself, one physics step per control tick at
``physics_hz`` (1 kHz by default, a Franka's control rate; robosuite's own step is 2 ms), with the seven joint
torques on the Panda's torque actuators and the fingers' position targets on their own actuators. The robot
model is built from the same compiled model (:func:`ecflow_opt.mjcf.robot_from_mujoco`), so its kinematics and
dynamics are the simulator's; its motion limits are Franka's published figures (``robots/franka.yaml``).
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..mjcf import robot_from_mujoco
from ..robot import Robot
from ..robot_loading import robot_config
from .depth_noise import DepthSensor
from .mujoco_scene import MujocoScene, check_perception
from .robosuite_env import make_env
from .robosuite_tasks import RobosuiteTask, robosuite_task

ROBOT = "panda_robosuite"
ARM_ACTUATORS = tuple(f"robot0_torq_j{k}" for k in range(1, 8))
FINGER_ACTUATORS = ("gripper0_right_gripper_finger_joint1", "gripper0_right_gripper_finger_joint2")
FINGER_BODIES = ("gripper0_right_leftfinger", "gripper0_right_rightfinger")
PHYSICS_HZ = 1000.0
EXPERT_RECORD_TICKS = 20
"""The expert's motion is recorded every 20 ticks (50 Hz at 1 kHz) for the oracle's frames."""
SUCCESS_OVERSHOOT_TICKS = 500
"""Expert motion an oracle flow keeps after the first success, at least: Stack succeeds as the fingers begin to
open on the placed cube (the release holds 200 ticks); cut 200 ticks after, the flow ended with them half open
and the plan never let go (validation seed 25). The whole rest of the demonstration spaced a Door flow's
frames so far apart that the grasp's frame was lost (validation seed 33)."""


class RobosuiteScene(MujocoScene):
    """One seeded robosuite episode with the Panda, seen by one camera.

    Args:
        task: a robosuite task (``"Lift"``, ``"Door"``, ``"Stack"``, ``"PickPlaceCan"``, ``"NutAssemblySquare"``).
        seed: fixes the object layout and the arm's initial joint noise.
        camera: a camera of the scene (``"agentview"``, ``"frontview"``, ``"birdview"``, ``"sideview"``).
        width, height: image size, pixels.
        perception: ``"ideal"`` or ``"realistic"`` (:mod:`ecflow_opt.sim.mujoco_scene`).
        sensor: the depth sensor of ``realistic`` perception.
        render_with: another scene of the same task and image size whose renderer this one borrows.
        physics_hz: control and physics rate, Hz.
    """

    hidden_groups = (0,)  # collision geoms
    sensors_see_sites = False  # the gripper's axis drawn to the table (grip_site_cylinder) is no surface

    def __init__(self, task: str, seed: int = 0, camera: str = "agentview", width: int = 320, height: int = 240,
                 perception: str = "ideal", sensor: DepthSensor | None = None,
                 render_with: RobosuiteScene | None = None, physics_hz: float = PHYSICS_HZ):
        check_perception(perception)
        if not 100.0 <= physics_hz <= 10000.0:
            raise InvalidInputError(f"physics_hz must lie in [100, 10000], got {physics_hz!r}")
        if render_with is not None and render_with.task.name != task:
            raise InvalidInputError("render_with must be a scene of the same task and image size")
        self.task: RobosuiteTask = robosuite_task(task)
        self.seed, self.physics_hz = int(seed), float(physics_hz)
        self.env = make_env(task, self.seed)
        model, data = self.env.sim.model._model, self.env.sim.data._data
        model.opt.timestep = 1.0 / float(physics_hz)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, int(width))
        model.vis.global_.offheight = max(model.vis.global_.offheight, int(height))
        self._attach(model, data, panda_of(model), "robot0_base", camera, width, height, perception, sensor,
                     render_with)
        self._arm_act = np.array([model.actuator(a).id for a in ARM_ACTUATORS])
        self._finger_act = np.array([model.actuator(a).id for a in FINGER_ACTUATORS])
        self.torque_limit = model.actuator_ctrlrange[self._arm_act, 1].copy()
        self._ticks = 0
        self.mujoco.mj_forward(model, data)

    # ------------------------------------------------------------------------------------ state
    @property
    def steps(self) -> int:
        """Physics (= control) ticks taken in the episode."""
        return self._ticks

    @property
    def dt(self) -> float:
        """Control period, s."""
        return float(self.model.opt.timestep)

    def gripper_separation(self) -> float:
        """Distance between the two finger bodies' origins, m (what :func:`ecflow_opt.gripper.finger_separation`
        measures on the model)."""
        a, b = (self.data.body(f).xpos for f in FINGER_BODIES)
        return float(np.linalg.norm(a - b))

    def success(self) -> bool:
        """The task's own success check."""
        return bool(self.env._check_success())

    def step(self, torque: np.ndarray, opening: float) -> bool:
        """One physics tick with arm joint torques ``torque`` (7,), N·m, and the fingers driven towards an
        opening of ``opening`` m; returns the task's success. Torques beyond the actuators' range are refused
        (:class:`InvalidInputError`), not clipped."""
        torque = np.asarray(torque, dtype=float)
        if torque.shape != (7,) or not np.all(np.isfinite(torque)):
            raise InvalidInputError(f"torque must be 7 finite values, got {torque!r}")
        if np.any(np.abs(torque) > self.torque_limit):
            raise InvalidInputError(f"torque {np.round(torque, 3)} beyond the actuators' ±{self.torque_limit}")
        half = float(np.clip(opening, 0.0, 0.08)) / 2.0
        self.data.ctrl[self._arm_act] = torque
        self.data.ctrl[self._finger_act] = (half, -half)
        self.mujoco.mj_step(self.model, self.data)
        self._ticks += 1
        return self.success()

    def get_state(self) -> dict:
        """Everything needed to continue this episode elsewhere."""
        mj = self.mujoco
        spec = mj.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mj.mj_stateSize(self.model, spec))
        mj.mj_getState(self.model, self.data, physics, spec)
        return {"physics": physics, "steps": self._ticks}

    def set_state(self, state: dict) -> None:
        mj = self.mujoco
        mj.mj_setState(self.model, self.data, state["physics"], mj.mjtState.mjSTATE_INTEGRATION)
        mj.mj_forward(self.model, self.data)
        self._ticks = int(state["steps"])

    def twin(self) -> RobosuiteScene:
        """A private copy of this episode (same task, seed, camera; this scene's renderer): where the
        oracle's expert runs."""
        return RobosuiteScene(self.task.name, self.seed, self.camera_name, self.width, self.height,
                              render_with=self, physics_hz=self.physics_hz)

    def expert_states(self, max_steps: int, overshoot_steps: int) -> list[dict]:
        """States of the scripted expert's joint-level motion from now, one every ``EXPERT_RECORD_TICKS``
        ticks: [now, ...], until ``overshoot_steps`` records (at least ``SUCCESS_OVERSHOOT_TICKS``) after its
        first success, at most ``max_steps`` records, or its last leg."""
        from .joint_control import JointController
        from .robosuite_experts import EXPERTS, run_legs

        if self.task.name not in EXPERTS:
            raise InvalidInputError(f"robosuite task {self.task.name!r} has no scripted expert yet")
        states, first_success = [self.get_state()], []
        controller = JointController(self)

        def record(c: JointController) -> None:
            if c.tracking.ticks % EXPERT_RECORD_TICKS == 0 and len(states) <= max_steps:
                states.append(self.get_state())
                if c.success and not first_success:
                    first_success.append(len(states) - 1)

        controller.on_tick = record
        run_legs(controller, EXPERTS[self.task.name](self))
        keep = max(overshoot_steps, SUCCESS_OVERSHOOT_TICKS // EXPERT_RECORD_TICKS)
        return states[: first_success[0] + keep + 1] if first_success else states

    def close(self) -> None:
        self._close_renderer()
        self.env.close()


_ROBOTS: dict[bytes, Robot] = {}


def panda_of(model) -> Robot:
    """The Panda :class:`Robot` of a compiled robosuite model (built once per distinct arm)."""
    b = model.body("robot0_base").id
    key = np.concatenate([model.body_pos[b:], model.body_mass[b:, None]], axis=1)[:20].tobytes()
    if key not in _ROBOTS:
        _ROBOTS[key] = robot_from_mujoco(model, robot_config(ROBOT), "robosuite Panda")
    return _ROBOTS[key]
