"""``ecflow demo``: the released model drives a Meta-World episode to success and the media it writes are real."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ecflow_opt.cli import main as cli
from ecflow_opt.errors import InvalidInputError


@pytest.mark.slow
def test_synthetic_demo_runs(capsys):
    assert cli(["demo", "--synthetic", "--robot", "franka"]) == 0
    out = capsys.readouterr().out
    assert "full" in out and "TOPP-RA" in out


@pytest.mark.slow
def test_released_model_opens_the_door(tmp_path, capsys):
    """The README's run command: the released checkpoint, door-open seed 0 (held out of training), full mode.
    The rollout's first frame is the scene's own render; the overlay is an image; the record says success."""
    pytest.importorskip("metaworld")
    pytest.importorskip("torch")
    cv2 = pytest.importorskip("cv2")
    from ecflow_opt.data.video import read_video
    from ecflow_opt.display import upright_image
    from ecflow_opt.learn.checkpoint import file_sha256
    from ecflow_opt.sim.scene import Scene

    assert cli(["demo", "--task", "door-open", "--seed", "0", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert "door-open seed 0: success" in printed
    record = json.loads((tmp_path / "door-open_seed0_result.json").read_text())
    assert record["success"] and record["flow"] == "model" and record["checkpoint"].endswith("model.pt")
    frames = read_video(tmp_path / "door-open_seed0.mp4").frames
    assert len(frames) == 1 + record["steps"] // 4  # every fourth control step, plus the first
    with Scene("door-open", 0) as scene:
        first = upright_image(scene.render_rgb(), scene.camera())  # the video is shown right side up
    assert np.abs(frames[0].astype(float) - first).mean() < 4.0  # mp4 is lossy; another scene differs by > 20
    assert record["checkpoint_sha256"] == file_sha256(record["checkpoint"]) and record["code_version"]
    overlay = cv2.imread(str(tmp_path / "door-open_seed0_flow.png"))
    assert overlay is not None and overlay.shape[0] > 100


def test_demo_refuses_a_missing_checkpoint(tmp_path, capsys):
    pytest.importorskip("metaworld")
    pytest.importorskip("torch")
    assert cli(["demo", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path)]) == 2
    assert "error:" in capsys.readouterr().err
    from ecflow_opt.demo import run_metaworld_demo

    with pytest.raises(InvalidInputError, match="flow must be one of"):
        run_metaworld_demo(flow="nearest", out=tmp_path)


@pytest.mark.slow
def test_robosuite_demo_writes_a_joint_level_rollout(tmp_path, capsys):
    """`ecflow demo --suite robosuite --task lift` (the oracle's flow by default; task names case aside): the
    Panda lifts the cube at the joint level; the video's first frame is the scene's render, one frame per 33
    ticks."""
    pytest.importorskip("robosuite")
    from ecflow_opt.data.video import read_video
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    assert cli(["demo", "--suite", "robosuite", "--task", "lift", "--seed", "2", "--out", str(tmp_path)]) == 0
    assert "Lift seed 2: success" in capsys.readouterr().out
    record = json.loads((tmp_path / "Lift_seed2_result.json").read_text())
    assert record["success"] and record["refused_commands"] == 0 and record["code_version"]
    frames = read_video(tmp_path / "Lift_seed2.mp4").frames
    assert len(frames) == 1 + record["ticks"] // 33
    with RobosuiteScene("Lift", 2) as scene:
        first = scene.render_rgb()
    assert np.abs(frames[0].astype(float) - first).mean() < 4.0
    assert (tmp_path / "Lift_seed2_flow.png").is_file()


@pytest.mark.slow
def test_robosuite_demo_runs_the_released_robosuite_model(tmp_path):
    """`ecflow demo --suite robosuite --flow model` runs the robosuite release under realistic perception: the
    record names the checkpoint's SHA-256, and the rollout and the predicted flow are written."""
    pytest.importorskip("robosuite")
    pytest.importorskip("torch")
    from ecflow_opt.demo import ROBOSUITE_CHECKPOINT
    from ecflow_opt.learn.checkpoint import file_sha256

    assert cli(["demo", "--suite", "robosuite", "--task", "Lift", "--seed", "1", "--flow", "model",
                "--out", str(tmp_path)]) == 0
    record = json.loads((tmp_path / "Lift_seed1_result.json").read_text())
    assert record["flow"] == "model" and record["perception"] == "realistic"
    assert record["checkpoint_sha256"] == file_sha256(ROBOSUITE_CHECKPOINT) and record["refused_commands"] == 0
    assert (tmp_path / "Lift_seed1.mp4").is_file() and (tmp_path / "Lift_seed1_flow.png").is_file()
