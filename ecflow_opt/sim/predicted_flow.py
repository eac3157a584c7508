"""A flow source for the executor from a predictor: query points on the robot mask, the predictor's flow.

``PredictedFlow(predictor)(scene) -> Flow`` renders the current image, samples N points on the robot's mask
(spread over its bodies, with valid depth), and asks ``predictor.predict(rgb, instruction, points, camera, q0,
depth)``: a :class:`~ecflow_opt.learn.FlowPredictor`, or a baseline with the same interface
(:class:`~ecflow_opt.learn.nearest.NearestDemoFlow`). The mask and depth are the scene's perception: the
simulator's segmentation and depth buffer (``ideal``), or the robot's kinematic silhouette and a depth sensor
model (``realistic``, what a real robot has; the paper uses SAM for the mask).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..data.sampling import sample_points
from ..errors import InvalidInputError
from ..flow import Flow
from ..solution import Solution
from .scene import Scene

SELECT = ("mean", "residual")  # of several sampled flows: plan on their mean, or on the best reproduced one


class PredictedFlow:
    """Callable flow source (see the module docstring).

    Args:
        predictor: anything with ``predict(rgb, instruction, query_points, camera=, q0=, depth=, seed=)``.
        n_points: N. spread: ``"links"`` or ``"uniform"``. seed: seeds the points and the sampling noise
            (incremented at every call, so a replan draws afresh). samples: the predictor's ``samples``
            (this many draws). select: ``"mean"`` (one flow, the draws' mean) or ``"residual"`` (the list of
            draws, for the executor to choose from: :func:`best_reproduced`).
    """

    def __init__(self, predictor, n_points: int = 400, spread: str = "links", seed: int = 0, samples: int = 1,
                 select: str = "mean"):
        if select not in SELECT:
            raise InvalidInputError(f"select must be one of {SELECT}, got {select!r}")
        self.predictor, self.n_points, self.spread, self.samples = predictor, int(n_points), spread, int(samples)
        self.select = select
        self.rng = np.random.default_rng(seed)
        self.seed = int(seed)
        self.calls = 0

    def __call__(self, scene: Scene) -> Flow | list[Flow]:
        obs = scene.observe(rgb=True)
        mask = obs.robot_mask & np.isfinite(obs.depth) & (obs.depth > 0)
        if not mask.any():
            raise InvalidInputError(f"the robot is not visible from camera {scene.camera_name!r}")
        q = sample_points(mask, self.n_points, self.rng, obs.labels, self.spread)
        each = {"combine": "each"} if self.select == "residual" else {}
        flow = self.predictor.predict(obs.rgb, scene.task.instruction, q, camera=obs.camera, q0=obs.q,
                                      depth=obs.depth, seed=self.seed + self.calls, samples=self.samples, **each)
        self.calls += 1
        gripper0 = scene.gripper_joints()  # proprioception, where the fingers stand
        return [f.replace(gripper0=gripper0) for f in flow] if each else flow.replace(gripper0=gripper0)


def best_reproduced(flows: Flow | list[Flow], solve: Callable[[Flow], Solution]) -> tuple[Flow, Solution]:
    """The flow of ``flows`` (one, or candidates) whose ``solve`` is trusted with the lowest mean residual
    (pixels): the one the robot's own kinematics reproduce best; with none trusted, the first. Returns it
    and its solution."""
    solved = [(flow, solve(flow)) for flow in ([flows] if isinstance(flows, Flow) else flows)]
    return min(solved, key=lambda fs: (not fs[1].ok, float(np.nanmean(fs[1].residual_px)) if fs[1].ok else 0.0))
