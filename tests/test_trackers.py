"""Trackers: Lucas-Kanade on known sub-pixel motion and occlusion, the simulator oracle against the
segmentation, LK against the oracle on a Meta-World video, and the CoTracker hook."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ecflow_opt.data.build import BuildConfig, episode_from_video
from ecflow_opt.data.trackers import CoTrackerTracker, LucasKanadeTracker, OracleTracker
from ecflow_opt.data.tracking import make_tracker
from ecflow_opt.data.video import Video
from ecflow_opt.errors import InvalidInputError, MissingDependencyError


def textured_shift_video(shifts: np.ndarray, W: int = 96, H: int = 72, seed: int = 0) -> Video:
    """A smooth random texture translated by ``shifts`` (F, 2) pixels (sub-pixel, bilinear)."""
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.uniform(0, 255, (H * 2, W * 2)).astype(np.float32), (0, 0), 2.0)
    frames = []
    for dx, dy in shifts:
        M = np.float32([[1, 0, dx], [0, 1, dy]])
        img = cv2.warpAffine(base, M, (W * 2, H * 2), flags=cv2.INTER_LINEAR)[H // 2 : H // 2 + H, W // 2 : W // 2 + W]
        frames.append(np.repeat(np.clip(img, 0, 255).astype(np.uint8)[..., None], 3, axis=2))
    return Video(np.stack(frames), 30.0, name="shift")


def test_lk_follows_known_subpixel_motion():
    shifts = np.cumsum(np.full((10, 2), [0.7, -0.4]), axis=0) - [0.7, -0.4]
    video = textured_shift_video(shifts)
    u, v = np.meshgrid(np.arange(24, 72, 6), np.arange(20, 52, 6))
    q = np.column_stack([u.ravel(), v.ravel()]).astype(float)
    tracks = LucasKanadeTracker().track(video, q)
    assert tracks.shape == (len(q), 10, 3)
    err = np.linalg.norm(tracks[..., :2] - (q[:, None] + shifts[None]), axis=-1)
    assert np.median(err) < 0.1 and err.max() < 0.5
    assert tracks[..., 2].mean() > 0.95


def test_lk_marks_occluded_points_invisible():
    shifts = np.zeros((6, 2))
    video = textured_shift_video(shifts)
    frames = video.frames.copy()
    frames[3:, :, :48] = 128  # a flat occluder over the left half from frame 3 on
    video = video.replace(frames=frames)
    q = np.array([[20.0, 30.0], [30.0, 40.0], [70.0, 30.0], [80.0, 40.0]])
    vis = LucasKanadeTracker().track(video, q)[..., 2]
    assert np.all(vis[:, :3] == 1)
    assert np.all(vis[:2, 3:] == 0) and np.all(vis[2:, 3:] == 1)


def test_oracle_points_stay_on_their_body(demo_video):
    """Where the oracle says a point is visible, the simulator's segmentation shows the point's own body."""
    v = demo_video
    ys, xs = np.nonzero(v.robot_mask[0])
    pick = np.random.default_rng(0).choice(len(xs), 300, replace=False)
    q = np.column_stack([xs[pick], ys[pick]]).astype(float)
    tracks = OracleTracker().track(v, q)
    np.testing.assert_array_equal(tracks[:, 0, :2], q)
    body0 = v.body_index[0][ys[pick], xs[pick]]
    vis = tracks[..., 2] > 0.5
    n, f = np.nonzero(vis[:, 1:])
    f = f + 1
    px = np.rint(tracks[n, f, :2]).astype(int)
    assert (v.body_index[f, px[:, 1], px[:, 0]] == body0[n]).mean() > 0.97
    moved = np.linalg.norm(tracks[:, -1, :2] - q, axis=1)
    assert np.percentile(moved, 90) > 5  # the arm really moves in this video


def test_lk_against_the_oracle_on_a_metaworld_video(demo_video):
    """The dataset's query points (1024, spread over links) on button-press seed 100, 320x240, every frame:
    measured median error of oracle-visible points 1.59 px and visibility agreement 0.837 (see
    benchmarks/flow_data.py for all tasks); the bounds leave a margin."""
    ep = episode_from_video(demo_video, BuildConfig(tracker="oracle", mask="simulator", n_points=1024))
    oracle = ep.tracks
    lk = LucasKanadeTracker().track(demo_video, oracle[:, 0, :2])
    seen = oracle[:, 1:, 2] > 0.5
    err = np.linalg.norm(lk[:, 1:, :2] - oracle[:, 1:, :2], axis=-1)
    print(f"LK vs oracle: median {np.median(err[seen]):.3f} px, agreement {((lk[:, 1:, 2] > 0.5) == seen).mean():.3f}")
    assert np.median(err[seen]) < 2.0
    assert ((lk[:, 1:, 2] > 0.5) == seen).mean() > 0.8


def test_tracker_inputs_and_hooks(tmp_path, demo_video):
    plain = Video(demo_video.frames[:3], 80.0, name="plain")
    with pytest.raises(InvalidInputError, match="lacks camera, depth, body_index, body_pose"):
        OracleTracker().track(plain, np.array([[10.0, 10.0]]))
    with pytest.raises(InvalidInputError, match="not on the robot"):
        OracleTracker().track(demo_video, np.array([[0.0, 0.0]]))
    with pytest.raises(InvalidInputError, match="inside the 320x240 image"):
        LucasKanadeTracker().track(plain, np.array([[400.0, 10.0]]))
    with pytest.raises(InvalidInputError, match=r"\[N >= 1, 2\]"):
        LucasKanadeTracker().track(plain, np.zeros((0, 2)))
    with pytest.raises(InvalidInputError, match="unknown tracker"):
        make_tracker("sift")
    with pytest.raises(InvalidInputError, match="local checkpoint"):
        make_tracker("cotracker")
    with pytest.raises(InvalidInputError, match="checkpoint not found"):
        CoTrackerTracker(tmp_path / "cotracker.pth")
    (tmp_path / "cotracker.pth").write_bytes(b"weights")
    try:
        import cotracker  # noqa: F401
    except ImportError:
        with pytest.raises(MissingDependencyError, match="cotracker"):
            CoTrackerTracker(tmp_path / "cotracker.pth")


@pytest.mark.slow
def test_kinematic_refinement_beats_lucas_kanade_against_the_oracle(demo_video):
    """On a recorded Meta-World video with simulator truth, the refinement (camera and frame-0 state only:
    every later joint state is NaN) tracks closer to the oracle than Lucas-Kanade, occluded points included,
    and within the bar for training tracks (median 1 px, 90th percentile 3 px, visibility agreement 0.9)."""
    from ecflow_opt.data import KinematicRefinedTracker, Video, sample_points

    video = demo_video
    queries = sample_points(video.robot_mask[0], 300, np.random.default_rng(0), video.body_index[0].astype(int))
    truth = OracleTracker().track(video, queries)
    q, g = np.full_like(video.q, np.nan), np.full_like(video.gripper, np.nan)
    q[0], g[0] = video.q[0], video.gripper[0]
    blind = Video(video.frames, video.fps, name=video.name, camera=video.camera, q=q, gripper=g)
    seen = truth[:, 1:, 2] > 0.5
    errors, agreement = {}, {}
    for tracker in (LucasKanadeTracker(), KinematicRefinedTracker("sawyer")):
        tracks = tracker.track(blind, queries)
        err = np.linalg.norm(tracks[:, 1:, :2] - truth[:, 1:, :2], axis=-1)
        errors[tracker.name] = (np.median(err[seen]), np.percentile(err[seen], 90))
        agreement[tracker.name] = ((tracks[:, 1:, 2] > 0.5) == seen).mean()
    assert errors["lk+kinematic"][0] < errors["lk"][0] and errors["lk+kinematic"][1] < errors["lk"][1]
    assert agreement["lk+kinematic"] > agreement["lk"]
    # the bar for training tracks (button-press seed 100 measured 0.10 px / 0.70 px / 0.960)
    assert errors["lk+kinematic"][0] < 1.0 and errors["lk+kinematic"][1] < 3.0 and agreement["lk+kinematic"] > 0.9
    assert (~seen).mean() > 0.05  # the video has occluded points, and their visibility is judged too
    assert tracker.last_separation > 0.9  # the red arm's outline is seen: the outline step ran


@pytest.mark.slow
def test_kinematic_refinement_laid_on_a_depth_sensor(demo_video):
    """With depth (the simulator's through the D400-class sensor model), every frame's fit is laid on the depth
    instead of the outline: on the same video and queries, within the bar for training tracks."""
    from ecflow_opt.data import KinematicRefinedTracker, Video, sample_points
    from ecflow_opt.sim.depth_noise import DepthSensor

    video, sensor = demo_video, DepthSensor()
    queries = sample_points(video.robot_mask[0], 300, np.random.default_rng(0), video.body_index[0].astype(int))
    truth = OracleTracker().track(video, queries)
    q, g = np.full_like(video.q, np.nan), np.full_like(video.gripper, np.nan)
    q[0], g[0] = video.q[0], video.gripper[0]
    depth = np.stack([sensor.measure(d, f, seed=t)
                      for t, (d, f) in enumerate(zip(video.depth, video.frames, strict=True))])
    seen_depth = Video(video.frames, video.fps, name=video.name, camera=video.camera, q=q, gripper=g, depth=depth)
    tracker = KinematicRefinedTracker("sawyer")
    tracks = tracker.track(seen_depth, queries)
    seen = truth[:, 1:, 2] > 0.5
    err = np.linalg.norm(tracks[:, 1:, :2] - truth[:, 1:, :2], axis=-1)[seen]
    assert np.median(err) < 1.0 and np.percentile(err, 90) < 3.0
    assert ((tracks[:, 1:, 2] > 0.5) == seen).mean() > 0.9
    assert tracker.last_separation is None  # no colour model: the outline step did not run


def test_kinematic_refinement_needs_the_robot_camera_and_first_state():
    from ecflow_opt.data import KinematicRefinedTracker, Video

    with pytest.raises(InvalidInputError, match="--robot"):
        make_tracker("lk+kinematic")
    assert make_tracker("lk+kinematic", robot="sawyer").name == "lk+kinematic"
    frames = np.zeros((3, 24, 32, 3), np.uint8)
    with pytest.raises(InvalidInputError, match="frame-0 joint state"):
        KinematicRefinedTracker("sawyer").track(Video(frames, 10.0, name="v"), np.array([[3.0, 4.0]]))
    for bad in (-1.0, float("nan")):
        with pytest.raises(InvalidInputError, match="orientation_prior"):
            KinematicRefinedTracker("sawyer", orientation_prior=bad)


def test_the_hand_prior_is_lighter_where_the_fit_is_laid_on_depth():
    """The depth sees a turned hand: there the prior defaults to the lighter λ; an explicit λ is kept."""
    from ecflow_opt.data import KinematicRefinedTracker, Video
    from ecflow_opt.data.frame_fit import ORIENTATION_PRIOR_PX2
    from ecflow_opt.data.kinematic_tracker import ORIENTATION_PRIOR_ON_DEPTH_PX2

    frames = np.zeros((3, 24, 32, 3), np.uint8)
    plain = Video(frames, 10.0, name="v")
    with_depth = Video(frames, 10.0, name="v", depth=np.ones((3, 24, 32)))
    tracker = KinematicRefinedTracker("sawyer")
    assert tracker.orientation_prior_for(plain) == ORIENTATION_PRIOR_PX2
    assert tracker.orientation_prior_for(with_depth) == ORIENTATION_PRIOR_ON_DEPTH_PX2 < ORIENTATION_PRIOR_PX2
    assert KinematicRefinedTracker("sawyer", depth_fit=False).orientation_prior_for(with_depth) == ORIENTATION_PRIOR_PX2
    assert KinematicRefinedTracker("sawyer", orientation_prior=3.0).orientation_prior_for(with_depth) == 3.0
