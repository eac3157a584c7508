"""Scripted-expert demos: action-free videos with depth, masks, joints and camera, saved atomically."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.camera import Camera  # noqa: E402
from ecflow_opt.sim.demos import collect_demos, load_demo, record_demo, save_demo  # noqa: E402


def test_record_save_load_round_trip(tmp_path):
    demo = record_demo("button-press", 5, width=160, height=120, every=10)
    assert demo.success
    F = demo.n_frames
    assert demo.rgb.shape == (F, 120, 160, 3) and demo.rgb.dtype == np.uint8
    assert demo.depth.shape == demo.robot_mask.shape == (F, 120, 160)
    assert demo.q.shape == (F, 7) and demo.gripper.shape == (F,)
    assert np.all(np.diff(demo.step) > 0) and demo.step[0] == 0
    assert demo.robot_mask[0].sum() > 500 and np.all(np.isfinite(demo.depth))
    path = save_demo(demo, tmp_path)
    assert path.name == "button-press_seed5.npz" and not list(tmp_path.glob("*.tmp*"))
    back = load_demo(path)
    np.testing.assert_array_equal(back.rgb, demo.rgb)
    np.testing.assert_array_equal(back.robot_mask, demo.robot_mask)
    assert back.instruction == "press the button" and back.success
    cam = Camera.from_dict(back.camera)
    assert (cam.width, cam.height) == (160, 120)
    with np.load(path) as z:
        assert not any("action" in k for k in z.files)  # no action labels in the training data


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
