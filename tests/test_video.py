"""Videos: validation at construction, the .npz container, and reading video files and image folders."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ecflow_opt.camera import Camera
from ecflow_opt.data.video import Video, read_video, save_video
from ecflow_opt.errors import InvalidInputError


def moving_square(F: int = 6, W: int = 64, H: int = 48) -> np.ndarray:
    frames = np.zeros((F, H, W, 3), dtype=np.uint8)
    for f in range(F):
        frames[f, 10:26, 5 + 4 * f : 21 + 4 * f] = (200, 80, 30)
    return frames


def test_bad_videos_raise_clear_errors():
    frames = moving_square()
    with pytest.raises(InvalidInputError, match="uint8"):
        Video(frames.astype(float), 30)
    with pytest.raises(InvalidInputError, match="F >= 2"):
        Video(frames[:1], 30)
    with pytest.raises(InvalidInputError, match="fps"):
        Video(frames, 0)
    with pytest.raises(InvalidInputError, match="depth must have shape"):
        Video(frames, 30, depth=np.ones((6, 10, 10)))
    with pytest.raises(InvalidInputError, match="q must have shape"):
        Video(frames, 30, q=np.zeros((5, 7)))
    cam = Camera.from_fov(45, 32, 24, np.eye(4))
    with pytest.raises(InvalidInputError, match="camera is 32x24"):
        Video(frames, 30, camera=cam)


def test_npz_round_trip(tmp_path):
    frames = moving_square()
    cam = Camera.from_fov(45, 64, 48, np.eye(4))
    v = Video(frames, 12.5, "push", "clip", cam, q=np.arange(12.0).reshape(6, 2), depth=np.ones((6, 48, 64)),
              meta={"seed": 3})
    path = save_video(v, tmp_path / "clip.npz")
    back = read_video(path)
    np.testing.assert_array_equal(back.frames, frames)
    np.testing.assert_array_equal(back.q, v.q)
    assert back.robot_mask is None and back.body_pose is None
    assert (back.fps, back.instruction, back.name, back.meta) == (12.5, "push", "clip", {"seed": 3})
    np.testing.assert_allclose(back.camera.K, cam.K)
    with pytest.raises(InvalidInputError, match=".npz"):
        save_video(v, tmp_path / "clip.mp4")


def test_reads_mp4_gif_and_image_folders(tmp_path):
    import imageio.v3 as iio

    frames = moving_square()
    writer = cv2.VideoWriter(str(tmp_path / "a.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    for f in frames:
        writer.write(f[..., ::-1].copy())
    writer.release()
    v = read_video(tmp_path / "a.avi")
    assert v.n_frames == 6 and v.size == (64, 48) and v.fps == pytest.approx(20.0)
    assert np.abs(v.frames.astype(int) - frames).mean() < 8  # lossy codec, same content
    iio.imwrite(tmp_path / "b.gif", frames, duration=50, loop=0)
    g = read_video(tmp_path / "b.gif")
    assert g.n_frames == 6 and g.fps == pytest.approx(20.0)
    folder = tmp_path / "c"
    folder.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"{i:03d}.png"), f[..., ::-1])
    with pytest.raises(InvalidInputError, match="pass fps"):
        read_video(folder)
    c = read_video(folder, fps=10, instruction="slide")
    np.testing.assert_array_equal(c.frames, frames)
    assert c.name == "c" and c.instruction == "slide"


def test_unreadable_sources(tmp_path):
    with pytest.raises(InvalidInputError, match="no video"):
        read_video(tmp_path / "missing.mp4")
    (tmp_path / "notes.txt").write_text("hi")
    with pytest.raises(InvalidInputError, match="not a video"):
        read_video(tmp_path / "notes.txt")
    (tmp_path / "broken.npz").write_bytes(b"garbage")
    with pytest.raises(InvalidInputError, match="not a readable"):
        read_video(tmp_path / "broken.npz")
