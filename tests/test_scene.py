"""Meta-World scene: metric depth, the robot mask, joint state and state copies."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.kinematics import frame_poses  # noqa: E402
from ecflow_opt.sim.scene import Scene  # noqa: E402


@pytest.fixture(scope="module")
def scene():
    with Scene("door-open", seed=0) as s:
        yield s


def test_depth_is_metric_on_the_table_top(scene):
    """Each pixel of the table-top box, lifted with the depth image, lies on the box's surface (within 1 cm)."""
    m, d = scene.model, scene.data
    b = m.body("tablelink").id
    top = max((g for g in range(m.body_geomadr[b], m.body_geomadr[b] + m.body_geomnum[b])
               if m.geom_group[g] < 3 and m.geom_type[g] == 6), key=lambda g: d.geom_xpos[g][2] + m.geom_size[g][2])
    v, u = np.nonzero(scene.render_geoms() == top)
    assert len(u) > 1000
    X = scene.camera().unproject(np.column_stack([u, v]).astype(float), scene.render_depth()[v, u])
    p = (X - d.geom_xpos[top]) @ d.geom_xmat[top].reshape(3, 3)  # box frame
    q = np.abs(p) - m.geom_size[top]
    signed = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    assert np.percentile(np.abs(signed), 99) < 0.01 and np.median(np.abs(signed)) < 0.002


def test_depth_matches_a_known_body_distance(scene):
    """At the pixel where the hand's surface points project (visible ones), depth equals their z_c (1 cm)."""
    robot = scene.robot
    obs = scene.observe(rgb=False)
    poses = frame_poses(robot, obs.q)
    j = robot.link_index("right_hand")
    X = robot.links[j].surface_points @ poses[j, :3, :3].T + poses[j, :3, 3]
    uv, z = obs.camera.project(X)
    inside = obs.camera.in_image(uv)
    pix = np.round(uv[inside]).astype(int)
    rendered = obs.depth[pix[:, 1], pix[:, 0]]
    front = np.abs(rendered - z[inside]) < 0.01  # the surface points facing the camera
    assert front.mean() > 0.2  # about half a closed surface faces the camera, less what other links hide
    assert np.all(obs.body[pix[front, 1], pix[front, 0]] >= 0)


def test_robot_mask_covers_robot_and_not_the_table(scene):
    robot = scene.robot
    obs = scene.observe(rgb=False)
    poses = frame_poses(robot, obs.q)
    covered = []
    for j, link in enumerate(robot.links):
        X = link.surface_points @ poses[j, :3, :3].T + poses[j, :3, 3]
        uv, z = obs.camera.project(X)
        inside = obs.camera.in_image(uv)
        pix = np.round(uv[inside]).astype(int)
        seen = np.abs(obs.depth[pix[:, 1], pix[:, 0]] - z[inside]) < 0.005  # visible, not occluded
        covered.append(obs.robot_mask[pix[seen, 1], pix[seen, 0]])
    covered = np.concatenate(covered)
    assert len(covered) > 500 and covered.mean() > 0.97
    table = obs.body == scene.model.body("tablelink").id
    assert table.sum() > 1000 and not np.any(obs.robot_mask & table)
    # every mask pixel lifts onto the robot: near a sampled robot surface point
    v, u = np.nonzero(obs.robot_mask)
    pick = np.random.default_rng(0).choice(len(u), 300, replace=False)
    X = obs.camera.unproject(np.column_stack([u[pick], v[pick]]).astype(float), obs.depth[v[pick], u[pick]])
    S = np.concatenate([lk.surface_points @ T[:3, :3].T + T[:3, 3] for lk, T in zip(robot.links, poses, strict=True)])
    nearest = np.min(np.linalg.norm(X[:, None] - S[None], axis=-1), axis=1)
    assert np.median(nearest) < 0.01 and np.percentile(nearest, 90) < 0.03  # 400 samples per link: ~1.5 cm apart


def test_joint_state_and_hand_match_the_simulator(scene):
    q, qd, qdd = scene.joint_state()
    assert q.shape == qd.shape == qdd.shape == (7,)
    T = frame_poses(scene.robot, np.clip(q, scene.robot.lower, scene.robot.upper), [scene.robot.eef_frame])[0]
    np.testing.assert_allclose(T[:3, 3], scene.hand_position(), atol=2e-3)  # j1 may sit 5 mrad past its limit
    assert 0.02 < scene.gripper_separation() < 0.1


def test_state_round_trip_restores_the_episode():
    with Scene("button-press", seed=3) as s:
        start = s.get_state()
        hand0 = s.hand_position()
        for _ in range(5):
            s.step(np.array([1.0, 0.0, 0.0, -1.0]))
        assert s.steps == 5 and np.linalg.norm(s.hand_position() - hand0) > 1e-3
        s.set_state(start)
        assert s.steps == 0
        np.testing.assert_allclose(s.hand_position(), hand0, atol=1e-12)


def test_same_seed_same_layout_and_bad_names():
    with Scene("hammer", seed=7) as a, Scene("hammer", seed=7) as b, Scene("hammer", seed=8) as c:
        np.testing.assert_array_equal(a.data.qpos, b.data.qpos)
        assert not np.allclose(a.data.qpos, c.data.qpos)
    with pytest.raises(InvalidInputError, match="unknown Meta-World task"):
        Scene("make-coffee")
    with pytest.raises(InvalidInputError, match="no camera"):
        Scene("door-open", camera="nope")


def test_realistic_perception_is_what_a_real_robot_has():
    from ecflow_opt.data.masks import iou

    with Scene("door-open", seed=3, perception="realistic") as scene:
        real, ideal = scene.observe(), scene.observe(perception="ideal")
        assert real.body is None and real.perception == "realistic" and ideal.perception == "ideal"
        assert iou(real.robot_mask, ideal.robot_mask) > 0.9  # the kinematic silhouette
        assert set(np.unique(real.labels[real.robot_mask])) <= set(range(len(scene.robot.links)))
        seen = (real.depth > 0) & (ideal.depth < 3.0)  # the sensor's pixels on the scene (not the far plane)
        assert 0.8 < (real.depth > 0).mean() < 0.99  # it misses some pixels, as a sensor does
        err = (real.depth - ideal.depth)[seen]
        sigma = scene.sensor.sigma(ideal.depth[seen])
        assert np.median(np.abs(err) / sigma) == pytest.approx(0.674, abs=0.06)  # |N(0, σ)| has median 0.674 σ
        np.testing.assert_array_equal(scene.observe().depth, real.depth)  # seeded by episode and step
    with pytest.raises(InvalidInputError, match="perception"):
        Scene("door-open", perception="perfect")
