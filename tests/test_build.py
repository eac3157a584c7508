"""From videos to datasets: one episode from a demo, resumable builds, and the ``ecflow data`` commands."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.data.build import BuildConfig, build_dataset, episode_from_video
from ecflow_opt.data.store import open_dataset
from ecflow_opt.data.video import save_video
from ecflow_opt.errors import InvalidInputError


@pytest.mark.slow
def test_episode_from_a_simulated_demo(demo_video):
    ep = episode_from_video(demo_video, BuildConfig(tracker="oracle", mask="simulator", n_points=200,
                                                    small_size=(64, 48)))
    F = demo_video.n_frames
    assert ep.tracks.shape == (200, F, 3) and ep.frames_small.shape == (F, 48, 64, 3)
    px = ep.tracks[:, 0, :2].astype(int)
    assert np.all(demo_video.robot_mask[0][px[:, 1], px[:, 0]])
    np.testing.assert_array_equal(ep.q0, demo_video.q[0])
    assert (ep.tracker, ep.mask, ep.spread) == ("oracle", "simulator", "links")
    again = episode_from_video(demo_video, BuildConfig(tracker="oracle", mask="simulator", n_points=200,
                                                       small_size=(64, 48)))
    np.testing.assert_array_equal(again.tracks, ep.tracks)  # seeded by the config and the episode name
    kin = episode_from_video(demo_video, BuildConfig(tracker="lk", mask="kinematic", robot="sawyer", n_points=50,
                                                     small_size=(64, 48)))
    assert kin.mask == "kinematic" and kin.tracks.shape == (50, F, 3)


def test_build_resumes_and_the_cli_builds_and_verifies(tmp_path, demo_video, capsys):
    from ecflow_opt.cli import main

    videos = tmp_path / "videos"
    short = demo_video.replace(frames=demo_video.frames[:20], depth=demo_video.depth[:20], q=demo_video.q[:20],
                               gripper=demo_video.gripper[:20], robot_mask=demo_video.robot_mask[:20],
                               body_index=demo_video.body_index[:20], body_pose=demo_video.body_pose[:20])
    save_video(short, videos / "a.npz")
    save_video(short.replace(name="b", instruction=""), videos / "b.npz")
    with pytest.raises(InvalidInputError, match="has no instruction"):
        build_dataset([videos / "b.npz"], tmp_path / "no_instruction", BuildConfig(n_points=10), progress=False)
    rc = main(["data", "build", str(videos), "--tracker", "lk", "--points", "64", "--small-size", "64x48",
               "--instruction", "press the button", "--out", str(tmp_path / "ds")])
    assert rc == 0 and "2 episodes in" in capsys.readouterr().out
    ds = open_dataset(tmp_path / "ds", verify=True)
    assert ds.names == ["a", "b"] and ds.load("b").instruction == "press the button"
    assert ds.load("a").instruction == "press the button" and ds.load("a").tracker == "lk"
    stamp = (tmp_path / "ds" / "episodes" / "a" / "zarr.json").stat().st_mtime_ns
    build_dataset([videos / "a.npz"], tmp_path / "ds", BuildConfig(n_points=64, small_size=(64, 48)), progress=False)
    assert (tmp_path / "ds" / "episodes" / "a" / "zarr.json").stat().st_mtime_ns == stamp  # skipped, not rebuilt
    assert main(["data", "info", str(tmp_path / "ds"), "--verify"]) == 0
    assert "verified 2 episodes" in capsys.readouterr().out
    assert main(["data", "build", str(tmp_path / "nothing"), "--out", str(tmp_path / "x")]) == 2
    assert "not a folder of videos" in capsys.readouterr().err


@pytest.mark.slow
def test_collect_metaworld(tmp_path, capsys):
    pytest.importorskip("metaworld")
    from ecflow_opt.cli import main
    from ecflow_opt.sim.collect import collect_metaworld

    rc = main(["data", "collect-metaworld", "--tasks", "handle-press", "--episodes", "1", "--workers", "1",
               "--camera", "corner,corner3", "--width", "80", "--height", "60", "--small-size", "40x30",
               "--points", "32", "--out", str(tmp_path / "mw")])
    assert rc == 0 and "2 episodes in" in capsys.readouterr().out
    ds = open_dataset(tmp_path / "mw", verify=True)
    ep, other = ds.load("handle-press_seed100"), ds.load("handle-press_corner3_seed100")
    assert ep.meta["success"] and ep.instruction == "press the handle down" and ep.tracker == "oracle"
    assert ep.camera is not None and ep.q0.shape == (7,) and ep.gripper0.shape == (2,)
    assert (ep.meta["camera_name"], other.meta["camera_name"]) == ("corner", "corner3") and other.meta["success"]
    assert np.linalg.norm(ep.camera.T_world_camera[:3, 3] - other.camera.T_world_camera[:3, 3]) > 0.3
    assert "ecflow data collect-metaworld" in (tmp_path / "mw" / "README.md").read_text()
    again = collect_metaworld(["handle-press"], [100], tmp_path / "mw", BuildConfig(tracker="oracle",
                              mask="simulator", n_points=32, small_size=(40, 30)), progress=False,
                              cameras=("corner", "corner3"), width=80, height=60)
    assert again.names == ["handle-press_corner3_seed100", "handle-press_seed100"]


@pytest.mark.slow
def test_collect_robosuite_with_the_realistic_tracker(tmp_path, capsys):
    """A Lift demo at the joint level, masked and tracked from what a camera and the arm's own model give."""
    pytest.importorskip("robosuite")
    import numpy as np

    from ecflow_opt.cli import main

    rc = main(["data", "collect-robosuite", "--tasks", "Lift", "--episodes", "1", "--points", "64",
               "--small-size", "40x30", "--out", str(tmp_path / "rs"), "--keep-videos", str(tmp_path / "videos"),
               "--every-ticks", "100"])
    assert rc == 0 and "1 episodes in" in capsys.readouterr().out
    ep = open_dataset(tmp_path / "rs", verify=True).load("Lift_seed100")
    assert ep.meta["success"] and ep.instruction == "lift the red cube"
    assert (ep.tracker, ep.mask) == ("lk+kinematic", "kinematic")
    assert ep.q0.shape == (7,) and ep.gripper0.shape == (2,)
    from ecflow_opt.data.video import read_video

    video = read_video(tmp_path / "videos" / "Lift_seed100.npz")
    assert video.fps == pytest.approx(10.0) and video.n_frames == ep.frames.shape[0]
    # the queries start on the robot as the simulator's segmentation has it: the kinematic mask drops what the
    # depth shows hidden (the Panda's mount behind Lift's table; without it 45 % of them were on the table)
    u0, v0 = np.rint(ep.tracks[:, 0, :2]).astype(int).T
    assert video.robot_mask[0, v0, u0].mean() > 0.9
    # rebuilt from the kept recording, its depth through the sensor model: the same frames, not recorded again,
    # and the mask keeps only pixels the sensor reports (it drops some of the robot's edges and dark parts)
    rc = main(["data", "collect-robosuite", "--tasks", "Lift", "--episodes", "1", "--points", "64",
               "--small-size", "40x30", "--out", str(tmp_path / "rs2"), "--from-videos", str(tmp_path / "videos"),
               "--depth-sensor", "d435"])
    assert rc == 0
    again = open_dataset(tmp_path / "rs2", verify=True).load("Lift_seed100")
    from ecflow_opt.sim.depth_noise import DepthSensor

    assert np.array_equal(np.asarray(again.frames), np.asarray(ep.frames))
    reported = DepthSensor().measure(video.depth[0], video.frames[0], seed=0) > 0
    mask, before = np.asarray(again.mask0), np.asarray(ep.mask0)
    assert not np.any(mask & ~reported) and mask.sum() < before.sum()


def test_config_errors():
    with pytest.raises(InvalidInputError, match="tracker"):
        BuildConfig(tracker="sift")
    with pytest.raises(InvalidInputError, match="mask"):
        BuildConfig(mask="magic")
    with pytest.raises(InvalidInputError, match="sam2_checkpoint"):
        BuildConfig(mask="sam2")


def test_collect_robosuite_refuses_a_bad_frame_period(tmp_path):
    pytest.importorskip("robosuite")
    from ecflow_opt.sim.robosuite_demos import collect_robosuite

    for every in (0, 2.5, "20"):
        with pytest.raises(InvalidInputError, match="every_ticks"):
            collect_robosuite(["Lift"], [100], tmp_path / "rs", progress=False, every_ticks=every)
    assert not (tmp_path / "rs").exists()
