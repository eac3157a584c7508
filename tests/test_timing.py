"""Time parameterisation: limits on dense samples, rest at both ends, waypoints hit; Ruckig transitions."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ecflow_opt import InvalidInputError, frame_poses
from ecflow_opt.timing import JointTrajectory, _SplinePath, time_parameterize, transition

TOL = 1e-6  # relative


def _random_waypoints(robot, seed: int, m: int, step: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q0 = robot.random_configuration(rng, margin=0.1)
    W = q0 + np.vstack([np.zeros(robot.n_dof), np.cumsum(rng.uniform(-step, step, (m - 1, robot.n_dof)), axis=0)])
    return np.clip(W, robot.lower, robot.upper)


def _check_trajectory(robot, traj: JointTrajectory, W: np.ndarray, vscale=1.0, ascale=1.0) -> None:
    t = np.arange(0.0, traj.duration, 1e-3)  # 1 kHz
    q, qd, qdd = traj.sample(np.append(t, traj.duration))
    assert np.all(np.abs(qd) <= vscale * robot.velocity_limit * (1 + TOL))
    assert np.all(np.abs(qdd) <= ascale * robot.acceleration_limit * (1 + TOL))
    assert np.all(q >= robot.lower - 1e-12) and np.all(q <= robot.upper + 1e-12)
    np.testing.assert_allclose(qd[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(qd[-1], 0.0, atol=1e-9)
    q_wp, _, _ = traj.sample(traj.waypoint_times)
    assert np.abs(q_wp - W).max() < 1e-6
    assert np.all(np.diff(traj.waypoint_times) >= 0)


@pytest.mark.parametrize("name", ["franka", "sawyer"])
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), m=st.integers(2, 12), step=st.floats(0.01, 0.5),
       vscale=st.sampled_from([1.0, 0.5]), ascale=st.sampled_from([1.0, 0.3]))
def test_limits_rest_and_waypoints(name, seed, m, step, vscale, ascale, request):
    robot = request.getfixturevalue(name)
    W = _random_waypoints(robot, seed, m, step)
    traj = time_parameterize(W, robot, velocity_scale=vscale, acceleration_scale=ascale)
    _check_trajectory(robot, traj, W, vscale, ascale)


def test_the_path_between_waypoints_near_a_limit_stays_inside(franka):
    # found by an unseeded hypothesis run: a waypoint on joint 1's upper limit, the cubic spline overshot it by
    # 1.2e-5 rad between samples of the old dense check
    W = _random_waypoints(franka, 9, 8, 0.375)
    _check_trajectory(franka, time_parameterize(W, franka), W)


@pytest.mark.parametrize("name", ["franka", "sawyer"])
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10_000), m=st.integers(3, 10), step=st.floats(0.3, 1.0))
def test_waypoints_on_the_limits_never_leave_them(name, seed, m, step, request):
    robot = request.getfixturevalue(name)
    W = _random_waypoints(robot, seed, m, step)  # large steps: many waypoints clipped onto a limit
    _check_trajectory(robot, time_parameterize(W, robot), W)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), m=st.integers(2, 10), shape_preserving=st.booleans())
def test_the_path_extent_is_exact(seed, m, shape_preserving):
    rng = np.random.default_rng(seed)
    W = rng.uniform(-1.0, 1.0, (m, 3))
    ss = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 1.0, m - 1))])
    path = _SplinePath(ss, W, shape_preserving)
    q = path(np.linspace(0.0, ss[-1], 200_001))
    low, high = path.extent()
    assert np.all(low <= q.min(axis=0) + 1e-12) and np.all(high >= q.max(axis=0) - 1e-12)
    np.testing.assert_allclose(low, q.min(axis=0), atol=1e-8)
    np.testing.assert_allclose(high, q.max(axis=0), atol=1e-8)


def test_duplicate_and_zero_length_paths(franka, rng):
    q0 = franka.random_configuration(rng, margin=0.2)
    still = time_parameterize(np.vstack([q0, q0, q0]), franka)
    assert still.duration == 0.0
    q, qd, qdd = still.sample(0.5)
    np.testing.assert_allclose(q, q0) and np.testing.assert_allclose(qd, 0.0)
    W = np.vstack([q0, q0, q0 + 0.1, q0 + 0.1, q0 + 0.2])
    traj = time_parameterize(W, franka)
    _check_trajectory(franka, traj, W)
    assert traj.waypoint_times[0] == traj.waypoint_times[1] and traj.waypoint_times[2] == traj.waypoint_times[3]


def test_bad_waypoints_raise(franka, rng):
    q0 = franka.random_configuration(rng, margin=0.2)
    with pytest.raises(InvalidInputError, match="at least 2"):
        time_parameterize(q0[None], franka)
    with pytest.raises(InvalidInputError, match="shape"):
        time_parameterize(np.zeros((3, 6)), franka)
    with pytest.raises(InvalidInputError, match="NaN"):
        time_parameterize(np.vstack([q0, np.full(7, np.nan)]), franka)
    beyond = q0.copy()
    beyond[3] = franka.upper[3] + 0.1
    with pytest.raises(InvalidInputError, match="panda_joint4"):
        time_parameterize(np.vstack([q0, beyond]), franka)
    with pytest.raises(InvalidInputError, match="velocity_scale"):
        time_parameterize(np.vstack([q0, q0 + 0.1]), franka, velocity_scale=1.5)


@pytest.mark.parametrize("name", ["franka", "sawyer"])
def test_ruckig_transition_from_a_moving_state(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(1)
    for seed in range(5):
        W = _random_waypoints(robot, seed, 6, 0.2)
        plan = time_parameterize(W, robot)
        q = np.clip(W[0] + rng.uniform(-0.05, 0.05, robot.n_dof), robot.lower, robot.upper)
        qd = rng.uniform(-0.5, 0.5, robot.n_dof) * robot.velocity_limit
        qdd = rng.uniform(-0.5, 0.5, robot.n_dof) * robot.acceleration_limit
        traj = transition(q, qd, qdd, plan, robot)
        move = traj.segments[0].duration
        s0 = traj.sample(0.0)
        for got, want in zip(s0, (q, qd, qdd), strict=True):
            np.testing.assert_allclose(got, want, atol=1e-9)
        # continuous at the junction with the plan, in q, qd and qdd
        left = traj.segments[0].sample(np.array([move]))
        right = plan.sample(np.array([0.0]))
        for a, b in zip(left, right, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-8)
        # limits along the move, including jerk by finite differences of q̈
        t = np.linspace(0.0, move, 2001)
        _, v, a = traj.sample(t)
        assert np.all(np.abs(v) <= robot.velocity_limit * (1 + TOL))
        assert np.all(np.abs(a) <= robot.acceleration_limit * (1 + TOL))
        jerk = np.diff(a, axis=0) / np.diff(t)[:, None]
        assert np.all(np.abs(jerk) <= robot.jerk_limit * (1 + 1e-3))
        assert traj.duration == pytest.approx(move + plan.duration)
        np.testing.assert_allclose(traj.waypoint_times, plan.waypoint_times + move)


def test_transition_bad_input(franka, rng):
    W = _random_waypoints(franka, 0, 4, 0.1)
    plan = time_parameterize(W, franka)
    with pytest.raises(InvalidInputError, match="current_qd"):
        transition(W[0], np.zeros(6), np.zeros(7), plan, franka)


def test_resample_export_and_eef_poses(franka, tmp_path):
    W = _random_waypoints(franka, 3, 5, 0.2)
    traj = time_parameterize(W, franka)
    t, q, qd, qdd = traj.resample(0.01)
    assert t[0] == 0.0 and t[-1] == pytest.approx(traj.duration) and np.all(np.diff(t) > 0)
    data = np.load(traj.to_npz(tmp_path / "traj.npz", 0.01))
    np.testing.assert_allclose(data["q"], q)
    assert tuple(data["joint_names"]) == franka.joint_names
    js = json.loads(traj.to_json(tmp_path / "traj.json", 0.01).read_text())
    np.testing.assert_allclose(np.array(js["qd"]), qd)
    te, poses = traj.eef_poses(franka, 0.01)
    np.testing.assert_allclose(poses[-1], frame_poses(franka, W[-1], [franka.eef_frame])[0], atol=1e-9)
    with pytest.raises(InvalidInputError, match="dt"):
        traj.resample(0.0)


def test_shape_preserving_path_when_the_spline_would_leave_the_limits(franka, rng):
    """Waypoints hugging a joint limit: the cubic spline would overshoot it, PCHIP is used, limits hold."""
    q0 = franka.random_configuration(rng, margin=0.3)
    W = np.tile(q0, (5, 1))
    W[:, 0] = franka.upper[0] - np.array([0.6, 0.05, 0.0, 0.0, 0.5])
    W[:, 1] += np.linspace(0.0, 0.3, 5)
    traj = time_parameterize(W, franka)
    assert traj.segments[0].path.shape_preserving
    _check_trajectory(franka, traj, W)
    free = time_parameterize(W - np.array([0.8, 0, 0, 0, 0, 0, 0]), franka)  # away from the limit
    assert not free.segments[0].path.shape_preserving


def test_takes_a_solution_and_refuses_a_failed_one(franka):
    from ecflow_opt import SolverError, solve_horizon
    from ecflow_opt.synthetic import synthetic_scene

    scene = synthetic_scene(franka, noise_px=0.5, seed=0)
    sol = solve_horizon(scene.flow, robot=franka)
    traj = time_parameterize(sol, franka)
    _check_trajectory(franka, traj, sol.waypoints)
    failed = solve_horizon(scene.flow.replace(visible=np.zeros_like(scene.flow.visible)), robot=franka)
    assert not failed.ok
    with pytest.raises(SolverError, match="too few points"):
        time_parameterize(failed, franka)
