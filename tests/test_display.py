"""Pictures right side up: a camera hanging upside down is recognised, and images and pixels turn together."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt import Camera
from ecflow_opt.display import is_upside_down, upright_image, upright_uv
from ecflow_opt.synthetic import look_at

TURN = np.diag([-1.0, -1.0, 1.0, 1.0])  # 180° about the optical axis


def _cameras(width=64, height=48):
    upright = Camera.from_fov(50.0, width, height, look_at(np.array([1.2, 0.4, 1.0]), np.zeros(3)))
    hanging = Camera(upright.K, upright.T_world_camera @ TURN, width, height)
    return upright, hanging


def test_upside_down_is_recognised():
    upright, hanging = _cameras()
    assert not is_upside_down(upright) and is_upside_down(hanging)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000))
def test_turned_pixels_are_what_the_upright_camera_sees(seed):
    upright, hanging = _cameras()
    X = np.random.default_rng(seed).uniform(-0.3, 0.3, (10, 3))
    np.testing.assert_allclose(upright_uv(hanging.project(X)[0], hanging), upright.project(X)[0], atol=1e-9)
    np.testing.assert_array_equal(upright_uv(upright.project(X)[0], upright), upright.project(X)[0])


def test_image_and_pixels_turn_together():
    _, hanging = _cameras()
    image = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    turned = upright_image(image, hanging)
    for u, v in [(0, 0), (5, 7), (63, 47), (30, 11)]:
        u2, v2 = upright_uv(np.array([u, v], float), hanging).astype(int)
        np.testing.assert_array_equal(turned[v2, u2], image[v, u])
    assert upright_image(image, None) is image


def test_meta_world_corner_renders_turn_right_side_up(tmp_path):
    pytest.importorskip("metaworld")
    import imageio.v3 as iio

    from ecflow_opt.sim.recorder import Recorder
    from ecflow_opt.sim.scene import Scene

    with Scene("door-open", seed=0, width=160, height=120) as scene:
        cam = scene.camera()
        assert is_upside_down(cam)
        hand = scene.hand_position()
        below, above = upright_uv(cam.project(np.stack([hand, hand + [0.0, 0.0, 0.2]]))[0], cam)
        assert above[1] < below[1] - 5  # in the picture, higher in the world is higher on the screen
        recorder = Recorder(scene)

        class NoPlan:
            first_flow = None

        paths = recorder.save(tmp_path, "door", NoPlan(), video_format="gif")
    shown = np.asarray(iio.imread(paths["video"], index=0))[..., :3].astype(float)
    raw = recorder.frames[0].astype(float)
    assert np.abs(shown - raw[::-1, ::-1]).mean() < np.abs(shown - raw).mean() / 3
