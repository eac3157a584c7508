"""The arm laid on a depth image (ecflow_opt.data.depth_fit): the Franka rendered at a known configuration."""

import numpy as np
import pytest

from ecflow_opt.camera import Camera
from ecflow_opt.data.depth_fit import MIN_PAIRS, align_to_depth, depth_pairs, sensor_points
from ecflow_opt.data.masks import kinematic_render
from ecflow_opt.gripper import finger_links
from ecflow_opt.kinematics import frame_poses
from ecflow_opt.synthetic import look_at

CAMERA = Camera.from_fov(60, 320, 240, look_at(np.array([1.6, 0.4, 0.9]), np.array([0.0, 0.0, 0.45])))


def arm_links(robot) -> np.ndarray:
    return np.setdiff1d(np.flatnonzero(robot.link_joints > 0), list(finger_links(robot)))


def scene_depth(robot, q: np.ndarray) -> np.ndarray:
    """The robot's depth at ``q`` in front of a wall 3 m away (what a sensor sees; no holes)."""
    depth = kinematic_render(robot, CAMERA, q, depth=True)[1]
    return np.where(np.isfinite(depth), depth, 3.0)


def hand_error(robot, q: np.ndarray, truth: np.ndarray) -> float:
    return float(np.linalg.norm(frame_poses(robot, q)[robot.eef_link][:3, 3]
                                - frame_poses(robot, truth)[robot.eef_link][:3, 3]))


def test_sensor_points_lie_on_the_depth_and_face_the_camera(franka):
    depth = scene_depth(franka, 0.5 * (franka.lower + franka.upper))
    P, n, usable = sensor_points(CAMERA, depth)
    z = (P - CAMERA.T_world_camera[:3, 3]) @ CAMERA.T_world_camera[:3, 2]
    np.testing.assert_allclose(z, depth, atol=1e-9)
    ray = P - CAMERA.T_world_camera[:3, 3]
    assert np.all(np.sum(n[usable] * ray[usable], axis=-1) < 0)
    wall = usable & (depth == 3.0)
    wall_normal = -CAMERA.T_world_camera[:3, 2]  # a wall at constant depth faces the camera's axis
    assert np.allclose(n[wall] @ wall_normal, 1.0, atol=1e-6)
    edge = np.abs(np.diff(depth, axis=1)) > 0.5
    assert not usable[:, :-1][edge].any()  # the robot's outline against the wall is a depth edge


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_perturbed_arm_returns_to_the_depth_it_was_rendered_at(franka, seed):
    rng = np.random.default_rng(seed)
    truth = np.clip(0.5 * (franka.lower + franka.upper) + rng.uniform(-0.4, 0.4, franka.n_dof), franka.lower,
                    franka.upper)
    start = np.clip(truth + rng.normal(0.0, 0.03, franka.n_dof), franka.lower, franka.upper)
    links = arm_links(franka)
    q = align_to_depth(franka, CAMERA, start, None, scene_depth(franka, truth), links)
    assert hand_error(franka, start, truth) > 0.005
    assert hand_error(franka, q, truth) < 0.1 * hand_error(franka, start, truth)
    assert np.all(q >= franka.lower) and np.all(q <= franka.upper)
    # at the truth it stays there: every pair already lies on its surface
    assert hand_error(franka, align_to_depth(franka, CAMERA, truth, None, scene_depth(franka, truth), links),
                      truth) < 1e-3


def test_what_the_sensor_does_not_see_leaves_the_arm_where_it_was(franka):
    q = 0.5 * (franka.lower + franka.upper)
    links = arm_links(franka)
    blind = np.full((CAMERA.height, CAMERA.width), np.nan)
    np.testing.assert_array_equal(align_to_depth(franka, CAMERA, q, None, blind, links), q)
    # a surface far behind the arm pairs with none of it: the gate keeps the scene out
    P, n, usable = sensor_points(CAMERA, np.full((CAMERA.height, CAMERA.width), 3.0))
    assert len(depth_pairs(franka, CAMERA, q, None, links, P, n, usable)[0]) < MIN_PAIRS
    np.testing.assert_array_equal(
        align_to_depth(franka, CAMERA, q, None, np.full((CAMERA.height, CAMERA.width), 3.0), links), q)
