"""Oracle EC-Flow: the tracks the robot's own points would follow under Meta-World's scripted expert.

From the agent's current state, the expert runs in a private copy of the simulation (its actions never
reach the agent). N pixels are sampled on the robot mask at frame 0, lifted with the depth image and
attached to the body seen at that pixel: p_b = R_b(0)ᵀ (X − x_b(0)). At each of T+1 uniformly spaced steps
k of the expert's remaining motion (until success, plus a few steps) the point is at
X(k) = R_b(k) p_b + x_b(k) and is projected; it is visible when the depth rendered at that step agrees
with its own depth to within a tolerance (it is neither occluded nor outside the image).
This is the "ground-truth flow" upper bound of the paper.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..flow import Flow
from .metaworld_env import expert
from .scene import Scene

SAMPLINGS = ("area", "balanced")


def sample_pixels(labels: np.ndarray, n: int, rng: np.random.Generator, sampling: str = "balanced") -> np.ndarray:
    """Indices of ``n`` pixels among candidates with region ``labels`` (e.g. body ids): uniformly
    (``"area"``) or with per-region shares ∝ √(pixel count) (``"balanced"``), each region sampled
    without replacement while it has pixels left."""
    if sampling == "area" or len(labels) == 0:
        return rng.choice(len(labels), n, replace=len(labels) < n)
    regions, counts = np.unique(labels, return_counts=True)
    share = np.sqrt(counts) / np.sqrt(counts).sum()
    quota = np.minimum(np.floor(share * n).astype(int), counts)
    order = np.argsort(-share)
    i = 0
    while quota.sum() < n and np.any(quota < counts):  # hand out the remainder to regions with room
        r = order[i % len(order)]
        if quota[r] < counts[r]:
            quota[r] += 1
        i += 1
    picks = [rng.choice(np.flatnonzero(labels == r), q, replace=False) for r, q in zip(regions, quota, strict=True)]
    out = np.concatenate(picks)
    if len(out) < n:  # fewer pixels than points: repeat some
        out = np.concatenate([out, rng.choice(out, n - len(out))])
    return rng.permutation(out)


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
        sampling: ``"area"`` samples mask pixels uniformly (big links get most points); ``"balanced"`` gives
            each visible robot body a share proportional to the square root of its pixel area, so the hand and
            the fingers (a few hundred pixels) get tens of points instead of a handful.
    """

    def __init__(self, scene: Scene, horizon: int = 8, n_points: int = 400, seed: int = 0,
                 overshoot_steps: int = 10, max_expert_steps: int = 500, depth_tolerance_m: float = 0.01,
                 sampling: str = "balanced"):
        if sampling not in SAMPLINGS:
            raise InvalidInputError(f"sampling must be one of {SAMPLINGS}, got {sampling!r}")
        self.sampling = sampling
        self.twin = Scene(scene.task.name, scene.seed, scene.camera_name, scene.width, scene.height,
                          render_with=scene)
        self.twin.env.max_path_length = np.iinfo(np.int32).max  # the twin may run past the agent's limit
        self.policy = expert(scene.task.policy_class)
        self.horizon, self.n_points = int(horizon), int(n_points)
        self.rng = np.random.default_rng(seed)
        self.overshoot_steps, self.max_expert_steps = int(overshoot_steps), int(max_expert_steps)
        self.depth_tolerance_m = float(depth_tolerance_m)
        self.last_expert_steps = 0

    def rollout(self, state: dict) -> list[dict]:
        """Physics states of the expert's motion from ``state``: [now, after step 1, ...]."""
        twin = self.twin
        twin.set_state(state)
        states, since_success = [twin.get_state()], None
        for _ in range(self.max_expert_steps):
            success, _ = twin.step(self.policy.get_action(twin.expert_observation()))
            states.append(twin.get_state())
            if success and since_success is None:
                since_success = 0
            if since_success is not None:
                since_success += 1
                if since_success > self.overshoot_steps:
                    break
        return states

    def __call__(self, scene: Scene) -> Flow:
        obs = scene.observe(rgb=False)
        cam = obs.camera
        v, u = np.nonzero(obs.robot_mask & np.isfinite(obs.depth) & (obs.depth > 0))
        if len(u) == 0:
            raise RuntimeError(f"the robot is not visible from camera {scene.camera_name!r}")
        pick = sample_pixels(obs.body[v, u], self.n_points, self.rng, self.sampling)
        u, v = u[pick], v[pick]
        uv0 = np.column_stack([u, v]).astype(float)
        X0 = cam.unproject(uv0, obs.depth[v, u])
        body = obs.body[v, u]
        d = scene.data
        R0, x0 = d.xmat[body].reshape(-1, 3, 3), d.xpos[body]
        p_body = np.einsum("nji,nj->ni", R0, X0 - x0)

        states = self.rollout(scene.get_state())
        self.last_expert_steps = len(states) - 1
        frames = np.round(np.linspace(0, len(states) - 1, self.horizon + 1)).astype(int)
        uv = np.empty((self.n_points, self.horizon + 1, 2))
        vis = np.empty((self.n_points, self.horizon + 1))
        twin = self.twin
        for k, f in enumerate(frames):
            twin.set_state(states[f])
            td = twin.data
            X = np.einsum("nij,nj->ni", td.xmat[body].reshape(-1, 3, 3), p_body) + td.xpos[body]
            uv[:, k], z = cam.project(X)
            depth = twin.render_depth()
            inside = cam.in_image(uv[:, k])
            seen = np.zeros(self.n_points, dtype=bool)
            pix = np.clip(np.round(uv[inside, k]).astype(int), 0, [cam.width - 1, cam.height - 1])
            seen[inside] = np.abs(depth[pix[:, 1], pix[:, 0]] - z[inside]) < self.depth_tolerance_m
            vis[:, k] = seen
        vis[:, 0] = 1.0  # sampled where the robot is seen
        return Flow(uv, vis, cam, obs.q, obs.depth, X0, scene.task.instruction)
