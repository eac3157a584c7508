"""A Meta-World scene seen by one camera: RGB, metric depth, the robot's mask, joint and gripper state.

The perceptions and rendering are every suite's (:mod:`ecflow_opt.sim.mujoco_scene`). The robot is the
kinematic subtree of the Sawyer's root body ``base`` (arm, hand, finger pads, pedestal and head), never the
table or objects.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..robot import Robot
from ..robot_loading import load_robot
from .depth_noise import DepthSensor
from .metaworld_env import expert, make_env
from .mujoco_scene import PERCEPTIONS, MujocoScene, Observation, body_poses, check_perception
from .tasks import TaskInfo, task_info

__all__ = ["PERCEPTIONS", "FINGER_PADS", "Observation", "Scene", "body_poses"]

ROBOT_ROOT = "base"

FINGER_PADS = ("rightpad", "leftpad")

SHADOW_MAP_SIZE = 1024
"""Shadow map side, px (Meta-World's XML asks 4096): on OSMesa the RGB render is 30 % faster (98 vs 139 ms at
320x240) and the image differs by 0.05 grey levels on average."""


class Scene(MujocoScene):
    """One seeded Meta-World episode seen by one camera.

    Args:
        task: a Meta-World task name (``"door-open"``, ``"hammer"``, ...).
        seed: fixes the object and goal layout.
        camera: a camera of the Meta-World model (``"corner"``, ``"corner2"``, ``"topview"``, ...).
        width, height: image size, pixels.
        render_with: another scene of the same task whose renderer this one borrows (an offscreen
            OpenGL context costs about 150 MB); the models are identical, so its images are this scene's.
        perception: ``"ideal"`` or ``"realistic"`` (see the module docstring), what :meth:`observe` gives.
        sensor: the depth sensor of ``realistic`` perception (default a D435's, :class:`DepthSensor`).
    """

    def __init__(self, task: str, seed: int = 0, camera: str = "corner", width: int = 320, height: int = 240,
                 render_with: Scene | None = None, perception: str = "ideal", sensor: DepthSensor | None = None):
        check_perception(perception)
        self.task: TaskInfo = task_info(task)
        if render_with is not None and render_with.task != self.task:
            raise InvalidInputError("render_with must be a scene of the same task and image size")
        self.seed = int(seed)
        self.env = make_env(self.task.env_name, self.seed)
        self.env.model.vis.quality.shadowsize = SHADOW_MAP_SIZE
        robot: Robot = load_robot("sawyer")
        self._attach(self.env.model, self.env.data, robot, ROBOT_ROOT, camera, width, height, perception, sensor,
                     render_with)
        self._pads = [self.model.body(p).id for p in FINGER_PADS]

    # ------------------------------------------------------------------------------------ state
    @property
    def steps(self) -> int:
        return int(self.env.curr_path_length)

    @property
    def dt(self) -> float:
        """Control period, s (Meta-World: 5 physics steps of 2.5 ms)."""
        return float(self.env.dt)

    def gripper_separation(self) -> float:
        """Distance between the finger pads' origins, m."""
        return float(np.linalg.norm(self.data.xpos[self._pads[0]] - self.data.xpos[self._pads[1]]))

    def tcp_offset(self) -> np.ndarray:
        """Hand position minus the tool centre point (between the fingertips), m, world."""
        return self.hand_position() - np.asarray(self.env.tcp_center)

    def step(self, action: np.ndarray) -> tuple[bool, dict]:
        """One control step with a Meta-World action [dx, dy, dz, grip] in [-1, 1]; returns (success, info)."""
        _, _, _, _, info = self.env.step(np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0))
        return bool(info.get("success", 0.0)), info

    def get_state(self) -> dict:
        """Everything needed to continue this episode elsewhere (physics and the env's step bookkeeping)."""
        mj = self.mujoco
        spec = mj.mjtState.mjSTATE_INTEGRATION
        physics = np.empty(mj.mj_stateSize(self.model, spec))
        mj.mj_getState(self.model, self.data, physics, spec)
        return {"physics": physics, "steps": self.steps, "prev_obs": np.copy(self.env._prev_obs)}

    def set_state(self, state: dict) -> None:
        mj = self.mujoco
        mj.mj_setState(self.model, self.data, state["physics"], mj.mjtState.mjSTATE_INTEGRATION)
        mj.mj_forward(self.model, self.data)
        self.env.curr_path_length = state["steps"]
        self.env._prev_obs = np.copy(state["prev_obs"])

    def twin(self) -> Scene:
        """A private copy of this episode (same task, seed, camera; this scene's renderer) that may run past
        the step limit: where the oracle's expert runs."""
        twin = Scene(self.task.name, self.seed, self.camera_name, self.width, self.height, render_with=self)
        twin.env.max_path_length = np.iinfo(np.int32).max
        return twin

    def expert_states(self, max_steps: int, overshoot_steps: int) -> list[dict]:
        """States of the scripted expert's motion from now, one per control step: [now, after step 1, ...],
        until ``overshoot_steps`` after its first success or ``max_steps``."""
        policy = expert(self.task.policy_class)
        states, since_success = [self.get_state()], None
        for _ in range(max_steps):
            success, _ = self.step(policy.get_action(self.expert_observation()))
            states.append(self.get_state())
            if success and since_success is None:
                since_success = 0
            if since_success is not None:
                since_success += 1
                if since_success > overshoot_steps:
                    break
        return states

    def expert_observation(self) -> np.ndarray:
        """The observation vector Meta-World's scripted experts read (privileged: object poses)."""
        return self.env._get_obs()

    def close(self) -> None:
        self._close_renderer()
        self.env.close()
