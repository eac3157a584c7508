"""Scripted-expert demos: action-free videos with the simulator's truth, saved atomically."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.data.video import read_video, save_video  # noqa: E402
from ecflow_opt.sim.demos import collect_demos, load_demo, record_demo  # noqa: E402


def test_record_save_load_round_trip(tmp_path):
    demo = record_demo("button-press", 5, width=160, height=120, every=10)
    assert demo.meta["success"] and demo.meta["task"] == "button-press" and demo.name == "button-press_seed5"
    F = demo.n_frames
    assert demo.frames.shape == (F, 120, 160, 3) and demo.frames.dtype == np.uint8
    assert demo.depth.shape == demo.robot_mask.shape == demo.body_index.shape == (F, 120, 160)
    assert demo.q.shape == (F, 7) and demo.gripper.shape == (F, 2)
    assert demo.body_pose.shape == (F, len(demo.body_names), 4, 4) and "hand" in demo.body_names
    steps = np.array(demo.meta["steps"])
    assert np.all(np.diff(steps) > 0) and steps[0] == 0 and demo.fps == pytest.approx(8.0)
    assert demo.robot_mask[0].sum() > 500 and np.all(np.isfinite(demo.depth))
    np.testing.assert_array_equal(demo.robot_mask, demo.body_index >= 0)  # the mask is the robot bodies' pixels
    path = save_video(demo, tmp_path / f"{demo.name}.npz")
    assert not list(tmp_path.glob("*.tmp*"))
    back = load_demo(path)
    for key in ("frames", "robot_mask", "body_index", "body_pose", "q", "gripper", "depth"):
        np.testing.assert_array_equal(getattr(back, key), getattr(demo, key))
    assert back.instruction == "press the button" and back.meta == demo.meta and back.body_names == demo.body_names
    assert (back.camera.width, back.camera.height) == (160, 120)
    np.testing.assert_allclose(back.camera.K, demo.camera.K)
    with np.load(path) as z:
        assert not any("action" in k for k in z.files)  # no action labels in the training data
    assert read_video(path, instruction="push it").instruction == "push it"


def test_collect_skips_existing(tmp_path):
    paths = collect_demos(["button-press-v3"], [5], tmp_path, width=80, height=60, every=25)
    mtime = paths[0].stat().st_mtime_ns
    again = collect_demos(["button-press"], [5], tmp_path, width=80, height=60, every=25)
    assert again == paths and paths[0].stat().st_mtime_ns == mtime


def test_collect_demos_cli(tmp_path, capsys):
    from ecflow_opt.cli import main

    rc = main(["collect-demos", "--tasks", "button-press", "--seeds", "5", "--out", str(tmp_path),
               "--width", "80", "--height", "60", "--every", "25"])
    assert rc == 0 and (tmp_path / "button-press_seed5.npz").exists()
    assert "1 demos in" in capsys.readouterr().out
