"""The training view: normalised coordinates, uniformly spaced frames, visible start points, seeded samples."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

from ecflow_opt.data.store import Episode, FlowDataset, downsample  # noqa: E402
from ecflow_opt.data.training import FlowTrainingSet, normalise_uv, pixels_from_normalised  # noqa: E402
from ecflow_opt.errors import InvalidInputError  # noqa: E402


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    ds = FlowDataset.create(tmp_path_factory.mktemp("train") / "ds", small_size=(32, 24))
    rng = np.random.default_rng(0)
    for i, F in enumerate((20, 31)):
        frames = rng.integers(0, 255, (F, 48, 64, 3), dtype=np.uint8)
        uv = rng.uniform(0, 47, (50, F, 2))
        vis = np.ones((50, F, 1))
        vis[:10, :5] = 0  # ten points hidden for the first five frames
        ds.add(Episode(f"ep{i}", frames, downsample(frames, (32, 24)), np.concatenate([uv, vis], -1).astype(np.float32),
                       np.ones((48, 64), bool), f"task {i}", 80.0))
    return ds


@settings(max_examples=50, deadline=None)
@given(u=st.floats(-0.5, 319.5), v=st.floats(-0.5, 239.5))
def test_normalisation_round_trip(u, v):
    x = normalise_uv(np.array([u, v]), (320, 240))
    assert np.all(np.abs(x) <= 1 + 1e-12)
    np.testing.assert_allclose(pixels_from_normalised(x, (320, 240)), [u, v], atol=1e-9)
    np.testing.assert_allclose(normalise_uv(np.array([-0.5, 239.5]), (320, 240)), [-1, 1])


def test_samples_hold_the_stored_tracks(dataset):
    ts = FlowTrainingSet(dataset, horizon=8, n_points=16, samples_per_episode=2)
    assert len(ts) == 4
    item = ts[1]
    ep = dataset.load("ep1")
    assert item["image"].shape == item["goal"].shape == (3, 24, 32) and item["tracks"].shape == (16, 9, 3)
    frames = item["frames"].numpy()
    np.testing.assert_array_equal(frames, np.round(np.linspace(0, 30, 9)).astype(int))
    np.testing.assert_allclose(item["image"].numpy(), ep.frames_small[0].transpose(2, 0, 1) / 127.5 - 1, atol=1e-6)
    np.testing.assert_allclose(item["goal"].numpy(), ep.frames_small[-1].transpose(2, 0, 1) / 127.5 - 1, atol=1e-6)
    uv = pixels_from_normalised(item["tracks"][..., :2].numpy(), (64, 48))
    rows = [np.flatnonzero(np.all(np.abs(ep.tracks[:, 0, :2] - p) < 1e-3, axis=1))[0] for p in uv[:, 0]]
    np.testing.assert_allclose(uv, ep.tracks[rows][:, frames, :2], atol=1e-4)
    assert item["instruction"] == "task 1" and item["episode"] == "ep1"


def test_random_starts_take_points_visible_at_the_start(dataset):
    ts = FlowTrainingSet(dataset, horizon=4, n_points=45, start="random", samples_per_episode=20)
    starts = []
    for i in range(len(ts)):
        item = ts[i]
        frames = item["frames"].numpy()
        assert frames[-1] == dataset.load(item["episode"]).n_frames - 1 and np.all(np.diff(frames) >= 0)
        assert np.all(item["tracks"][:, 0, 2].numpy() == 1)  # sampled among points visible at the start
        starts.append(frames[0])
    assert len(set(starts)) > 5


def test_samples_are_seeded_by_epoch(dataset):
    a = FlowTrainingSet(dataset, n_points=8, seed=3)
    b = FlowTrainingSet(dataset, n_points=8, seed=3)
    torch.testing.assert_close(a[0]["tracks"], b[0]["tracks"])
    b.set_epoch(1)
    assert not torch.equal(a[0]["tracks"], b[0]["tracks"])


def test_shifted_samples_move_image_goal_and_tracks_together(dataset):
    plain = FlowTrainingSet(dataset, n_points=16, samples_per_episode=30, seed=2)
    moved = FlowTrainingSet(dataset, n_points=16, samples_per_episode=30, seed=2, shift=3)
    offsets = set()
    for i in range(len(plain)):
        a, b = plain[i], moved[i]
        d = (b["tracks"][..., :2] - a["tracks"][..., :2]).numpy() * np.array([32, 24]) / 2.0  # model-copy pixels
        dx, dy = np.round(d[0, 0]).astype(int)
        np.testing.assert_allclose(d, np.broadcast_to([dx, dy], d.shape), atol=1e-4)  # one offset for all
        assert max(abs(dx), abs(dy)) <= 3
        torch.testing.assert_close(b["tracks"][..., 2], a["tracks"][..., 2])
        for key in ("image", "goal"):  # pixel (u, v) of the shifted copy is pixel (u - dx, v - dy) of the plain one
            inner = b[key][:, 3 + dy : 21 + dy, 3 + dx : 29 + dx]
            torch.testing.assert_close(inner, a[key][:, 3:21, 3:29])
        offsets.add((dx, dy))
    assert len(offsets) > 10 and (0, 0) != min(offsets)
    with pytest.raises(InvalidInputError, match="shift"):
        FlowTrainingSet(dataset, shift=-1)


def test_bad_requests(dataset):
    with pytest.raises(InvalidInputError, match="shorter than horizon"):
        FlowTrainingSet(dataset, horizon=25)
    with pytest.raises(InvalidInputError, match="not in"):
        FlowTrainingSet(dataset, episodes=["nope"])
    with pytest.raises(InvalidInputError, match="start"):
        FlowTrainingSet(dataset, start="middle")
    with pytest.raises(IndexError):
        FlowTrainingSet(dataset)[5]


def test_the_longest_frame_interval_is_that_of_a_sample_spanning_an_episode(dataset):
    """Over episodes of 20 and 31 frames at 80 fps, T = 8: the 31-frame episode's samples from frame 0 step
    round(30 j / 8), at most 4 frames, so 4 / 80 s; the same as the training set's own frame indices give."""
    from ecflow_opt.data.training import longest_frame_interval_s

    assert longest_frame_interval_s(dataset, 8) == pytest.approx(4 / 80)
    view = FlowTrainingSet(dataset, horizon=8, n_points=8)
    gaps = [np.diff(view.frame_indices(ep.n_frames, 0)).max() / ep.fps for ep in dataset]
    assert longest_frame_interval_s(dataset, 8) == pytest.approx(max(gaps))
    with pytest.raises(InvalidInputError, match="horizon"):
        longest_frame_interval_s(dataset, 0)
