"""Rollout media: videos written by write_video read back as the frames given."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.data.video import read_video
from ecflow_opt.errors import InvalidInputError

pytest.importorskip("cv2")
from ecflow_opt.sim.recorder import write_video  # noqa: E402


def _frames() -> np.ndarray:
    """Smooth moving gradients (what video codecs are built for), 9 frames of 96x64."""
    v, u = np.mgrid[0:64, 0:96]
    out = [np.stack([(u * 2 + 8 * f) % 256, (v * 3) % 256, np.full_like(u, 30 * f % 256)], -1) for f in range(9)]
    return np.asarray(out, dtype=np.uint8)


@pytest.mark.parametrize("suffix, tolerance", [(".mp4", 6.0), (".gif", 12.0)])
def test_videos_read_back(tmp_path, suffix, tolerance):
    frames = _frames()
    path = write_video(frames, tmp_path / f"v{suffix}", fps=20.0)
    back = read_video(path).frames
    assert back.shape == frames.shape
    assert np.abs(back.astype(float) - frames).mean() < tolerance


def test_bad_videos_are_refused(tmp_path):
    with pytest.raises(InvalidInputError, match="mp4 or .gif"):
        write_video(_frames(), tmp_path / "v.avi", fps=20.0)
    with pytest.raises(InvalidInputError, match=r"\(F, H, W, 3\)"):
        write_video(np.zeros((4, 8, 8), np.uint8), tmp_path / "v.mp4", fps=20.0)
