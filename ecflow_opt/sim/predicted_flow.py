"""A flow source for the executor from a predictor: query points on the robot mask, the predictor's flow.

``PredictedFlow(predictor)(scene) -> Flow`` renders the current image, samples N points on the robot's mask
(spread over its bodies, with valid depth), and asks ``predictor.predict(rgb, instruction, points, camera, q0,
depth)``: a :class:`~ecflow_opt.learn.FlowPredictor`, or a baseline with the same interface
(:class:`~ecflow_opt.learn.nearest.NearestDemoFlow`). The mask and depth are the scene's perception: the
simulator's segmentation and depth buffer (``ideal``), or the robot's kinematic silhouette and a depth sensor
model (``realistic``, what a real robot has; the paper uses SAM for the mask).
"""

from __future__ import annotations

import numpy as np

from ..data.sampling import sample_points
from ..errors import InvalidInputError
from ..flow import Flow
from .scene import Scene


class PredictedFlow:
    """Callable flow source (see the module docstring).

    Args:
        predictor: anything with ``predict(rgb, instruction, query_points, camera=, q0=, depth=, seed=)``.
        n_points: N. spread: ``"links"`` or ``"uniform"``. seed: seeds the points and the sampling noise
            (incremented at every call, so a replan draws afresh). samples: the predictor's ``samples``
            (the mean of this many draws).
    """

    def __init__(self, predictor, n_points: int = 400, spread: str = "links", seed: int = 0, samples: int = 1):
        self.predictor, self.n_points, self.spread, self.samples = predictor, int(n_points), spread, int(samples)
        self.rng = np.random.default_rng(seed)
        self.seed = int(seed)
        self.calls = 0

    def __call__(self, scene: Scene) -> Flow:
        obs = scene.observe(rgb=True)
        mask = obs.robot_mask & np.isfinite(obs.depth) & (obs.depth > 0)
        if not mask.any():
            raise InvalidInputError(f"the robot is not visible from camera {scene.camera_name!r}")
        q = sample_points(mask, self.n_points, self.rng, obs.labels, self.spread)
        flow = self.predictor.predict(obs.rgb, scene.task.instruction, q, camera=obs.camera, q0=obs.q,
                                      depth=obs.depth, seed=self.seed + self.calls, samples=self.samples)
        self.calls += 1
        return flow.replace(gripper0=scene.gripper_joints())  # proprioception, where the fingers stand
