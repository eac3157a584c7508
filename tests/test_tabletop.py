"""Objects on a table found from depth alone, on a rendered table with a block and a sensor's noise."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt import Camera
from ecflow_opt.sim.depth_noise import DepthSensor
from ecflow_opt.synthetic import look_at
from ecflow_opt.tabletop import object_points, table_height

BLOCK_HALF_M, BLOCK_TOP_M, CAMERA_HEIGHT_M = 0.02, 0.04, 0.6


def _scene(block_xy=(0.05, -0.03)):
    """A top-down camera 0.6 m above a table (z = 0) with a 4 cm block on it: depth (exact), camera, footprint."""
    cam = Camera.from_fov(45.0, 320, 240, look_at(np.array([0.0, 0.0, CAMERA_HEIGHT_M]), np.zeros(3), up=(0, 1, 0)))
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    pix = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    on_top = cam.unproject(pix, np.full(len(pix), CAMERA_HEIGHT_M - BLOCK_TOP_M))  # where rays cross the top
    inside = np.all(np.abs(on_top[:, :2] - block_xy) <= BLOCK_HALF_M, axis=1)
    depth = np.where(inside, CAMERA_HEIGHT_M - BLOCK_TOP_M, CAMERA_HEIGHT_M).reshape(cam.height, cam.width)
    return depth, cam, inside.reshape(depth.shape)


@pytest.mark.parametrize("noisy", [False, True])
def test_the_block_is_found_and_its_centre_and_top_measured(noisy):
    depth, cam, footprint = _scene()
    if noisy:
        depth = DepthSensor(dropout=0.02).measure(depth, seed=0)
    robot = np.zeros_like(footprint)
    pix, points = object_points(depth, cam, robot, np.array([0.08, -0.03, 0.0]), radius_m=0.08)
    found = np.zeros_like(footprint)
    found[pix[:, 1].astype(int), pix[:, 0].astype(int)] = True
    # the block's one-pixel rim lies on the depth jump and is cut off: most of the rest is found
    assert (found & footprint).sum() / footprint.sum() > 0.7 and (found & ~footprint).sum() < 0.1 * footprint.sum()
    np.testing.assert_allclose(points[:, :2].mean(axis=0), [0.05, -0.03], atol=0.004)
    assert np.median(points[:, 2]) == pytest.approx(BLOCK_TOP_M, abs=0.004)


def test_nothing_is_found_far_from_the_block_or_on_the_robot():
    depth, cam, footprint = _scene()
    robot = np.zeros_like(footprint)
    assert len(object_points(depth, cam, robot, np.array([-0.3, 0.3, 0.0]), radius_m=0.05)[0]) == 0
    pix, _ = object_points(depth, cam, footprint, np.array([0.05, -0.03, 0.0]), radius_m=0.08)
    assert len(pix) == 0  # the block's pixels are the robot's here: not an object


def test_table_height_is_the_dominant_surface():
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(-1, 1, (5000, 2)), rng.normal(0.02, 0.001, 5000)])
    objects = np.column_stack([rng.uniform(-0.1, 0.1, (1500, 2)), rng.uniform(0.03, 0.3, 1500)])
    assert table_height(np.vstack([table, objects])) == pytest.approx(0.02, abs=0.002)


def test_missing_depth_pixels_do_not_pull_the_median():
    """A sensor's missing pixels (0) are no depth: the filtered depth of a flat surface with 30 % of its pixels
    missing stays the surface's depth, where a plain median filter would pull it towards the camera."""
    from ecflow_opt.tabletop import valid_median

    depth = np.full((40, 50), 1.5)
    depth[np.random.default_rng(0).random(depth.shape) < 0.3] = 0.0
    filtered = valid_median(depth, 5)
    assert np.allclose(filtered[filtered > 0], 1.5) and (filtered > 0).mean() > 0.95
    assert np.all(valid_median(np.zeros((10, 10)), 5) == 0.0)
