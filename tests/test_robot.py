"""Robot loading: built-in robots, URDF paths, limits, link boxes, gripper, and typed errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from ecflow_opt import (
    BUILTIN_ROBOTS,
    InvalidInputError,
    RobotModelError,
    UnknownRobotError,
    frame_poses,
    load_robot,
)


def test_franka_structure(franka):
    assert franka.n_dof == 7
    assert franka.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert franka.gripper is not None and franka.gripper.joints == ("panda_finger_joint1", "panda_finger_joint2")
    assert "panda_finger_joint1" not in franka.joint_names
    assert {"panda_hand", "panda_leftfinger", "panda_rightfinger"} <= set(franka.link_names)
    assert franka.eef_frame == "panda_hand_tcp"
    np.testing.assert_allclose(franka.velocity_limit, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(franka.acceleration_limit, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_allclose(franka.jerk_limit, [7500, 3750, 5000, 6250, 7500, 10000, 10000])
    assert "Franka" in franka.limits_source
    np.testing.assert_allclose([franka.lower[3], franka.upper[3]], [-3.0718, -0.0698])
    # the hand and both fingers move with the end-effector frame
    eef = {franka.link_names[i] for i in franka.eef_links}
    assert {"panda_hand", "panda_leftfinger", "panda_rightfinger"} <= eef
    assert franka.links[franka.eef_link].name in eef


def test_link_arrays_are_computed_once_and_read_only(franka):
    """The per-link arrays every solve reads are cached on the robot, so no caller may write into them."""
    for name in ("link_joints", "link_in_joint"):
        a = getattr(franka, name)
        assert a is getattr(franka, name)
        with pytest.raises(ValueError):
            a[0] = 0
    for a in franka.link_boxes:
        assert not a.flags.writeable
    joints = [franka.model.frames[link.frame_id].parentJoint for link in franka.links]
    np.testing.assert_array_equal(franka.link_joints, joints)


def test_one_surface_tree_gives_each_links_nearest_sample(franka):
    """A point shifted by link j's offset finds link j's nearest surface sample in the shared tree, at the
    distance a brute-force search over that link's samples gives."""
    tree, offsets = franka.surface_tree
    rng = np.random.default_rng(0)
    for j, link in enumerate(franka.links):
        p = rng.uniform(link.lower - 0.05, link.upper + 0.05, (50, 3))
        expected = np.linalg.norm(p[:, None] - link.surface_points[None], axis=2).min(axis=1)
        np.testing.assert_allclose(tree.query(p + offsets[j])[0], expected, atol=1e-9)


def test_franka_link_boxes_are_tight_around_collision_meshes(franka):
    """A mesh link's box is the bounding box of its collision mesh vertices, in the link frame."""
    import os

    from ecflow_opt.robot_loading import _find_share_dir

    share = _find_share_dir("example-robot-data")
    urdf = share / "robots/panda_description/urdf/panda.urdf"
    full = pin.buildModelFromUrdf(str(urdf))
    geom = pin.buildGeomFromUrdf(full, str(urdf), pin.COLLISION, package_dirs=[os.fspath(share.parent)])
    checked = 0
    for go in geom.geometryObjects:
        if not hasattr(go.geometry, "vertices"):  # primitive shapes (finger boxes) carry no vertices
            continue
        frame = full.frames[go.parentFrame]
        link = franka.links[franka.link_index(frame.name)]
        M = frame.placement.inverse() * go.placement
        pts = np.asarray(go.geometry.vertices()) @ M.rotation.T + M.translation
        np.testing.assert_allclose(pts.min(axis=0), link.lower, atol=1e-9, err_msg=go.name)
        np.testing.assert_allclose(pts.max(axis=0), link.upper, atol=1e-9, err_msg=go.name)
        checked += 1
    assert checked == 9  # link0..link7 and the hand


def test_sawyer_structure(sawyer):
    assert sawyer.n_dof == 7
    assert sawyer.joint_names == tuple(f"right_j{i}" for i in range(7))
    assert sawyer.gripper.joints == ("r_close", "l_close")
    assert sawyer.eef_frame == "hand"
    assert {"hand", "rightpad", "leftpad", "right_l6"} <= set(sawyer.link_names)
    np.testing.assert_allclose([sawyer.lower[1], sawyer.upper[1]], [-3.8, -0.5])


def test_sawyer_fk_equals_mujoco_bodies(sawyer, door_env):
    """Body poses from our pinocchio model equal MuJoCo's xpos/xmat in a live Meta-World env."""
    import mujoco

    m, d = door_env.model, door_env.data
    rng = np.random.default_rng(7)
    arm_adr = [m.jnt_qposadr[m.joint(n).id] for n in sawyer.joint_names]
    grip_adr = [m.jnt_qposadr[m.joint(n).id] for n in sawyer.gripper.joints]
    worst_p, worst_R = 0.0, 0.0
    for _ in range(50):
        q = sawyer.random_configuration(rng)
        d.qpos[arm_adr] = q
        d.qpos[grip_adr] = sawyer.gripper.reference
        mujoco.mj_forward(m, d)
        poses = frame_poses(sawyer, q)
        for link, T in zip(sawyer.links, poses, strict=True):
            b = m.body(link.name).id
            worst_p = max(worst_p, np.abs(T[:3, 3] - d.xpos[b]).max())
            worst_R = max(worst_R, np.abs(T[:3, :3] - d.xmat[b].reshape(3, 3)).max())
    assert worst_p < 1e-6
    assert worst_R < 1e-6


def test_sawyer_link_boxes_contain_geoms(sawyer, door_env):
    m = door_env.model
    for link in sawyer.links:
        b = m.body(link.name).id
        for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b]):
            if m.geom_rgba[g, 3] == 0 or m.geom_group[g] > 2:
                continue
            c = m.geom_pos[g]  # geom centre in the body frame
            assert np.all(c >= link.lower - 1e-9) and np.all(c <= link.upper + 1e-9)


def test_unknown_robot_lists_known():
    with pytest.raises(UnknownRobotError) as err:
        load_robot("ur5e")
    assert all(name in str(err.value) for name in BUILTIN_ROBOTS)
    assert err.value.known == BUILTIN_ROBOTS


def test_missing_file_is_unknown_robot(tmp_path):
    with pytest.raises(UnknownRobotError):
        load_robot(tmp_path / "nope.urdf")


def test_broken_urdf_raises_model_error(tmp_path):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotModelError, match="broken.urdf"):
        load_robot(bad)


def test_non_urdf_path_raises(tmp_path):
    f = tmp_path / "robot.sdf"
    f.write_text("<sdf/>")
    with pytest.raises(RobotModelError, match=r"\.urdf"):
        load_robot(f)


def test_urdf_with_config_beside(tmp_path):
    from conftest import URDF_ALL_JOINT_TYPES

    (tmp_path / "mixed.urdf").write_text(URDF_ALL_JOINT_TYPES)
    (tmp_path / "mixed.yaml").write_text(
        "eef_frame: d\nlimits:\n  source: test\n  velocity: [1, 2, 0.5, 3]\n"
        "  acceleration: [2, 4, 1, 6]\n  jerk: [20, 40, 10, 60]\n"
    )
    robot = load_robot(tmp_path / "mixed.urdf")
    assert robot.eef_frame == "d"
    np.testing.assert_allclose(robot.acceleration_limit, [2, 4, 1, 6])
    assert robot.limits_source == "test"


def test_urdf_without_limits_says_defaults(tmp_path):
    from conftest import URDF_ALL_JOINT_TYPES

    (tmp_path / "mixed.urdf").write_text(URDF_ALL_JOINT_TYPES)
    robot = load_robot(tmp_path / "mixed.urdf")
    np.testing.assert_allclose(robot.velocity_limit, [2, 3, 0.5, 3])  # from the URDF
    assert "not vendor figures" in robot.limits_source


def test_bad_config_raises(tmp_path):
    from conftest import URDF_ALL_JOINT_TYPES

    (tmp_path / "mixed.urdf").write_text(URDF_ALL_JOINT_TYPES)
    with pytest.raises(RobotModelError, match="YAML"):
        load_robot(tmp_path / "mixed.urdf", config=_write(tmp_path / "c.yaml", "a: [1, 2"))
    with pytest.raises(RobotModelError, match="end-effector frame"):
        load_robot(tmp_path / "mixed.urdf", config={"eef_frame": "nowhere"})
    with pytest.raises(RobotModelError, match="velocity_limit"):
        load_robot(tmp_path / "mixed.urdf", config={"limits": {"velocity": [1, 2]}})
    with pytest.raises(RobotModelError, match="gripper"):
        load_robot(tmp_path / "mixed.urdf", config={"gripper": {"joints": ["no_joint"]}})


def _write(path, text):
    path.write_text(text)
    return path


def test_check_configuration(franka):
    q = np.zeros(7)
    q[3] = -1.0
    franka.check_configuration(q)
    with pytest.raises(InvalidInputError, match=r"panda_joint4'?: 0.0000 is outside"):
        franka.check_configuration(np.zeros(7))  # joint 4 must be negative
    with pytest.raises(InvalidInputError, match=r"\[7\]"):
        franka.check_configuration(np.zeros(6))
    with pytest.raises(InvalidInputError, match="NaN"):
        franka.check_configuration(np.full(7, np.nan))


def test_random_configuration_within_limits(franka, rng):
    for _ in range(100):
        franka.check_configuration(franka.random_configuration(rng, margin=0.05))


def test_load_robot_is_cached_and_accepts_robot(franka):
    assert load_robot("franka") is franka
    assert load_robot(franka) is franka
    assert load_robot("FRANKA") is franka
    with pytest.raises(InvalidInputError):
        load_robot(3)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["franka", "sawyer"])
def test_surface_points_lie_in_link_boxes(name):
    if name == "sawyer":
        pytest.importorskip("metaworld")
    robot = load_robot(name)
    for link in robot.links:
        pts = link.surface_points
        assert pts.shape == (400, 3)
        assert np.all(pts >= link.lower - 1e-9) and np.all(pts <= link.upper + 1e-9), link.name
        assert np.all(link.upper - link.lower > 0)
