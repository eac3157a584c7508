"""The predictor flow source: points on the robot mask, the predictor's flow with the observation attached."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.sim.predicted_flow import PredictedFlow  # noqa: E402
from ecflow_opt.sim.scene import Scene  # noqa: E402


class Recorder:
    """A stand-in predictor that keeps what it was asked and predicts no motion."""

    def predict(self, rgb, instruction, query_points, camera=None, q0=None, depth=None, seed=0, samples=1):
        from ecflow_opt.learn.nearest import zero_motion_flow

        self.asked = (rgb, instruction, query_points, seed)
        self.samples = samples
        return zero_motion_flow(query_points, 8, camera, q0, depth)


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
