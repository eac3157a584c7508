"""Oracle EC-Flow: the tracks the robot's own points would follow under the suite's scripted expert.

From the agent's current state, the expert runs in a private copy of the simulation (its actions never
reach the agent; the scene's ``twin()`` and ``expert_states()``: Meta-World's policies, robosuite's scripted
joint-level experts). N pixels are sampled on the robot mask at frame 0, lifted with the depth image and
attached to the body seen at that pixel: p_b = R_b(0)ᵀ (X − x_b(0)). At each of T+1 uniformly spaced steps
k of the expert's remaining motion (until success, plus a few steps) the point is at X(k) = R_b(k) p_b + x_b(k)
and is projected; it is visible when the depth rendered at that step agrees with its own depth to within a
tolerance (it is neither occluded nor outside the image).
This is the "ground-truth flow" upper bound of the paper.
"""

from __future__ import annotations

import numpy as np

from ..data.sampling import sample_indices
from ..data.trackers import follow_attached_points
from ..errors import InvalidInputError
from ..flow import Flow
from .mujoco_scene import MujocoScene, body_poses


class OracleFlow:
    """Callable ``oracle(scene) -> Flow`` for one scene (it keeps a private twin of the simulation).

    Args:
        scene: the agent's scene; the twin copies its task, seed and camera.
        horizon: T, future frames.
        n_points: N, points sampled on the robot mask.
        seed: seeds the point sampling.
        overshoot_steps: expert steps recorded after the first success, so the flow's last frame is
            safely inside the success region.
        max_expert_steps: the longest expert rollout recorded.
        depth_tolerance_m: visibility test |z_rendered − z_point| below this (m).
        spread: how points spread over the robot mask, ``"links"`` (a share per body ∝ √area) or
            ``"uniform"`` (see :mod:`ecflow_opt.data.sampling`).
    """

    def __init__(self, scene: MujocoScene, horizon: int = 8, n_points: int = 400, seed: int = 0,
                 overshoot_steps: int = 10, max_expert_steps: int = 500, depth_tolerance_m: float = 0.01,
                 spread: str = "links"):
        sample_indices(np.zeros(1), 1, np.random.default_rng(0), spread)  # validates spread
        self.spread = spread
        self.twin = scene.twin()
        self.horizon, self.n_points = int(horizon), int(n_points)
        self.rng = np.random.default_rng(seed)
        self.overshoot_steps, self.max_expert_steps = int(overshoot_steps), int(max_expert_steps)
        self.depth_tolerance_m = float(depth_tolerance_m)
        self.last_expert_steps = 0

    def rollout(self, state: dict) -> list[dict]:
        """Physics states of the expert's motion from ``state``: [now, after step 1, ...]."""
        self.twin.set_state(state)
        return self.twin.expert_states(self.max_expert_steps, self.overshoot_steps)

    def __call__(self, scene: MujocoScene) -> Flow:
        """The expert's flow from the current state. Its points and tracks are simulator truth; under
        ``realistic`` perception the flow carries the sensor's depth (not the true 3D points) for lifting."""
        obs = scene.observe(rgb=False, perception="ideal")
        cam = obs.camera
        v, u = np.nonzero(obs.robot_mask & np.isfinite(obs.depth) & (obs.depth > 0))
        if len(u) == 0:
            raise InvalidInputError(f"the robot is not visible from camera {scene.camera_name!r}")
        pick = sample_indices(obs.body[v, u], self.n_points, self.rng, self.spread)
        u, v = u[pick], v[pick]
        uv0 = np.column_stack([u, v]).astype(float)
        X0 = cam.unproject(uv0, obs.depth[v, u])
        body = obs.body[v, u]
        states = self.rollout(scene.get_state())
        self.last_expert_steps = len(states) - 1
        frames = np.round(np.linspace(0, len(states) - 1, self.horizon + 1)).astype(int)
        poses, depths = [], []
        for f in frames:
            self.twin.set_state(states[f])
            poses.append(body_poses(self.twin.data, body))
            depths.append(self.twin.render_depth())
        tracks = follow_attached_points(cam, X0, body_poses(scene.data, body), np.stack(poses), np.stack(depths),
                                        self.depth_tolerance_m)
        uv, vis = tracks[..., :2].astype(float), tracks[..., 2].astype(float)
        g0 = scene.gripper_joints()
        if scene.perception == "realistic":
            return Flow(uv, vis, cam, obs.q, scene.observe(rgb=False).depth, None, scene.task.instruction, g0)
        return Flow(uv, vis, cam, obs.q, obs.depth, X0, scene.task.instruction, g0)
