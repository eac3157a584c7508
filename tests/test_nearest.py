"""Baselines: replaying the nearest training demo's flow, and zero motion."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.learn.nearest import NearestDemoFlow, zero_motion_flow


def test_replaying_a_demo_at_its_own_points_gives_its_flow(toy_flow_dataset):
    nearest = NearestDemoFlow(toy_flow_dataset, horizon=4)
    ep = toy_flow_dataset.load("down")
    frames = np.round(np.linspace(0, ep.n_frames - 1, 5)).astype(int)
    flow = nearest.predict(ep.frames[0], "push down", ep.tracks[:, 0, :2])
    assert nearest.last_demo == "down"
    np.testing.assert_allclose(flow.uv, ep.tracks[:, frames, :2], atol=1e-5)
    shifted = nearest.predict(ep.frames[0], "push down", ep.tracks[:5, 0, :2] + 0.3)  # moves like its neighbour
    np.testing.assert_allclose(shifted.uv - shifted.uv[:, :1], flow.uv[:5] - flow.uv[:5, :1], atol=1e-5)
    big = np.repeat(np.repeat(ep.frames[0], 2, axis=0), 2, axis=1)  # another resolution: pixels scale
    np.testing.assert_allclose(nearest.predict(big, "push down", ep.tracks[:3, 0, :2] * 2).uv[:, -1],
                               ep.tracks[:3, frames[-1], :2] * 2, atol=1e-4)
    with pytest.raises(InvalidInputError, match="no training demo"):
        nearest.predict(ep.frames[0], "fly away", ep.tracks[:, 0, :2])


def test_the_nearest_demo_is_chosen_by_the_first_image(toy_flow_dataset):
    ep = toy_flow_dataset.load("right")
    # both demos carry the same instruction here: the image decides
    nearest = NearestDemoFlow(toy_flow_dataset, horizon=4)
    for d in nearest.demos:
        object.__setattr__(d, "instruction", "push")
    nearest.predict(ep.frames[0], "push", ep.tracks[:3, 0, :2])
    assert nearest.last_demo == "right"


def test_the_nearest_demo_is_one_of_the_same_camera(toy_flow_dataset):
    """The calibrated camera picks the demos before the image does: a demo of another viewpoint never serves."""
    from ecflow_opt.camera import Camera

    ep = toy_flow_dataset.load("right")
    nearest = NearestDemoFlow(toy_flow_dataset, horizon=4)
    cameras = {}
    for i, d in enumerate(nearest.demos):
        T = np.eye(4)
        T[:3, 3] = [0.0, 0.5 * i, 1.0]
        cameras[d.name] = Camera.from_fov(45.0, 64, 48, T)
        object.__setattr__(d, "instruction", "push")
        object.__setattr__(d, "camera", cameras[d.name])
    nearest.predict(ep.frames[0], "push", ep.tracks[:3, 0, :2], camera=cameras["down"])
    assert nearest.last_demo == "down"  # although the image is "right"'s
    nearest.predict(ep.frames[0], "push", ep.tracks[:3, 0, :2], camera=cameras["right"])
    assert nearest.last_demo == "right"


def test_zero_motion():
    q = np.array([[1.0, 2.0], [3.0, 4.0]])
    flow = zero_motion_flow(q, 3)
    assert flow.uv.shape == (2, 4, 2) and np.all(flow.uv == q[:, None]) and np.all(flow.visible == 1)


def test_the_yardstick_loads_without_torch_and_the_package_still_exports_the_model():
    """The nearest-demo rows' workers stay off torch (about 180 MB each); FlowPredictor and train load on use."""
    import subprocess
    import sys

    probe = ("import sys, ecflow_opt.learn.nearest, ecflow_opt.eval.flow_sources\n"
             "assert 'torch' not in sys.modules, 'torch was imported'\n"
             "from ecflow_opt.learn import FlowPredictor, train\n"
             "assert callable(train) and train.__module__ == 'ecflow_opt.learn.train', train\n"
             "assert FlowPredictor.__name__ == 'FlowPredictor'\n")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
