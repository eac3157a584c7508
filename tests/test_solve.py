"""solve_horizon on synthetic scenes with ground truth (franka, sawyer) and on a real Meta-World render."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt import InvalidInputError, PlanRejectedError, PointFilter
from ecflow_opt.flow import Flow
from ecflow_opt.solve import SolveOptions, solve_horizon
from ecflow_opt.synthetic import synthetic_scene


def _eef_error_mm(sol, scene) -> float:
    """Mean over frames 1..T of the end-effector position error, mm."""
    return float(1000 * np.linalg.norm(sol.eef_poses[:, :3, 3] - scene.eef_positions(), axis=1).mean())


def _within_limits(robot, q) -> bool:
    return bool(np.all(q >= robot.lower) and np.all(q <= robot.upper))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_full_recovers_eef_at_half_pixel_noise(franka, seed):
    scene = synthetic_scene(franka, noise_px=0.5, seed=seed)
    sol = solve_horizon(scene.flow, robot=franka)
    assert sol.ok, sol.status
    assert sol.q.shape == (8, 7) and sol.eef_poses.shape == (8, 4, 4) and sol.residual_px.shape == (8,)
    assert _eef_error_mm(sol, scene) < 2.0
    assert _within_limits(franka, sol.q)
    assert np.all(sol.residual_px < 1.5)


def test_robust_loss_rejects_outliers(franka):
    scene = synthetic_scene(franka, noise_px=0.5, outliers=0.1, occluded=0.2, seed=3)
    sol = solve_horizon(scene.flow, robot=franka)
    assert sol.ok, sol.status
    assert _eef_error_mm(sol, scene) < 3.0
    l2 = solve_horizon(scene.flow, robot=franka, loss="l2")
    assert _eef_error_mm(l2, scene) > _eef_error_mm(sol, scene)  # the robust loss is what keeps it accurate


def test_full_survives_occluded_end_effector_but_eef_mode_refuses(franka):
    scene = synthetic_scene(franka, noise_px=0.5, occlude_eef=True, seed=4)
    full = solve_horizon(scene.flow, robot=franka, mode="full")
    assert full.ok, full.status
    assert _eef_error_mm(full, scene) < 5.0
    assert not np.any(np.isin(full.link_of[full.kept], franka.eef_links))
    eef = solve_horizon(scene.flow, robot=franka, mode="eef")
    assert not eef.ok and "too few points" in eef.status
    with pytest.raises(PlanRejectedError) as err:
        eef.raise_if_failed()
    assert err.value.solution is eef


def test_joint_limits_hold_exactly_when_the_flow_asks_beyond_them(franka):
    """Flow rendered from a trajectory that leaves the joint limits: the solution stays inside."""
    scene = synthetic_scene(franka, noise_px=0.0, seed=5)
    robot = franka
    q_beyond = scene.q_true.copy()
    q_beyond[1:, 3] = np.linspace(robot.upper[3] - 0.05, robot.upper[3] + 0.3, 8)  # joint 4 past its upper limit
    from ecflow_opt.points import project_link_points

    uv = scene.flow.uv.copy()
    for t in range(1, 9):
        uv[:, t] = project_link_points(robot, scene.flow.camera, q_beyond[t], scene.link_true,
                                       _link_coords(robot, scene))
    sol = solve_horizon(scene.flow.replace(uv=uv, q0=q_beyond[0]), robot=robot, points_3d=_points_at(robot, scene,
                                                                                                     q_beyond[0]))
    assert np.all(sol.q[:, 3] <= robot.upper[3]) and _within_limits(robot, sol.q)


def _link_coords(robot, scene):
    from ecflow_opt.points import link_coordinates

    return link_coordinates(robot, scene.q_true[0], scene.flow.points_3d, scene.link_true)


def _points_at(robot, scene, q):
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.points import link_points_to_world

    return link_points_to_world(frame_poses(robot, q), scene.link_true, _link_coords(robot, scene))


def test_sawyer_synthetic(sawyer):
    scene = synthetic_scene(sawyer, noise_px=0.5, seed=0)
    sol = solve_horizon(scene.flow, robot=sawyer)
    assert sol.ok, sol.status
    assert _eef_error_mm(sol, scene) < 5.0
    assert _within_limits(sawyer, sol.q)


def test_problem_is_built_once_and_reused(franka):
    """The same set-up never rebuilds: the structured problem does not depend on the points at all."""
    opts = SolveOptions(loss_scale_px=2.5)  # a set-up no other test uses
    scenes = [synthetic_scene(franka, noise_px=0.5, seed=s) for s in range(20, 28)]
    first = solve_horizon(scenes[0].flow, robot=franka, options=opts)
    again = solve_horizon(scenes[0].flow, robot=franka, options=opts)
    assert first.stats["build_time_s"] > 0 and again.stats["build_time_s"] == 0.0
    np.testing.assert_array_equal(first.q, again.q)
    assert not any(solve_horizon(sc.flow, robot=franka, options=opts).stats["build_time_s"] > 0 for sc in scenes)


def test_symbolic_problem_slots_grow_a_few_times_then_serve_every_flow(franka):
    opts = SolveOptions(loss_scale_px=2.5, backend="symbolic")
    scenes = [synthetic_scene(franka, noise_px=0.5, seed=s) for s in range(20, 28)]
    first = solve_horizon(scenes[0].flow, robot=franka, options=opts)
    assert first.stats["build_time_s"] > 0
    builds = [solve_horizon(sc.flow, robot=franka, options=opts).stats["build_time_s"] > 0 for sc in scenes[1:]]
    assert sum(builds) <= 2
    assert not any(builds[-3:])


def test_warm_start_from_previous_solution(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=8)
    cold = solve_horizon(scene.flow, robot=franka)
    warm = solve_horizon(scene.flow, robot=franka, q_init=cold.q)
    assert warm.ok and warm.stats["iterations"] <= cold.stats["iterations"]
    np.testing.assert_allclose(warm.q, cold.q, atol=1e-3)


def test_per_step_baseline_is_faithful(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=0)
    sol = solve_horizon(scene.flow, robot=franka, mode="per_step")
    assert sol.ok, sol.status
    assert _eef_error_mm(sol, scene) < 10.0
    assert _within_limits(franka, sol.q)


def test_flow_leaving_the_image_is_reported(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=9)
    uv = scene.flow.uv.copy()
    uv[:, 4:, 0] += 2000.0  # everything leaves to the right from frame 4
    sol = solve_horizon(scene.flow.replace(uv=uv), robot=franka)
    assert not sol.ok
    assert "too few visible points" in sol.status or "leaves the image" in sol.status
    assert sol.stats["first_bad_frame"] == 4
    assert _within_limits(franka, sol.q)
    before = solve_horizon(scene.flow.replace(uv=uv).truncated(3), robot=franka)  # what is left in view
    assert before.ok and before.q.shape == (3, franka.n_dof)
    with pytest.raises(InvalidInputError, match="horizon"):
        scene.flow.truncated(scene.flow.horizon + 1)


def test_depth_image_lifting_matches_given_points(franka):
    """Lifting through a depth image gives the solution that the 3D points it holds give."""
    scene = synthetic_scene(franka, noise_px=0.5, seed=10)
    cam = scene.flow.camera
    uv0, z = cam.project(scene.flow.points_3d)
    depth = np.full((cam.height, cam.width), np.nan)
    depth[np.rint(uv0[:, 1]).astype(int), np.rint(uv0[:, 0]).astype(int)] = z
    from_depth = solve_horizon(Flow(uv=scene.flow.uv, visible=scene.flow.visible), robot=franka, camera=cam,
                               q0=scene.q_true[0], depth=depth)
    from_points = solve_horizon(scene.flow, robot=franka)
    assert from_depth.ok, from_depth.status
    shift = np.linalg.norm(from_depth.eef_poses[:, :3, 3] - from_points.eef_poses[:, :3, 3], axis=1).max()
    assert shift < 5e-4  # metres; pixels shared by two points keep one depth
    assert _eef_error_mm(from_depth, scene) < 2.0


def test_bad_inputs(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=11)
    flow = scene.flow
    with pytest.raises(InvalidInputError, match="mode"):
        solve_horizon(flow, robot=franka, mode="fast")
    with pytest.raises(InvalidInputError, match="camera"):
        solve_horizon(flow.replace(camera=None), robot=franka)
    with pytest.raises(InvalidInputError, match="q0"):
        solve_horizon(flow, robot=franka, q0=np.zeros(6))
    with pytest.raises(InvalidInputError, match="depth"):
        solve_horizon(flow.replace(points_3d=None), robot=franka)
    with pytest.raises(InvalidInputError, match="points_3d"):
        solve_horizon(flow, robot=franka, points_3d=np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="unknown solve option"):
        solve_horizon(flow, robot=franka, nonsense=1)
    with pytest.raises(InvalidInputError, match="loss"):
        SolveOptions(loss="l1")
    with pytest.raises(InvalidInputError, match="Flow"):
        solve_horizon(np.zeros((3, 9, 2)), robot=franka)
    with pytest.raises(InvalidInputError, match="flow.uv"):
        Flow(uv=np.zeros((3, 9)))
    with pytest.raises(InvalidInputError, match=r"\[0, 1\]"):
        Flow(uv=np.zeros((3, 9, 2)), visible=np.full((3, 9), 2.0))
    with pytest.raises(InvalidInputError, match="NaN"):
        Flow(uv=np.full((3, 9, 2), np.nan))


@pytest.mark.slow
def test_sawyer_in_a_real_meta_world_render(sawyer, door_env):
    """Points from the simulator's segmentation and depth at frame 0, future tracks of the body-attached
    points (visibility by a depth test against each frame's render), solved and compared with the truth."""
    import mujoco

    from ecflow_opt import Camera, frame_poses

    m = door_env.model
    d = mujoco.MjData(m)
    d.qpos[:] = door_env.data.qpos
    W = H = 320
    arm = [m.jnt_qposadr[m.joint(n).id] for n in sawyer.joint_names]
    rng = np.random.default_rng(0)
    q0 = d.qpos[arm].copy()
    s = np.linspace(0, 1, 9)[:, None]
    q_true = np.clip(q0 + (s * s * (3 - 2 * s)) * rng.uniform(-0.25, 0.25, 7), sawyer.lower, sawyer.upper)

    def render(q):
        d.qpos[arm] = q
        mujoco.mj_forward(m, d)
        with mujoco.Renderer(m, H, W) as r:
            r.update_scene(d, camera="corner")
            r.enable_segmentation_rendering()
            seg = r.render().copy()
            r.disable_segmentation_rendering()
            r.enable_depth_rendering()
            depth = r.render().copy()
        return seg, depth

    seg0, depth0 = render(q_true[0])
    cam = Camera.from_mujoco(m, d, "corner", W, H)
    link_body = {m.body(link.name).id: j for j, link in enumerate(sawyer.links)}
    geom_body = m.geom_bodyid[np.maximum(seg0[..., 0], 0)]
    on_robot = (seg0[..., 1] == mujoco.mjtObj.mjOBJ_GEOM) & np.isin(geom_body, list(link_body))
    rows, cols = np.nonzero(on_robot)
    pick = rng.choice(len(rows), 400, replace=False)
    uv0 = np.column_stack([cols[pick], rows[pick]]).astype(float)
    X0 = cam.unproject(uv0, depth0[rows[pick], cols[pick]])
    body_link = np.array([link_body[b] for b in geom_body[rows[pick], cols[pick]]])
    P0 = frame_poses(sawyer, q_true[0])[body_link]
    p_link = np.einsum("nji,nj->ni", P0[:, :3, :3], X0 - P0[:, :3, 3])
    uv = np.zeros((400, 9, 2))
    vis = np.ones((400, 9))
    uv[:, 0] = uv0
    for t in range(1, 9):
        _, depth_t = render(q_true[t])
        P = frame_poses(sawyer, q_true[t])[body_link]
        Xt = np.einsum("nij,nj->ni", P[:, :3, :3], p_link) + P[:, :3, 3]
        uv[:, t], z = cam.project(Xt)
        vis[:, t] = (np.abs(cam.sample_depth(depth_t, uv[:, t]) - z) < 0.01).astype(float)
    flow = Flow(uv=uv, visible=vis, camera=cam, q0=q_true[0], depth=depth0)
    sol = solve_horizon(flow, robot=sawyer)
    assert sol.ok, sol.status
    eef_true = np.stack([frame_poses(sawyer, q, ["hand"])[0, :3, 3] for q in q_true[1:]])
    err_mm = 1000 * np.linalg.norm(sol.eef_poses[:, :3, 3] - eef_true, axis=1)
    assert err_mm.max() < 1.0, err_mm  # exact simulator tracks: only depth quantisation remains
    assert np.all(sol.residual_px < 1.5)
    assert _within_limits(sawyer, sol.q)


def test_gauss_newton_and_exact_hessians_reach_the_same_optimum(franka):
    scene = synthetic_scene(franka, noise_px=0.5, outliers=0.1, seed=12)
    gn = solve_horizon(scene.flow, robot=franka, hessian="gauss-newton")
    exact = solve_horizon(scene.flow, robot=franka, hessian="exact", backend="symbolic")
    assert gn.ok and exact.ok
    np.testing.assert_allclose(gn.eef_poses[:, :3, 3], exact.eef_poses[:, :3, 3], atol=2e-4)
    with pytest.raises(InvalidInputError, match="hessian"):
        SolveOptions(hessian="bfgs")
    with pytest.raises(InvalidInputError, match="backend='symbolic'"):
        SolveOptions(hessian="exact")


@pytest.mark.slow
@pytest.mark.skipif(__import__("shutil").which("gcc") is None, reason="JIT needs a C compiler (gcc)")
def test_jit_compiled_symbolic_problem_gives_the_same_solution(franka, tmp_path, monkeypatch):
    monkeypatch.setenv("ECFLOW_OPT_CACHE", str(tmp_path))
    scene = synthetic_scene(franka, noise_px=0.5, seed=13)
    plain = solve_horizon(scene.flow, robot=franka, backend="symbolic")
    jit = solve_horizon(scene.flow, robot=franka, jit=True, backend="symbolic")
    assert jit.ok
    np.testing.assert_allclose(jit.q, plain.q, atol=1e-6)
    assert len(list(tmp_path.glob("*.so"))) == 1
    with pytest.raises(InvalidInputError, match="gauss-newton"):
        SolveOptions(jit=True, hessian="exact", backend="symbolic")


def test_eef_mode_reports_a_poorly_determined_pose(franka):
    """From the hand's points alone its depth is weakly determined: eef mode flags the frames whose PnP
    position uncertainty (3 sigma) exceeds the bound, and an ok eef solution stays within that bound."""
    results = []
    for seed in range(4):
        scene = synthetic_scene(franka, noise_px=0.5, occluded=0.2, outliers=0.1, seed=seed)
        sol = solve_horizon(scene.flow, robot=franka, mode="eef")
        results.append(sol.ok)
        if sol.ok:
            err = np.linalg.norm(sol.eef_poses[:, :3, 3] - scene.eef_positions(), axis=1)
            assert np.all(err < 0.05) and np.all(np.array(sol.stats["pose_3sigma_m"]) <= 0.05)
        else:
            assert "untrustworthy" in sol.status and "3 sigma" in sol.status
    assert any(results) and not all(results)


def test_max_step_bounds_every_joint_step(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=6)
    free = solve_horizon(scene.flow, robot=franka)
    steps = np.abs(np.diff(free.waypoints, axis=0))
    bound = 0.5 * steps.max()  # half the largest step the unbounded plan takes
    sol = solve_horizon(scene.flow, robot=franka, max_step=bound)
    assert np.all(np.abs(np.diff(sol.waypoints, axis=0)) <= bound + 1e-6)
    assert steps.max() > bound + 1e-3  # the bound was active


def test_pseudo_huber_loss_is_robust_too(franka):
    scene = synthetic_scene(franka, noise_px=0.5, outliers=0.1, occluded=0.2, seed=3)
    huber = solve_horizon(scene.flow, robot=franka, loss="huber")
    l2 = solve_horizon(scene.flow, robot=franka, loss="l2")
    assert huber.ok, huber.status
    assert _eef_error_mm(huber, scene) < 0.7 * _eef_error_mm(l2, scene)


def test_paper_image_box_assignment_solves_on_fewer_points(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=0)
    box3d = solve_horizon(scene.flow, robot=franka)
    paper = solve_horizon(scene.flow, robot=franka, assignment="image_box")
    assert paper.ok, paper.status
    assert paper.stats["n_kept"] < box3d.stats["n_kept"]  # ambiguous image boxes drop points
    assert _eef_error_mm(paper, scene) < 3.0


@pytest.mark.parametrize(("mode", "option"), [("eef", {"smoothness": 0.1}), ("eef", {"jit": True}),
                                              ("per_step", {"max_step": 0.1}), ("eef", {"link_balance": 1.0}),
                                              ("full", {"max_pose_uncertainty_m": 1.0})])
def test_an_option_the_mode_ignores_is_refused(franka, mode, option):
    scene = synthetic_scene(franka, noise_px=0.5, seed=0)
    (name,) = option
    with pytest.raises(InvalidInputError, match=f"mode '{mode}' ignores {name}"):
        solve_horizon(scene.flow, robot=franka, mode=mode, **option)


def test_q_init_is_refused_outside_full_mode(franka):
    scene = synthetic_scene(franka, noise_px=0.5, seed=0)
    with pytest.raises(InvalidInputError, match="q_init"):
        solve_horizon(scene.flow, robot=franka, mode="per_step", q_init=scene.q_true[1:])


def test_visibility_threshold_has_one_source(franka):
    """Raising the filter's threshold above every point's visibility leaves nothing visible to any check."""
    scene = synthetic_scene(franka, noise_px=0.5, seed=0)
    flow = scene.flow.replace(visible=np.full_like(scene.flow.visible, 0.6))
    assert solve_horizon(flow, robot=franka).ok
    strict = PointFilter(visibility_threshold=0.7)
    sol = solve_horizon(flow, robot=franka, point_filter=strict)
    assert not sol.ok and "too few" in sol.status
