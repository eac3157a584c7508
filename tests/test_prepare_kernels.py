"""The compiled preparation (``jit=True``) against the numpy preparation it mirrors: the same points kept, the
same links, link-frame coordinates, weights and removal counts; its nearest-surface sweep against the k-d tree."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt.kinematics import frame_poses, link_poses
from ecflow_opt.points import BOX_MARGIN_M, PointFilter, in_link_frames
from ecflow_opt.solve import _observation, _prepare, solve_horizon
from ecflow_opt.solve_options import SolveOptions
from ecflow_opt.synthetic import synthetic_scene

pytest.importorskip("numba")
from ecflow_opt import prepare_kernels  # noqa: E402
from ecflow_opt.horizon_problem import compile_kernels, horizon_points  # noqa: E402

DEPTH_NOISE_M = 0.004
ON_A_FACE_M = 1e-12  # a point this close to a box face is inside or not by rounding: either answer is right


@pytest.fixture(scope="module", autouse=True)
def _kernels():
    compile_kernels(block=True)


def _flows(robot, seed: int):
    """A synthetic scene's flow (its points on the links' surfaces), the same with 4 mm of depth noise (ambiguous
    points then lie between surfaces), and with a point unseen at frame 0, one leaving the image, one without a
    3D position, a static one and a gripper opening."""
    scene = synthetic_scene(robot, noise_px=0.5, occluded=0.2, outliers=0.1, seed=seed)
    rng = np.random.default_rng(seed)
    uv, points, visible = scene.flow.uv.copy(), scene.flow.points_3d.copy(), scene.flow.visible.copy()
    i = rng.choice(len(uv), 4, replace=False)
    visible[i[0], 0] = 0.0
    uv[i[1], 2:] += [1e4, 0.0]
    points[i[2]] = np.nan
    uv[i[3]] = uv[i[3], :1]
    grip = robot.gripper
    opening = None if grip is None else grip.reference + 0.3 * (grip.upper - grip.reference)
    noisy = scene.flow.points_3d + rng.normal(0.0, DEPTH_NOISE_M, points.shape)
    return (scene.flow, scene.flow.replace(points_3d=noisy),
            scene.flow.replace(uv=uv, visible=visible, points_3d=points, gripper0=opening))


def _on_a_face(robot, q0, flow) -> np.ndarray:
    """Points within ON_A_FACE_M of a face of a link box (inflated by the margin), the links as assigned."""
    lower, upper = robot.link_boxes
    poses = frame_poses(robot, q0) if flow.gripper0 is None else link_poses(robot, q0, flow.gripper0)
    slack = np.abs(in_link_frames(poses, flow.points_3d) - (upper + lower) / 2) - ((upper - lower) / 2 + BOX_MARGIN_M)
    return np.any(np.abs(slack) < ON_A_FACE_M, axis=(1, 2))


@pytest.mark.parametrize("robot_name", ["franka", "sawyer"])
def test_compiled_preparation_equals_numpy(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    fingers = tuple(robot.links[j].name for j in robot.eef_links[1:])
    variants = [{}, {"exclude_links": fingers}, {"point_filter": PointFilter.off()}, {"link_balance": 0.5},
                {"point_filter": PointFilter(min_motion_px=4.0, min_consistent_pairs=3)}]
    compared = 0
    for seed in range(6):
        for flow in _flows(robot, seed):
            camera, q0, depth, points = _observation(flow, robot, None, None, None, None)
            for extra in variants:
                got = _prepare(flow, robot, camera, q0, depth, points, "full", SolveOptions(jit=True, **extra))
                want = _prepare(flow, robot, camera, q0, depth, points, "full", SolveOptions(**extra))
                assert got.removed.keys() == want.removed.keys()
                np.testing.assert_array_equal(got.vis, want.vis)
                same = (got.kept == want.kept) & (got.link_of == want.link_of)
                assert np.all(same | _on_a_face(robot, q0, flow)), (seed, extra)
                np.testing.assert_allclose(got.p_link[same], want.p_link[same], atol=1e-14, rtol=0)
                if same.all():
                    assert got.removed == want.removed
                    np.testing.assert_array_equal(got.frame_counts, want.frame_counts)
                    np.testing.assert_allclose(got.weights, want.weights, rtol=1e-12, atol=1e-15)
                    compared += 1
    assert compared >= 80  # nearly every case has no point on a face


def test_solution_with_compiled_preparation_equals_numpy(franka):
    scene = synthetic_scene(franka, noise_px=0.5, occluded=0.2, outliers=0.1, seed=3)
    got = solve_horizon(scene.flow, robot=franka, jit=True)
    ref = solve_horizon(scene.flow, robot=franka)
    assert got.ok and ref.ok
    np.testing.assert_array_equal(got.kept, ref.kept)
    np.testing.assert_array_equal(got.link_of, ref.link_of)
    np.testing.assert_allclose(got.q, ref.q, atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_nearest_sample_sweep_equals_the_kd_tree(seed):
    from ecflow_opt.robot_loading import load_robot

    robot = load_robot("franka" if seed % 2 else "sawyer")
    consts = prepare_kernels.robot_constants(robot)
    tree, offsets = robot.surface_tree
    rng = np.random.default_rng(seed)
    lower, upper = robot.link_boxes
    for j in rng.choice(len(robot.links), 4, replace=False):
        p = rng.uniform(lower[j] - 0.05, upper[j] + 0.05)
        got = prepare_kernels._nearest_sample(p, consts.samples, consts.sample_axis[j], consts.sample_bounds[j],
                                              consts.sample_bounds[j + 1])
        assert got == pytest.approx(tree.query(p + offsets[j])[0], abs=1e-12)


@pytest.mark.parametrize("robot_name", ["franka", "sawyer"])
def test_compiled_horizon_points_equal_numpy(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    for seed in range(4):
        for flow in _flows(robot, seed):
            camera, q0, depth, points = _observation(flow, robot, None, None, None, None)
            prep = _prepare(flow, robot, camera, q0, depth, points, "full", SolveOptions())
            got = prepare_kernels.horizon_points(prep)
            want = horizon_points(prep)  # numpy: prep's options say no jit
            assert got.segments == want.segments
            np.testing.assert_array_equal(got.order, want.order)
            np.testing.assert_allclose(got.x, want.x, rtol=0, atol=1e-15)
            np.testing.assert_array_equal(got.uv, want.uv)
            np.testing.assert_allclose(got.w, want.w, rtol=1e-13, atol=0)
            np.testing.assert_array_equal(got.P, want.P)
