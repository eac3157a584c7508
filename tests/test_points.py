"""Filtering, lifting and assigning points, each on its own, against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt import Camera, Flow, InvalidInputError, PointFilter
from ecflow_opt.points import NO_LINK, assign_points, filter_points, lift_points, link_coordinates
from ecflow_opt.synthetic import look_at, synthetic_scene


def _camera(width: int = 64, height: int = 48) -> Camera:
    return Camera.from_fov(60.0, width, height, look_at(np.array([1.5, 0.0, 1.0]), np.zeros(3)))


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_lift_points_inverts_projection_through_the_depth_image(seed):
    rng = np.random.default_rng(seed)
    cam = _camera()
    uv = np.column_stack([rng.integers(0, cam.width, 20), rng.integers(0, cam.height, 20)]).astype(float)
    depth = rng.uniform(0.5, 3.0, (cam.height, cam.width))
    flow = Flow(np.repeat(uv[:, None], 2, axis=1), np.ones((20, 2)))
    X = lift_points(flow, cam, depth, None)
    back, z = cam.project(X)
    np.testing.assert_allclose(back, uv, atol=1e-9)
    np.testing.assert_allclose(z, depth[uv[:, 1].astype(int), uv[:, 0].astype(int)], rtol=1e-12)


def test_lift_points_marks_invalid_depth_and_prefers_given_points():
    cam = _camera()
    uv = np.array([[3.0, 4.0], [10.0, 7.0], [200.0, 5.0]])  # the last is outside the image
    depth = np.ones((cam.height, cam.width))
    depth[7, 10] = np.nan
    flow = Flow(np.repeat(uv[:, None], 2, axis=1), np.ones((3, 2)))
    X = lift_points(flow, cam, depth, None)
    assert np.all(np.isfinite(X[0])) and np.all(np.isnan(X[1:]))
    given_points = np.arange(9.0).reshape(3, 3)
    np.testing.assert_array_equal(lift_points(flow, cam, None, given_points), given_points)
    with pytest.raises(InvalidInputError, match="depth"):
        lift_points(flow, cam, None, None)


def test_filter_points_removes_each_criterion_and_counts_it():
    cam = _camera()
    T1 = 4
    uv = np.tile(np.array([[20.0, 20.0]]), (5, T1, 1))
    uv[:, :, 0] += np.arange(T1)[None, :] * 2.0  # every point moves 2 px per frame ...
    uv[1] = uv[1, :1]  # ... but point 1 stays put
    vis = np.ones((5, T1))
    vis[2, 0] = 0.2  # point 2 unseen at frame 0
    vis[3, 1:] = 0.4  # point 3 seen at frame 0 only: no consistent pair
    X = cam.unproject(uv[:, 0], np.full(5, 2.0))
    X[4] = cam.unproject(uv[4, 0], np.array(30.0))  # point 4 beyond depth_range
    kept, removed = filter_points(Flow(uv, vis), cam, X, PointFilter())
    assert kept.tolist() == [True, False, False, False, False]
    assert removed == {"not_visible": 2, "static": 1, "invalid_depth": 1}
    kept_off, removed_off = filter_points(Flow(uv, vis), cam, X, PointFilter.off())
    assert kept_off.all() and removed_off == {"invalid_depth": 0}
    strict = PointFilter(min_motion_px=10.0)
    assert not filter_points(Flow(uv, vis), cam, X, strict)[0][0]  # 6 px of motion is below 10


@pytest.mark.parametrize("rule", ["box_3d", "image_box"])
def test_assign_points_finds_the_links_the_points_were_sampled_on(franka, rule):
    scene = synthetic_scene(franka, noise_px=0.0, seed=0)
    flow = scene.flow
    link_of = assign_points(franka, flow.camera, scene.q_true[0], flow.uv[:, 0], flow.points_3d, rule)
    assigned = link_of != NO_LINK
    # points on links fixed to the same joint (hand, fingers) may go to either: compare joints
    joints = franka.link_joints
    agree = joints[link_of[assigned]] == joints[scene.link_true[assigned]]
    if rule == "box_3d":
        assert assigned.mean() > 0.97 and agree.mean() > 0.99
    else:  # the paper's rule drops every point inside two projected boxes
        assert assigned.mean() > 0.2 and agree.mean() > 0.98
    with pytest.raises(InvalidInputError, match="assignment rule"):
        assign_points(franka, flow.camera, scene.q_true[0], flow.uv[:, 0], flow.points_3d, "nearest")


@pytest.mark.parametrize("robot_name", ["franka", "sawyer"])
def test_box_3d_follows_its_rule_point_by_point(robot_name, request):
    """Against the rule written out per point: inside no box -> no link; boxes on one joint only -> the
    smallest of them; boxes on several joints -> one of those links or none (the surface decides)."""
    from ecflow_opt.kinematics import frame_poses

    robot = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(5)
    q0 = robot.random_configuration(rng)
    poses = frame_poses(robot, q0)
    X = np.concatenate([poses[:, :3, 3][rng.integers(0, len(poses), 600)] + rng.normal(0.0, 0.08, (600, 3)),
                        np.full((3, 3), np.nan)])
    link_of = assign_points(robot, _camera(), q0, np.zeros((len(X), 2)), X, "box_3d", margin_m=0.01)
    lower, upper = robot.link_boxes
    volume, centre, half = np.prod(upper - lower, axis=1), (upper + lower) / 2, (upper - lower) / 2 + 0.01
    cases = {"none": 0, "one joint": 0, "several joints": 0}
    for x, got in zip(X, link_of, strict=True):
        inside = [j for j, T in enumerate(poses) if np.all(np.abs(T[:3, :3].T @ (x - T[:3, 3]) - centre[j]) <= half[j])]
        joints = {int(robot.link_joints[j]) for j in inside}
        if not inside:
            cases["none"] += 1
            assert got == NO_LINK
        elif len(joints) == 1:
            cases["one joint"] += 1
            assert got == inside[int(np.argmin(volume[inside]))]
        else:
            cases["several joints"] += 1
            assert got == NO_LINK or got in inside
    assert min(cases.values()) >= 10, cases  # every branch of the rule is exercised


def test_assign_points_drops_background(franka):
    scene = synthetic_scene(franka, noise_px=0.0, seed=1)
    far = scene.flow.points_3d[:5] + np.array([0.0, 0.0, 5.0])  # 5 m above the robot
    link_of = assign_points(franka, scene.flow.camera, scene.q_true[0], scene.flow.uv[:5, 0], far)
    assert np.all(link_of == NO_LINK)


def test_link_coordinates_round_trip(franka):
    scene = synthetic_scene(franka, noise_px=0.0, seed=2)
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.points import link_points_to_world

    p = link_coordinates(franka, scene.q_true[0], scene.flow.points_3d, scene.link_true)
    back = link_points_to_world(frame_poses(franka, scene.q_true[0]), scene.link_true, p)
    np.testing.assert_allclose(back, scene.flow.points_3d, atol=1e-12)


def test_assign_points_holds_the_fingers_where_proprioception_says(franka):
    """Points on the fingers of a half-closed gripper are given to the fingers only when the boxes are placed at
    the measured opening: at the reference (open) opening they fall in the hand's box or nowhere."""
    from ecflow_opt.gripper import closing_directions, finger_links
    from ecflow_opt.kinematics import link_poses

    grip = franka.gripper
    g0 = grip.reference + closing_directions(franka) * 0.02  # each finger 2 cm toward closed
    q0 = 0.5 * (franka.lower + franka.upper)
    poses = link_poses(franka, q0, g0)
    fingers = list(finger_links(franka))
    X = np.vstack([franka.links[j].surface_points @ poses[j, :3, :3].T + poses[j, :3, 3] for j in fingers])
    truth = np.repeat(fingers, [len(franka.links[j].surface_points) for j in fingers])
    tip = poses[fingers[0], :3, 3]
    cam = Camera.from_fov(60.0, 320, 240, look_at(tip + np.array([0.6, 0.0, 0.3]), tip))
    uv = cam.project(X)[0]
    measured = assign_points(franka, cam, q0, uv, X, gripper=g0)
    assert np.mean(measured == truth) > 0.95
    assert np.mean(assign_points(franka, cam, q0, uv, X) == truth) < 0.8
