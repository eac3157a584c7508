"""The robot's outline: the colour model from a labelled frame, the arm laid on its outline in an image
rendered at a known configuration (truth), from a perturbed start, and the fingers' opening read from their
rendered shape."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt import Camera, InvalidInputError
from ecflow_opt.data.masks import kinematic_render
from ecflow_opt.data.silhouette import ColourModel, align_to_outline, best_opening
from ecflow_opt.gripper import finger_links
from ecflow_opt.points import project_link_points
from ecflow_opt.synthetic import look_at

ROBOT_RGB, SCENE_RGB = (200, 30, 30), (120, 120, 110)


def picture(robot, cam, q, rng, gripper=None) -> np.ndarray:
    """The robot in red over a grey scene, with sensor-like noise."""
    labels, _ = kinematic_render(robot, cam, q, gripper)
    img = np.where((labels >= 0)[..., None], ROBOT_RGB, SCENE_RGB).astype(float)
    return np.clip(img + rng.normal(0.0, 6.0, img.shape), 0, 255).astype(np.uint8)


def test_colour_model_separates_robot_from_scene(rng):
    mask = np.zeros((40, 60), dtype=bool)
    mask[10:30, 20:45] = True
    img = np.where(mask[..., None], ROBOT_RGB, SCENE_RGB).astype(np.uint8)
    P = ColourModel(img, mask).probability(img)
    assert P[20, 30] > 0.95 and P[5, 5] < 0.05
    unseen = np.full((4, 4, 3), (10, 200, 10), np.uint8)
    np.testing.assert_allclose(ColourModel(img, mask).probability(unseen), 0.5, atol=1e-6)
    with pytest.raises(InvalidInputError, match="RGB"):
        ColourModel(img[..., 0], mask)


def test_colour_separation_tells_a_distinct_robot_from_a_camouflaged_one(rng):
    mask = np.zeros((60, 80), dtype=bool)
    mask[15:45, 20:55] = True
    noise = rng.normal(0.0, 6.0, (60, 80, 3))
    distinct = np.clip(np.where(mask[..., None], ROBOT_RGB, SCENE_RGB) + noise, 0, 255).astype(np.uint8)
    camouflaged = np.clip(np.full((60, 80, 3), SCENE_RGB) + noise, 0, 255).astype(np.uint8)
    assert ColourModel(distinct, mask).separation(distinct, mask) > 0.95
    assert abs(ColourModel(camouflaged, mask).separation(camouflaged, mask) - 0.5) < 0.1
    assert ColourModel(distinct, mask).separation(distinct, np.zeros_like(mask)) == 0.5  # no outline at all


def test_kinematic_refinement_skips_the_outline_where_colours_hide_it(sawyer, rng):
    """A grey arm on a grey scene: frame 0's colour model is at chance along the outline, so the outline step
    is left out (``last_separation`` below the threshold) and the fit is that of ``outline=False``."""
    from ecflow_opt.data import KinematicRefinedTracker, Video
    from ecflow_opt.data.kinematic_tracker import MIN_OUTLINE_SEPARATION

    cam = Camera.from_fov(50, 160, 120, look_at(np.array([1.4, -0.9, 0.9]), np.array([0.0, 0.55, 0.25])))
    q0 = np.array([0.1, -0.6, 0.2, 1.5, -0.2, 0.8, 0.3])
    frames = np.clip(rng.normal(120.0, 6.0, (4, 120, 160, 3)), 0, 255).astype(np.uint8)
    video = Video(frames, 10.0, name="grey", camera=cam, q=np.tile(q0, (4, 1)))
    on, off = KinematicRefinedTracker(sawyer), KinematicRefinedTracker(sawyer, outline=False)
    np.testing.assert_array_equal(on.fit(video, q0, None), off.fit(video, q0, None))
    assert on.last_separation < MIN_OUTLINE_SEPARATION and off.last_separation is None
    red = picture(sawyer, cam, q0, rng)
    on.fit(Video(np.stack([red] * 2), 10.0, name="red", camera=cam, q=np.tile(q0, (2, 1))), q0, None)
    assert on.last_separation > 0.9


def test_align_to_outline_recovers_the_rendered_configuration(sawyer, rng):
    cam = Camera.from_fov(50, 160, 120, look_at(np.array([1.4, -0.9, 0.9]), np.array([0.0, 0.55, 0.25])))
    q_true = np.array([0.1, -0.6, 0.2, 1.5, -0.2, 0.8, 0.3])
    frame0 = picture(sawyer, cam, q_true + 0.1, rng)
    colours = ColourModel(frame0, kinematic_render(sawyer, cam, q_true + 0.1)[0] >= 0)
    image = picture(sawyer, cam, q_true, rng)
    links = np.setdiff1d(np.flatnonzero(sawyer.link_joints > 0), list(finger_links(sawyer)))
    labels, _ = kinematic_render(sawyer, cam, q_true)
    link_of = np.repeat(links, 20)
    p_link = np.concatenate([sawyer.links[j].surface_points[rng.choice(len(sawyer.links[j].surface_points), 20)]
                             for j in links])
    truth = project_link_points(sawyer, cam, q_true, link_of, p_link)
    start = q_true + rng.normal(0.0, 0.07, 7)
    err_start = np.median(np.linalg.norm(project_link_points(sawyer, cam, start, link_of, p_link) - truth, axis=1))
    fitted = align_to_outline(sawyer, cam, start, None, colours.probability(image), links)
    err = np.linalg.norm(project_link_points(sawyer, cam, fitted, link_of, p_link) - truth, axis=1)
    assert err_start > 2.0
    assert np.median(err) < 0.3 * err_start and np.median(err) < 0.6
    assert (labels >= 0).sum() > 500  # the robot is large enough in the picture to be a real test


def test_the_fingers_opening_is_read_from_their_rendered_shape(sawyer, rng):
    """Frames rendered at known openings (truth), the colour model from frame 0 at the open gripper: the opening
    found on the tracker's grid is the true one, from a coarse search too, and the tracker reads one per frame."""
    from ecflow_opt.data import KinematicRefinedTracker, Video
    from ecflow_opt.data.kinematic_tracker import COARSE_OPENINGS

    cam = Camera.from_fov(50, 320, 240, look_at(np.array([1.4, -0.9, 0.9]), np.array([0.0, 0.55, 0.25])))
    q = np.array([0.1, -0.6, 0.2, 1.5, -0.2, 0.8, 0.3])
    tracker = KinematicRefinedTracker(sawyer)
    g0 = sawyer.gripper.reference
    grid = tracker._opening_grid(g0)
    assert len(grid) > 40 and np.all(np.diff(np.abs(grid - g0).sum(axis=1)) > 0)  # ordered by closure, each once
    colours = ColourModel(picture(sawyer, cam, q, rng, g0), kinematic_render(sawyer, cam, q, g0)[0] >= 0)
    fingers = finger_links(sawyer)
    whole, alone = kinematic_render(sawyer, cam, q, g0)[0], kinematic_render(sawyer, cam, q, g0, links=list(fingers))[0]
    assert np.isin(alone, [-1, *fingers]).all() and (alone >= 0).sum() > 50  # a subset of links is drawn alone
    assert np.all(alone[np.isin(whole, list(fingers))] >= 0)
    truth = [3, 17, 30, len(grid) - 2]
    for k in truth:  # within 0.5 mm of each joint: at the end of its travel one finger moves 0.5 mm a step
        p = colours.probability(picture(sawyer, cam, q, rng, grid[k]))
        for coarse in (1, COARSE_OPENINGS):
            np.testing.assert_allclose(grid[best_opening(sawyer, cam, q, grid, p, fingers, coarse)], grid[k],
                                       atol=0.5e-3 + 1e-9)
    frames = np.stack([picture(sawyer, cam, q, rng, grid[k]) for k in [0, *truth]])
    video = Video(frames, 10.0, name="closing", camera=cam, q=np.tile(q, (5, 1)))
    found = tracker._outline_openings(np.tile(q, (5, 1)), g0, video, colours)
    np.testing.assert_allclose(found, grid[[0, *truth]], atol=0.5e-3 + 1e-9)
