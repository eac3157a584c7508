"""The gripper's opening read from depth: renders of the Franka's hand, and the bounded-speed path."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.camera import Camera
from ecflow_opt.data.finger_depth import bounded_speed_path, depth_scores
from ecflow_opt.data.masks import kinematic_render
from ecflow_opt.errors import InvalidInputError
from ecflow_opt.gripper import finger_links, finger_separation
from ecflow_opt.kinematics import link_poses
from ecflow_opt.robot_loading import load_robot
from ecflow_opt.synthetic import look_at

Q_READY = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
BACKGROUND_M = 1.5  # a wall behind the hand


@pytest.mark.parametrize("half_opening", [0.04, 0.028, 0.012])
def test_the_depth_of_the_fingers_shows_their_opening(half_opening):
    """A depth image of the hand at a known opening (a wall behind it): the opening with the best depth
    evidence is the true one, within 2 mm of separation, from a grid over the whole travel."""
    robot = load_robot("franka")
    fingers = finger_links(robot)
    hand = link_poses(robot, Q_READY)[robot.links.index(next(lk for lk in robot.links if lk.name == "panda_hand"))]
    centre = hand[:3, 3] - 0.06 * hand[:3, 2] * -1  # between the fingers
    camera = Camera.from_fov(45.0, 320, 240, look_at(centre + np.array([0.35, 0.05, 0.05]), centre))
    truth = np.array([half_opening, half_opening])
    z = kinematic_render(robot, camera, Q_READY, truth, depth=True)[1]
    depth = np.where(np.isfinite(z), z, BACKGROUND_M)
    grid = np.linspace(0.0, 0.04, 41)[:, None].repeat(2, axis=1)
    scores = depth_scores(robot, camera, Q_READY, grid, depth, fingers)
    best = grid[int(np.argmax(scores))]
    assert abs(finger_separation(robot, best) - finger_separation(robot, truth)) <= 0.002 + 1e-9


def test_the_path_follows_the_evidence_at_the_fingers_speed():
    """Evidence that peaks at the true opening (open, closing at 3 mm a frame, held), with every fifth frame a
    tie (the fingers hidden) and eight frames reading "fully closed" as strongly: the path never changes faster
    than the bound, keeps within two grid steps (4 mm) of the truth on 95 % of the frames and within three on all,
    where the frames' own best openings are 5-8 cm off on those eight."""
    rng = np.random.default_rng(0)
    separations = np.arange(0.0, 0.0801, 0.002)
    truth = np.concatenate([np.full(20, 0.08), np.arange(0.08, 0.05, -0.003), np.full(30, 0.05)])
    scores = -np.abs(separations[None, :] - truth[:, None]) * 1e3 + rng.normal(0.0, 1.0, (len(truth), len(separations)))
    scores[::5] = 0.0  # hidden: all tie
    off = rng.choice(len(truth), 8, replace=False)
    scores[off] = -np.abs(separations[None, :] - 0.0) * 1e3  # a frame that reads "fully closed"
    start = int(np.argmin(np.abs(separations - 0.08)))
    path = bounded_speed_path(scores, separations, 0.003, start)
    assert path[0] == start
    assert np.max(np.abs(np.diff(separations[path]))) <= 0.003 + 1e-12
    error = np.abs(separations[path] - truth)
    assert np.mean(error <= 0.004 + 1e-12) >= 0.95 and np.max(error) <= 0.006 + 1e-12
    assert np.max(np.abs(separations[np.argmax(scores, axis=1)] - truth)) >= 0.05


def test_a_path_needs_consistent_input():
    with pytest.raises(InvalidInputError):
        bounded_speed_path(np.zeros((3, 4)), np.zeros(5), 0.01, 0)
    with pytest.raises(InvalidInputError):
        bounded_speed_path(np.zeros((3, 4)), np.zeros(4), -1.0, 0)
