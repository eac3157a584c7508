"""A Meta-World scene seen by one camera: RGB, metric depth, the robot's mask, joint and gripper state.

Two perceptions. ``ideal``: depth is MuJoCo's depth buffer linearised to metres along the optical axis (z_c,
the ``Camera`` convention), and segmentation gives each pixel's geom, hence its body and the robot's mask.
``realistic``: what a real robot has: the depth an RGB-D sensor would report (:mod:`ecflow_opt.sim.depth_noise`,
seeded per episode and step) and the robot's mask and link labels rendered from its own model at the measured
joint state through the calibrated camera (:func:`ecflow_opt.data.kinematic_mask`); no segmentation is read.
The robot is the kinematic subtree of the Sawyer's root body ``base`` (arm, hand, finger pads, pedestal and
head), never the table or objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..data.masks import kinematic_mask
from ..errors import InvalidInputError, RenderingError
from ..optional import require_mujoco
from ..robot import Robot
from ..robot_loading import load_robot
from .depth_noise import DepthSensor
from .metaworld_env import make_env
from .tasks import TaskInfo, task_info

ROBOT_ROOT = "base"
PERCEPTIONS = ("ideal", "realistic")

FINGER_PADS = ("rightpad", "leftpad")

SHADOW_MAP_SIZE = 1024
"""Shadow map side, px (Meta-World's XML asks 4096): on OSMesa the RGB render is 30 % faster (98 vs 139 ms at
320x240) and the image differs by 0.05 grey levels on average."""


def body_poses(data, bodies: np.ndarray) -> np.ndarray:
    """(N, 4, 4) world poses of MuJoCo bodies ``bodies`` (ids) in ``data``."""
    T = np.tile(np.eye(4), (len(bodies), 1, 1))
    T[:, :3, :3] = data.xmat[bodies].reshape(-1, 3, 3)
    T[:, :3, 3] = data.xpos[bodies]
    return T


@dataclass(frozen=True, eq=False)
class Observation:
    """What the camera and the robot's own sensors give at one control step.

    Attributes:
        rgb: (H, W, 3) uint8 image, or None when not rendered.
        depth: (H, W) metres along the optical axis (0 where a sensor reports nothing).
        body: (H, W) MuJoCo body id seen at each pixel, -1 for background (``ideal`` perception only: None
            under ``realistic``).
        robot_mask: (H, W) bool, pixels showing the robot.
        labels: (H, W) int, which part of the robot each robot pixel shows (body ids under ``ideal``, link
            indices under ``realistic``), -1 elsewhere: what spreads query points over the robot.
        q: (7,) arm joint positions, rad.
        gripper: finger-pad separation, m.
        hand: (3,) hand (end-effector body) position, m, world.
        camera: the :class:`Camera`.
        step: control steps taken in the episode.
    """

    rgb: np.ndarray | None
    depth: np.ndarray
    body: np.ndarray
    robot_mask: np.ndarray
    q: np.ndarray
    gripper: float
    hand: np.ndarray
    camera: Camera
    step: int
    labels: np.ndarray
    perception: str = "ideal"


class Scene:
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
        if perception not in PERCEPTIONS:
            raise InvalidInputError(f"perception must be one of {PERCEPTIONS}, got {perception!r}")
        self.perception, self.sensor = perception, sensor or DepthSensor()
        self.mujoco = require_mujoco()
        self.task: TaskInfo = task_info(task)
        self.seed = int(seed)
        self.env = make_env(self.task.env_name, self.seed)
        self.model, self.data = self.env.model, self.env.data
        self.model.vis.quality.shadowsize = SHADOW_MAP_SIZE
        self.robot: Robot = load_robot("sawyer")
        self.camera_name, self.width, self.height = camera, int(width), int(height)
        self.camera()  # validates the camera name
        self._renderer = None
        if render_with is not None and (render_with.task != self.task or render_with.width != self.width
                                        or render_with.height != self.height):
            raise InvalidInputError("render_with must be a scene of the same task and image size")
        self._render_with = render_with
        m = self.model
        self._is_robot_body = self._subtree((ROBOT_ROOT,))
        self.robot_bodies = np.flatnonzero(self._is_robot_body[:-1])
        self._qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in self.robot.joint_names])
        self._qvel = np.array([m.jnt_dofadr[m.joint(j).id] for j in self.robot.joint_names])
        self._grip_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in self.robot.gripper.joints])
        self._pads = [m.body(p).id for p in FINGER_PADS]

    # ------------------------------------------------------------------------------------ state
    @property
    def steps(self) -> int:
        return int(self.env.curr_path_length)

    @property
    def dt(self) -> float:
        """Control period, s (Meta-World: 5 physics steps of 2.5 ms)."""
        return float(self.env.dt)

    def camera(self) -> Camera:
        return Camera.from_mujoco(self.model, self.data, self.camera_name, self.width, self.height)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arm (q, q̇, q̈): rad, rad/s, rad/s²."""
        d = self.data
        return d.qpos[self._qpos].copy(), d.qvel[self._qvel].copy(), d.qacc[self._qvel].copy()

    def gripper_joints(self) -> np.ndarray:
        """Positions of the gripper joints ``robot.gripper.joints`` (m)."""
        return self.data.qpos[self._grip_qpos].copy()

    def body_poses(self) -> np.ndarray:
        """(B, 4, 4) world poses of the robot's bodies :attr:`robot_bodies`."""
        return body_poses(self.data, self.robot_bodies)

    def hand_position(self) -> np.ndarray:
        return self.data.body(self.robot.eef_frame).xpos.copy()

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

    def expert_observation(self) -> np.ndarray:
        """The observation vector Meta-World's scripted experts read (privileged: object poses)."""
        return self.env._get_obs()

    # ------------------------------------------------------------------------------------ rendering
    def renderer(self):
        """The offscreen renderer (made on first use, or borrowed from ``render_with``)."""
        if self._render_with is not None:
            return self._render_with.renderer()
        if self._renderer is None:
            try:
                self._renderer = self.mujoco.Renderer(self.model, self.height, self.width)
            except self.mujoco.FatalError as exc:
                raise RenderingError(
                    f"MuJoCo could not open an offscreen OpenGL context ({exc}). On a headless machine set "
                    "MUJOCO_GL=osmesa (apt install libosmesa6) or egl before mujoco is first imported; "
                    "importing ecflow_opt first does this."
                ) from None
        return self._renderer

    def _render(self, kind: str) -> np.ndarray:
        r = self.renderer()
        r.disable_depth_rendering()
        r.disable_segmentation_rendering()
        if kind == "depth":
            r.enable_depth_rendering()
        elif kind == "segmentation":
            r.enable_segmentation_rendering()
        r.update_scene(self.data, camera=self.camera_name)
        return r.render()

    def render_rgb(self) -> np.ndarray:
        return self._render("rgb").copy()

    def render_depth(self) -> np.ndarray:
        """(H, W) metres along the optical axis."""
        return self._render("depth").astype(float)

    def render_geoms(self) -> np.ndarray:
        """(H, W) geom id at each pixel, -1 where no geom is seen."""
        seg = self._render("segmentation")
        return np.where(seg[..., 1] == int(self.mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)

    def render_bodies(self) -> np.ndarray:
        """(H, W) body id at each pixel, -1 where no geom is seen."""
        geom = self.render_geoms()
        return np.where(geom >= 0, self.model.geom_bodyid[np.maximum(geom, 0)], -1)

    def is_robot(self, body: np.ndarray) -> np.ndarray:
        """Boolean mask of robot bodies for an array of body ids (-1 = background)."""
        return self._is_robot_body[np.where(body >= 0, body, -1)]

    def _subtree(self, roots: tuple[str, ...]) -> np.ndarray:
        """(nbody + 1,) bool: bodies that are one of ``roots`` or descend from one; the last entry (index -1,
        background) is False. MuJoCo numbers bodies parents first, so one pass suffices."""
        m = self.model
        ids = {m.body(b).id for b in roots}
        inside = np.zeros(m.nbody + 1, dtype=bool)
        for b in range(m.nbody):
            inside[b] = b in ids or (b > 0 and inside[m.body_parentid[b]])
        return inside

    def body_mask(self, bodies: tuple[str, ...], body_map: np.ndarray | None = None) -> np.ndarray:
        """Pixels showing any of the named bodies or their descendants."""
        body_map = self.render_bodies() if body_map is None else body_map
        return self._subtree(bodies)[np.where(body_map >= 0, body_map, -1)]

    def observe(self, rgb: bool = True, perception: str | None = None) -> Observation:
        """Render and read the current state, with the scene's perception (or ``perception``)."""
        perception = perception or self.perception
        q, _, _ = self.joint_state()
        camera = self.camera()
        if perception == "ideal":
            body = self.render_bodies()
            return Observation(self.render_rgb() if rgb else None, self.render_depth(), body, self.is_robot(body),
                               q, self.gripper_separation(), self.hand_position(), camera, self.steps, body)
        image = self.render_rgb()  # the sensor model needs the surfaces' brightness
        noise_seed = int(np.random.SeedSequence([self.seed, self.steps]).generate_state(1)[0])
        depth = self.sensor.measure(self.render_depth(), image, seed=noise_seed)
        mask, labels = kinematic_mask(self.robot, camera, q, self.gripper_joints())
        return Observation(image if rgb else None, depth, None, mask, q, self.gripper_separation(),
                           self.hand_position(), camera, self.steps, labels, "realistic")

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.env.close()

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
