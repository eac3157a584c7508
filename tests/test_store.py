"""The zarr flow dataset: round trip, atomic and resumable writes, and clear errors for damaged data."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest

from ecflow_opt.camera import Camera
from ecflow_opt.data.store import DatasetError, Episode, FlowDataset, downsample, open_dataset


def make_episode(name: str = "push_seed0", F: int = 7, N: int = 20, seed: int = 0) -> Episode:
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 255, (F, 48, 64, 3), dtype=np.uint8)
    tracks = np.concatenate([rng.uniform(0, 60, (N, F, 2)), rng.integers(0, 2, (N, F, 1))], axis=-1)
    mask = np.zeros((48, 64), dtype=bool)
    mask[10:30, 20:40] = True
    cam = Camera.from_fov(45, 64, 48, np.eye(4))
    return Episode(name, frames, downsample(frames, (32, 24)), tracks.astype(np.float32), mask, "push it", 80.0,
                   cam, np.arange(7.0), np.zeros(2), "oracle", "simulator", "links", {"task": "push", "seed": seed})


@pytest.fixture
def dataset(tmp_path):
    ds = FlowDataset.create(tmp_path / "ds", small_size=(32, 24))
    ds.add(make_episode())
    return ds


def test_round_trip(dataset):
    ep = make_episode()
    back = open_dataset(dataset.path, verify=True).load("push_seed0")
    for key in ("frames", "frames_small", "tracks", "mask0", "q0", "gripper0"):
        np.testing.assert_array_equal(getattr(back, key), getattr(ep, key))
    assert (back.instruction, back.fps, back.tracker, back.mask, back.spread, back.meta) == \
        ("push it", 80.0, "oracle", "simulator", "links", {"task": "push", "seed": 0})
    np.testing.assert_allclose(back.camera.T_world_camera, ep.camera.T_world_camera)
    assert dataset.names == ["push_seed0"] and len(dataset) == 1 and "push_seed0" in dataset
    assert dataset[ "push_seed0"].tracks.shape == (20, 7, 3)  # lazily read
    card = dataset.write_card("ecflow data build x --out ds").read_text()
    assert "episodes: 1" in card and "| push | 1 |" in card and "ecflow data build x" in card


def test_writes_are_atomic_and_resumable(dataset):
    with pytest.raises(DatasetError, match="exists already"):
        dataset.add(make_episode())
    # an interrupted write leaves its folder under .incomplete: not part of the dataset, reported on open
    stale = dataset.path / ".incomplete" / "pull_seed1.4242"
    shutil.copytree(dataset.path / "episodes" / "push_seed0", stale)
    with pytest.warns(UserWarning, match="interrupted episode"):
        ds = open_dataset(dataset.path)
    assert ds.names == ["push_seed0"] and ds.incomplete == ["pull_seed1.4242"]
    ds.add(make_episode("pull_seed1", seed=1))  # the rebuild clears what the interruption left
    assert ds.incomplete == [] and ds.names == ["pull_seed1", "push_seed0"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        open_dataset(dataset.path, verify=True)
    assert FlowDataset.create(dataset.path, small_size=(32, 24)).names == ds.names  # reopens, keeps episodes


def test_a_missing_chunk_is_an_error_not_zeros(dataset):
    chunk = next(p for p in (dataset.path / "episodes" / "push_seed0" / "frames").rglob("*")
                 if p.is_file() and p.name != "zarr.json")
    chunk.unlink()
    with pytest.raises(DatasetError, match="'frames' is truncated: 1 of 7 chunks are missing"):
        dataset["push_seed0"]


def test_a_damaged_chunk_is_detected_by_its_checksum(dataset):
    chunk = next(p for p in (dataset.path / "episodes" / "push_seed0" / "tracks").rglob("*")
                 if p.is_file() and p.name != "zarr.json")
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0xFF
    chunk.write_bytes(bytes(data))
    dataset["push_seed0"]  # metadata is fine
    with pytest.raises(DatasetError, match="tracks.*corrupted"):
        dataset.load("push_seed0")
    with pytest.raises(DatasetError, match="corrupted"):
        open_dataset(dataset.path, verify=True)
    chunk.write_bytes(bytes(data[: len(data) // 3]))  # truncated file
    with pytest.raises(DatasetError, match="corrupted"):
        dataset.load("push_seed0")


def test_mismatched_episodes_are_refused(dataset, tmp_path):
    ep = make_episode("short")
    with pytest.raises(DatasetError, match=r"tracks must be \[N, F=7, 3\]"):
        dataset.add(Episode(**{**ep.__dict__, "tracks": ep.tracks[:, :5]}))
    with pytest.raises(DatasetError, match="frames_small must be"):
        dataset.add(Episode(**{**ep.__dict__, "frames_small": downsample(ep.frames, (16, 12))}))
    with pytest.raises(DatasetError, match="plain, non-hidden"):
        dataset.add(Episode(**{**ep.__dict__, "name": "../escape"}))
    # an episode edited on disk so that its arrays disagree
    meta = dataset.path / "episodes" / "push_seed0" / "tracks" / "zarr.json"
    doc = json.loads(meta.read_text())
    doc["shape"] = [20, 6, 3]
    doc["chunk_grid"]["configuration"]["chunk_shape"] = [20, 6, 3]
    meta.write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match="tracks must be"):
        dataset["push_seed0"]
    attrs = dataset.path / "episodes" / "push_seed0" / "zarr.json"
    doc = json.loads(attrs.read_text())
    del doc["attributes"]["instruction"]
    attrs.write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match="missing instruction"):
        dataset["push_seed0"]


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="not a flow dataset"):
        open_dataset(tmp_path)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "file.txt").write_text("x")
    with pytest.raises(DatasetError, match="not a flow dataset; choose an empty"):
        FlowDataset.create(tmp_path / "other")
    ds = FlowDataset.create(tmp_path / "ds", small_size=(32, 24))
    with pytest.raises(DatasetError, match="small_size"):
        FlowDataset.create(ds.path, small_size=(64, 48))
    root = ds.path / "zarr.json"
    doc = json.loads(root.read_text())
    doc["attributes"]["version"] = 99
    root.write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match="version 99 is not supported"):
        open_dataset(ds.path)
    with pytest.raises(DatasetError, match="no episode"):
        FlowDataset(ds.path, (32, 24))["nothing"]
