"""The predictor flow source: points on the robot mask, the predictor's flow with the observation attached."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.sim.predicted_flow import PredictedFlow, best_reproduced  # noqa: E402
from ecflow_opt.sim.scene import Scene  # noqa: E402
from ecflow_opt.solve import solve_horizon  # noqa: E402
from ecflow_opt.synthetic import synthetic_scene  # noqa: E402


class Recorder:
    """A stand-in predictor that keeps what it was asked and predicts no motion."""

    def predict(self, rgb, instruction, query_points, camera=None, q0=None, depth=None, seed=0, samples=1,
                combine="mean"):
        from ecflow_opt.learn.nearest import zero_motion_flow

        self.asked = (rgb, instruction, query_points, seed)
        self.samples = samples
        flow = zero_motion_flow(query_points, 8, camera, q0, depth)
        return flow if combine == "mean" else [flow] * samples


def test_queries_lie_on_the_robot_and_the_flow_carries_the_observation():
    rec = Recorder()
    with Scene("button-press", 3) as scene:
        source = PredictedFlow(rec, n_points=300, seed=2)
        flow = source(scene)
        rgb, instruction, q, seed = rec.asked
        obs = scene.observe(rgb=False)
        px = q.astype(int)
        assert rgb.shape == (240, 320, 3) and instruction == "press the button" and seed == 2
        assert np.all(obs.robot_mask[px[:, 1], px[:, 0]]) and len(q) == 300
        assert flow.camera is not None and flow.depth is not None and flow.q0.shape == (7,)
        source(scene)
        assert rec.asked[3] == 3  # a replan draws new noise
        assert rec.samples == 1
        PredictedFlow(rec, n_points=10, samples=4)(scene)
        assert rec.samples == 4
    flows = PredictedFlow(rec, n_points=10, samples=3, select="residual")(scene)
    assert len(flows) == 3 and all(f.gripper0 is not None for f in flows)
    with pytest.raises(InvalidInputError, match="select must be one of"):
        PredictedFlow(rec, select="best")


def test_the_best_reproduced_flow_is_the_one_the_robot_can_follow():
    """Of a flow the robot's kinematics reproduce and the same flow with its tracks scattered, the first is
    chosen whichever comes first; with no plan trusted, the first candidate."""
    scene = synthetic_scene("sawyer", horizon=4, n_points=200, noise_px=0.3, seed=1)
    rng = np.random.default_rng(0)
    scattered = scene.flow.uv.copy()
    scattered[:, 1:] += rng.normal(0, 3.0, scattered[:, 1:].shape)
    noisy = scene.flow.replace(uv=scattered)

    def solve(flow):
        return solve_horizon(flow, robot="sawyer", max_residual_px=50.0)

    for order in ([noisy, scene.flow], [scene.flow, noisy]):
        flow, sol = best_reproduced(order, solve)
        assert flow is scene.flow and sol.ok
    flow, sol = best_reproduced(scene.flow, solve)
    assert flow is scene.flow
    flow, sol = best_reproduced([noisy, scene.flow], lambda f: solve_horizon(f, robot="sawyer", max_residual_px=1e-6))
    assert flow is noisy and not sol.ok
