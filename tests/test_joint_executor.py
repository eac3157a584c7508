"""Where the joint-level executor grasps, read off a plan's tool centre points."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from ecflow_opt.sim.plan_grasp import approach_direction, grasp_point  # noqa: E402


def test_a_grasp_under_the_first_closed_waypoint_when_the_hand_has_not_risen():
    # a long reach at one height (a door's lever): the last open waypoint is still 25 cm away
    tcps = np.array([[0.0, 0.0, 1.2], [0.0, 0.0, 1.1], [0.0, -0.25, 1.1], [0.05, -0.25, 1.15]])
    np.testing.assert_allclose(grasp_point(tcps, 1, 2), [0.0, -0.25, 1.1])


def test_a_grasp_under_the_last_open_waypoint_once_a_lift_is_under_way():
    # a pick: open above the cube, closed only when the cube is 8 cm up and moving over
    tcps = np.array([[0.3, 0.0, 1.0], [0.1, 0.0, 0.86], [0.1, 0.0, 0.83], [0.14, 0.0, 0.91]])
    np.testing.assert_allclose(grasp_point(tcps, 1, 3), [0.1, 0.0, 0.83])


def test_the_approach_runs_back_along_the_plan():
    point = np.array([0.0, -0.25, 1.1])
    path = np.array([[0.0, 0.1, 1.2], [0.0, 0.0, 1.1], [0.0, -0.24, 1.1]])  # the last one: 1 cm short
    np.testing.assert_allclose(approach_direction(path, point), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(approach_direction(path[-1:], point), [0.0, 0.0, 1.0])  # none far enough: up


def test_a_grasp_is_never_approached_from_below():
    point = np.array([0.0, -0.27, 0.94])
    under = np.array([[0.002, -0.272, 0.84], [0.0, -0.27, 0.93]])  # a hand rising 10 cm to the point: from above
    np.testing.assert_allclose(approach_direction(under, point), [0.0, 0.0, 1.0])
    slant = np.array([[0.1, -0.27, 0.90], [0.0, -0.27, 0.935]])  # mostly level, a little from below: levelled
    np.testing.assert_allclose(approach_direction(slant, point), [1.0, 0.0, 0.0])


def test_a_guarded_approach_speed_outside_0_1_is_refused():
    from ecflow_opt.errors import InvalidInputError
    from ecflow_opt.sim.joint_executor import JointExecutorConfig

    for bad in (0.0, 1.5):
        with pytest.raises(InvalidInputError, match="approach_scale"):
            JointExecutorConfig(approach_scale=bad)


def test_finger_thresholds_outside_0_1_are_refused_and_the_release_share_defaults_to_the_closing_one():
    from ecflow_opt.errors import InvalidInputError
    from ecflow_opt.sim.joint_executor import JointExecutorConfig

    for bad in ({"close_ratio": 1.0}, {"close_ratio": 0.0}, {"release_ratio": 0.0}, {"release_ratio": 1.2}):
        with pytest.raises(InvalidInputError, match="release_ratio"):
            JointExecutorConfig(**bad)
    assert JointExecutorConfig(close_ratio=0.9).release_share == pytest.approx(0.1)
    assert JointExecutorConfig(close_ratio=0.9, release_ratio=0.2).release_share == 0.2


def test_a_plan_refused_for_late_residuals_keeps_the_frames_before_them():
    """A flow that is the arm's rigid motion for 4 frames and scatters after: the horizon's solve is refused for
    its residual, :func:`trusted_frames` keeps frames 1..4 (those before the first frame over the bound), and the
    truncated flow solves within it; a trusted solve, or one that fails at frame 1, keeps nothing."""
    from ecflow_opt.sim.joint_executor import trusted_frames
    from ecflow_opt.solve import solve_horizon
    from ecflow_opt.synthetic import synthetic_scene

    scene = synthetic_scene("franka", horizon=8, n_points=200, noise_px=0.3, seed=3)
    flow = scene.flow
    uv = flow.uv.copy()
    rng = np.random.default_rng(0)
    uv[:, 5:] += rng.normal(0.0, 25.0, uv[:, 5:].shape)  # frames 5..8: no rigid motion explains them
    sol = solve_horizon(flow.replace(uv=uv), robot="franka")
    assert not sol.ok and sol.status.startswith("untrustworthy: residual")
    keep = trusted_frames(sol)
    assert keep == 4
    assert solve_horizon(flow.replace(uv=uv).truncated(keep), robot="franka").ok
    assert trusted_frames(solve_horizon(flow, robot="franka")) is None
    uv[:, 1:] = flow.uv[:, 1:] + rng.normal(0.0, 25.0, uv[:, 1:].shape)
    assert trusted_frames(solve_horizon(flow.replace(uv=uv), robot="franka")) is None


@pytest.mark.slow
def test_a_plan_descending_onto_a_point_and_closing_there_is_read_as_a_grasp_at_it_from_above():
    """Waypoints whose tool centre point comes straight down 12 cm onto a point and closes there: the grasp
    estimate is that point, its way in straight up, its hand the one of the last open waypoint."""
    from ecflow_opt.ik import solve_ik
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.sim.plan_grasp import grasp_estimate
    from ecflow_opt.sim.robosuite_experts import TCP_FRAME
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    with RobosuiteScene("Lift", seed=0) as scene:
        robot, q = scene.robot, scene.observe(rgb=False).q
    start = frame_poses(robot, q, [TCP_FRAME])[0]
    waypoints = [q]
    for dz in (-0.04, -0.08, -0.12, -0.12, -0.02):  # down, down, at the point, closed there, lifted
        T = start.copy()
        T[2, 3] += dz
        waypoints.append(solve_ik(robot, T, waypoints[-1], TCP_FRAME, max_iter=300)[0])
    waypoints = np.array(waypoints)
    closed = np.array([0, 0, 0, 0, 1, 1], dtype=bool)
    w, point, way_in, hand = grasp_estimate(robot, waypoints, closed, np.ones(6, dtype=bool))
    tcps = frame_poses(robot, waypoints, [TCP_FRAME])[:, 0]
    assert w == 4
    np.testing.assert_allclose(point, start[:3, 3] + [0.0, 0.0, -0.12], atol=1e-3)
    np.testing.assert_allclose(way_in, [0.0, 0.0, 1.0], atol=1e-2)
    np.testing.assert_allclose(hand, tcps[3, :3, :3], atol=1e-9)
