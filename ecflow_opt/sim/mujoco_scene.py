"""What every simulated scene shares: a MuJoCo model and state seen by one camera, and the robot in it.

Two perceptions. ``ideal``: depth is MuJoCo's depth buffer linearised to metres along the optical axis (z_c,
the ``Camera`` convention), and segmentation gives each pixel's geom, hence its body and the robot's mask.
``realistic``: what a real robot has: the depth an RGB-D sensor would report (:mod:`ecflow_opt.sim.depth_noise`,
seeded per episode and step) and the robot's mask and link labels rendered from its own model at the measured
joint state through the calibrated camera (:func:`ecflow_opt.data.kinematic_mask`), less what the measured
depth shows in front of it; no segmentation is read.
A suite (Meta-World, robosuite) subclasses :class:`MujocoScene` with what differs: the environment, its steps,
the hand and the gripper.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera import Camera
from ..data.masks import drop_occluded, kinematic_render
from ..errors import InvalidInputError, RenderingError
from ..optional import require_mujoco
from ..robot import Robot
from .depth_noise import DepthSensor

PERCEPTIONS = ("ideal", "realistic")
def check_perception(perception: str) -> str:
    if perception not in PERCEPTIONS:
        raise InvalidInputError(f"perception must be one of {PERCEPTIONS}, got {perception!r}")
    return perception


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
        q: (n,) arm joint positions, rad.
        gripper: finger separation, m.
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


class MujocoScene:
    """A MuJoCo model and its state, the robot in it (the kinematic subtree of ``robot_root``), one camera.

    Subclasses set up their environment, then call :meth:`_attach` and provide :attr:`steps`,
    :meth:`hand_position`, :meth:`gripper_separation` and :meth:`close`.
    """

    model = data = None
    seed = 0
    hidden_groups: tuple[int, ...] = ()
    """Geom groups the camera does not show (e.g. collision geoms)."""
    sensors_see_sites = True
    """Whether depth and segmentation renders show the model's visible sites (visualisation aids: no surface a
    sensor sees, and in a segmentation they would hide the geoms behind them)."""

    def _attach(self, model, data, robot: Robot, robot_root: str, camera: str, width: int, height: int,
                perception: str, sensor: DepthSensor | None, render_with: MujocoScene | None) -> None:
        """Bind the model, robot and camera (validated), and index the robot's bodies and joints."""
        self.perception, self.sensor = check_perception(perception), sensor or DepthSensor()
        self.mujoco = require_mujoco()
        self.model, self.data, self.robot = model, data, robot
        self.camera_name, self.width, self.height = camera, int(width), int(height)
        self.camera()  # validates the camera name
        self._renderer = None
        self._options = self._render_options(sites=True)  # RGB, as the videos were recorded
        self._sensor_options = self._render_options(self.sensors_see_sites)  # depth and segmentation
        if render_with is not None and (type(render_with) is not type(self) or render_with.width != self.width
                                        or render_with.height != self.height):
            raise InvalidInputError("render_with must be a scene of the same kind and image size")
        self._render_with = render_with
        self._is_robot_body = self._subtree((robot_root,))
        self.robot_bodies = np.flatnonzero(self._is_robot_body[:-1])
        m = model
        self._qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in robot.joint_names])
        self._qvel = np.array([m.jnt_dofadr[m.joint(j).id] for j in robot.joint_names])
        grip = robot.gripper.joints if robot.gripper is not None else ()
        self._grip_qpos = np.array([m.jnt_qposadr[m.joint(j).id] for j in grip], dtype=int)

    def _render_options(self, sites: bool):
        """The renderer's options: the :attr:`hidden_groups` of geoms hidden, and every site unless ``sites``."""
        options = self.mujoco.MjvOption()
        options.geomgroup[list(self.hidden_groups)] = 0
        if not sites:
            options.sitegroup[:] = 0
        return options

    # ------------------------------------------------------------------------------------ state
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
        r.update_scene(self.data, camera=self.camera_name,
                       scene_option=self._options if kind == "rgb" else self._sensor_options)
        return r.render()

    def render_rgb(self) -> np.ndarray:
        return self._render("rgb").copy()

    def render_depth(self) -> np.ndarray:
        """(H, W) metres along the optical axis (of the geoms alone unless :attr:`sensors_see_sites`; so is
        :meth:`render_geoms`)."""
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
        labels = self.visible_labels(camera, q, depth)
        return Observation(image if rgb else None, depth, None, labels >= 0, q, self.gripper_separation(),
                           self.hand_position(), camera, self.steps, labels, "realistic")

    def visible_labels(self, camera: Camera, q: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """The robot's link labels rendered from its model at ``q`` (:func:`kinematic_render`), less the pixels
        where the sensor sees something in front of it (:func:`ecflow_opt.data.masks.drop_occluded`, with the
        sensor model's σ(z))."""
        labels, z_robot = kinematic_render(self.robot, camera, q, self.gripper_joints(), depth=True)
        return drop_occluded(labels, z_robot, depth, self.sensor.sigma)

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
