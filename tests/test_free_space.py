"""The free-space term: the surfaces a depth image shows, the hinge's bounds, and the solve held in front of a
wall that the flow's motion passes through."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.free_space import free_space_limits, surface_depth
from ecflow_opt.kinematics import frame_poses
from ecflow_opt.solve import solve_horizon
from ecflow_opt.synthetic import synthetic_scene


def test_surface_drops_the_robot_its_border_and_holes():
    depth = np.full((20, 30), 1.5)
    depth[0, 0] = 0.0  # the sensor saw nothing
    mask = np.zeros((20, 30), dtype=bool)
    mask[10, 10] = True
    surface = surface_depth(depth, mask, border_px=2)
    assert np.isnan(surface[0, 0]) and np.isnan(surface[10, 10]) and np.isnan(surface[12, 10])
    assert surface[13, 10] == 1.5 and np.isfinite(surface).sum() == 600 - 1 - 13
    with pytest.raises(InvalidInputError):
        surface_depth(depth, mask[:, :5])


def test_limits_are_infinite_where_nothing_is_known(franka):
    camera = synthetic_scene(franka, horizon=1, n_points=4, seed=0).flow.camera
    surface = np.full((camera.height, camera.width), 2.0)
    surface[:, : camera.width // 2] = np.nan
    uv = np.array([[[camera.width * 0.75, 10.0], [camera.width * 0.25, 10.0], [-50.0, 10.0],
                    [camera.width * 0.75, 20.0]]])
    w = np.array([[0.25, 0.25, 0.25, 0.0]])
    zmax, k = free_space_limits(surface, camera, uv, w, margin_m=0.03, weight=2.0)
    np.testing.assert_allclose(zmax[0], [2.03, np.inf, np.inf, np.inf])
    np.testing.assert_allclose(k[0], [2.0 * 0.25 * (camera.K[0, 0] / 2.0) ** 2, 0.0, 0.0, 0.0])


def _camera_depths(scene, q: np.ndarray) -> np.ndarray:
    """The flow's points' camera-frame depths (T, N) along the joint path q (T, n), carried rigidly by their
    true links from frame 0."""
    robot, flow = scene.robot, scene.flow
    pose0 = frame_poses(robot, scene.q_true[0])[scene.link_true]
    local = np.einsum("nji,nj->ni", pose0[:, :3, :3], flow.points_3d - pose0[:, :3, 3])
    out = []
    for qt in q:
        pose = frame_poses(robot, qt)[scene.link_true]
        world = np.einsum("nij,nj->ni", pose[:, :3, :3], local) + pose[:, :3, 3]
        out.append(flow.camera.world_to_camera(world)[:, 2])
    return np.array(out)


@pytest.mark.parametrize("seed", [1, 2])
def test_solve_is_held_in_front_of_a_wall(franka, seed):
    """A wall the true motion passes through (at the 70th percentile of its depths): with free space the
    visible points' mean depth past it falls to a tenth of the plain solve's, and their worst to a fifth; a
    wall far behind changes nothing."""
    scene = synthetic_scene(franka, horizon=6, n_points=200, noise_px=0.0, seed=seed)
    cam = scene.flow.camera
    wall = float(np.percentile(_camera_depths(scene, scene.q_true[1:]), 70))
    plain = solve_horizon(scene.flow, franka)
    held = solve_horizon(scene.flow, franka, free_space=np.full((cam.height, cam.width), wall),
                         free_space_margin_m=0.0)
    far = solve_horizon(scene.flow, franka, free_space=np.full((cam.height, cam.width), wall + 10.0))
    seen = scene.flow.visible[:, 1:].T > 0.5

    def excess(q):
        return np.maximum(_camera_depths(scene, q[1:]) - wall, 0.0)[seen]

    before, after = excess(plain.waypoints), excess(held.waypoints)
    assert before.max() > 0.1
    assert after.mean() < 0.1 * before.mean() and after.max() < 0.2 * before.max()
    np.testing.assert_allclose(far.waypoints, plain.waypoints, atol=1e-9)


def test_free_space_is_refused_where_no_term_reads_it(franka):
    flow = synthetic_scene(franka, horizon=2, n_points=50, seed=0).flow
    surface = np.ones((flow.camera.height, flow.camera.width))
    with pytest.raises(InvalidInputError, match="mode 'full' only"):
        solve_horizon(flow, franka, mode="eef", free_space=surface)
    with pytest.raises(InvalidInputError, match="structured"):
        solve_horizon(flow, franka, free_space=surface, backend="symbolic")
    with pytest.raises(InvalidInputError, match="shape"):
        solve_horizon(flow, franka, free_space=surface[:5])
