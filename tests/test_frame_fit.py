"""One frame's configuration from its features: exact features give back the configuration they were drawn at,
and the hand's orientation prior decides what the features leave open, but not what they show."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt import Camera
from ecflow_opt.data.frame_fit import fit_frame, hand_axes
from ecflow_opt.data.masks import kinematic_render
from ecflow_opt.kinematics import link_poses
from ecflow_opt.points import link_coordinates, project_link_points
from ecflow_opt.synthetic import look_at

Q_TRUE = np.array([0.1, -0.6, 0.2, 1.5, -0.2, 0.8, 0.3])


@pytest.fixture(scope="module")
def camera():
    return Camera.from_fov(50, 160, 120, look_at(np.array([1.4, -0.9, 0.9]), np.array([0.0, 0.55, 0.25])))


def features(robot, cam, q, links, rng, n=120):
    """Pixels of the render at ``q`` on ``links``, with their links and link-frame points."""
    labels, zbuf = kinematic_render(robot, cam, q, None, depth=True)
    v, u = np.nonzero(np.isin(labels, links))
    pick = rng.choice(len(u), size=min(n, len(u)), replace=False)
    uv = np.stack([u[pick], v[pick]], 1).astype(float)
    link_of = labels[v[pick], u[pick]].astype(int)
    p_link = link_coordinates(robot, q, cam.unproject(uv, zbuf[v[pick], u[pick]].astype(float)), link_of)
    return project_link_points(robot, cam, q, link_of, p_link), link_of, p_link


def turn_deg(robot, q, reference) -> float:
    """The hand's turn (degrees) from the reference axes: ‖R − R_0‖²_F = 4 (1 − cos θ)."""
    return float(np.degrees(np.arccos(1.0 - np.sum((hand_axes(robot, q) - reference) ** 2) / 4.0)))


def moving_links(robot, last_joint):
    joints = robot.link_joints
    return np.flatnonzero((joints > 0) & (joints <= last_joint))


def test_exact_features_give_back_their_configuration(sawyer, camera, rng):
    uv, link_of, p_link = features(sawyer, camera, Q_TRUE, moving_links(sawyer, sawyer.n_dof), rng)
    start = Q_TRUE + rng.normal(0.0, 0.03, sawyer.n_dof)
    q = fit_frame(sawyer, camera, start, uv, np.ones(len(uv)), link_of, p_link, hand_axes(sawyer, start), prior=0.0)
    assert np.abs(project_link_points(sawyer, camera, q, link_of, p_link) - uv).max() < 0.01
    np.testing.assert_allclose(q, Q_TRUE, atol=2e-3)


def test_the_prior_holds_an_unseen_hand_and_leaves_the_seen_arm_explained(sawyer, camera, rng):
    """Features up to the fourth joint only: the wrist is free, and only the prior sets the hand's turn."""
    uv, link_of, p_link = features(sawyer, camera, Q_TRUE, moving_links(sawyer, 4), rng)
    reference = hand_axes(sawyer, Q_TRUE)
    start = Q_TRUE + np.r_[np.zeros(4), 0.3, -0.3, 0.4]
    held = fit_frame(sawyer, camera, start, uv, np.ones(len(uv)), link_of, p_link, reference)
    free = fit_frame(sawyer, camera, start, uv, np.ones(len(uv)), link_of, p_link, reference, prior=0.0)
    assert turn_deg(sawyer, held, reference) < 0.5 < 10.0 < turn_deg(sawyer, free, reference)
    assert np.abs(project_link_points(sawyer, camera, held, link_of, p_link) - uv).max() < 0.05


def test_the_seen_hand_turns_away_from_the_prior(sawyer, rng):
    """The hand seen turned by 0.3 rad from the reference, in a close view where the turn moves its features
    by several pixels: they win over the prior."""
    turned = Q_TRUE + np.r_[np.zeros(6), 0.3]
    hand = link_poses(sawyer, turned)[sawyer.eef_link][:3, 3]
    camera = Camera.from_fov(50, 320, 240, look_at(hand + np.array([0.4, -0.3, 0.3]), hand))
    uv, link_of, p_link = features(sawyer, camera, turned, moving_links(sawyer, sawyer.n_dof), rng, n=200)
    visible = np.ones(len(uv))
    visible[rng.random(len(uv)) < 0.2] = 0.0  # unseen features do not count
    q = fit_frame(sawyer, camera, Q_TRUE, uv, visible, link_of, p_link, hand_axes(sawyer, Q_TRUE))
    assert turn_deg(sawyer, q, hand_axes(sawyer, turned)) < 1.0
