"""robosuite scene with the Panda: the robot model equals the simulator's (FK, inverse dynamics), the camera's
projection equals its renders, layouts are seeded."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from ecflow_opt.dynamics import inverse_dynamics  # noqa: E402
from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.kinematics import link_poses  # noqa: E402
from ecflow_opt.sim.robosuite_scene import RobosuiteScene  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    with RobosuiteScene("Lift", seed=0, camera="frontview") as s:  # frontview sees the whole arm
        yield s


def _random_states(scene, rng, k):
    robot = scene.robot
    for _ in range(k):
        q = rng.uniform(robot.lower + 0.1, robot.upper - 0.1)
        g = rng.uniform(0.005, 0.035) * np.array([1.0, -1.0])
        yield q, g, rng.normal(0.0, 1.0, robot.n_dof), rng.normal(0.0, 3.0, robot.n_dof)


def test_forward_kinematics_equals_mujoco(scene, rng):
    """Every link pose of the robot model equals MuJoCo's body pose to 1e-6 m / 1e-6, at random states."""
    m, d, mj = scene.model, scene.data, scene.mujoco
    saved = scene.get_state()
    try:
        for q, g, _, _ in _random_states(scene, rng, 10):
            d.qpos[scene._qpos], d.qpos[scene._grip_qpos] = q, g
            mj.mj_kinematics(m, d)
            T = link_poses(scene.robot, q, g)
            for link, T_link in zip(scene.robot.links, T, strict=True):
                b = m.body(link.name).id
                assert np.abs(T_link[:3, 3] - d.xpos[b]).max() < 1e-6
                assert np.abs(T_link[:3, :3] - d.xmat[b].reshape(3, 3)).max() < 1e-6
    finally:
        scene.set_state(saved)


def test_inverse_dynamics_equals_mujoco(scene, rng):
    """RNEA with armature and damping equals MuJoCo's mj_inverse to 1e-6 relative, at random states with the
    fingers at rest; contacts, dry friction and the scene's air (robosuite's density 1.2 kg/m³) off: the model
    does not hold them, the controller's feedback absorbs them."""
    mj = scene.mujoco
    m = scene.model.__copy__()
    m.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT) | int(mj.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    m.opt.density, m.opt.viscosity = 0.0, 0.0
    d = mj.MjData(m)
    for q, g, v, a in _random_states(scene, rng, 10):
        d.qpos[scene._qpos], d.qpos[scene._grip_qpos] = q, g
        d.qvel[:], d.qacc[:] = 0.0, 0.0
        d.qvel[scene._qvel], d.qacc[scene._qvel] = v, a
        mj.mj_inverse(m, d)
        expected = d.qfrc_inverse[scene._qvel]
        tau = inverse_dynamics(scene.robot, q, v, a, g)
        assert np.abs(tau - expected).max() < 1e-6 * max(1.0, np.abs(expected).max())


def test_projection_matches_the_segmentation_render(scene):
    """The realistic mask of the arm (the model's render less what depth shows in front) matches the
    segmentation render's arm: IoU > 0.9 (the mount stands ~3 m away, where a D4xx's 3σ exceeds the gap
    to the table in front of it); each joint's origin projects onto the arm."""
    ideal, real = scene.observe(perception="ideal"), scene.observe(perception="realistic")
    mount = scene._subtree(("fixed_mount0_base",))
    arm_ideal = ideal.robot_mask & ~mount[np.where(ideal.body >= 0, ideal.body, -1)]
    mount_links = [i for i, link in enumerate(scene.robot.links) if link.name.startswith("fixed_mount0")]
    arm_real = real.robot_mask & ~np.isin(real.labels, mount_links)
    iou = (arm_ideal & arm_real).sum() / (arm_ideal | arm_real).sum()
    assert arm_ideal.sum() > 1000 and iou > 0.9
    bodies = [scene.model.body(f"robot0_link{k}").id for k in range(1, 8)]
    uv, z = scene.camera().project(scene.data.xpos[bodies])
    u, v = np.round(uv).astype(int).T
    assert np.all(z > 0) and np.all((0 <= u) & (u < scene.width) & (0 <= v) & (v < scene.height))
    for ui, vi in zip(u, v, strict=True):  # each joint's origin lies on (or within 2 px of) the arm
        assert scene.is_robot(ideal.body[max(vi - 2, 0): vi + 3, max(ui - 2, 0): ui + 3]).any()


def test_the_depth_sensor_sees_no_visualisation_site(scene):
    """robosuite draws the gripper's axis down to the table (``grip_site_cylinder``, a site): its RGB and a
    render with sites show it, the depth render does not; away from it the two depths agree."""
    sensed = scene.render_depth()
    scene._sensor_options.sitegroup[:] = 1
    try:
        with_sites = scene.render_depth()
    finally:
        scene._sensor_options.sitegroup[:] = 0
    drawn = np.abs(with_sites - sensed) > 1e-4
    assert drawn.sum() > 50  # the site is there to be drawn
    assert np.all(with_sites[drawn] < sensed[drawn])  # in front of what lies behind it
    np.testing.assert_array_equal(sensed[~drawn], with_sites[~drawn])


@pytest.mark.slow
def test_layouts_are_seeded():
    with RobosuiteScene("Lift", 5) as a, RobosuiteScene("Lift", 5) as b, RobosuiteScene("Lift", 6) as c:
        cube = a.model.body("cube_main").id
        assert np.allclose(a.data.xpos[cube], b.data.xpos[cube])
        assert not np.allclose(a.data.xpos[cube], c.data.xpos[cube])
        assert np.allclose(a.joint_state()[0], b.joint_state()[0])


def test_bad_input_is_refused(scene):
    with pytest.raises(InvalidInputError, match="robosuite task"):
        RobosuiteScene("Juggle")
    with pytest.raises(InvalidInputError, match="torque"):
        scene.step(np.full(7, 100.0), 0.08)
