"""Query-point sampling inside the embodiment mask: uniform, and spread over links."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt.data.sampling import sample_points
from ecflow_opt.errors import InvalidInputError


def two_links(H: int = 60, W: int = 80):
    mask = np.zeros((H, W), dtype=bool)
    labels = np.full((H, W), -1)
    mask[5:55, 5:45], labels[5:55, 5:45] = True, 0  # big link: 2000 px
    mask[20:30, 60:70], labels[20:30, 60:70] = True, 1  # small link: 100 px
    return mask, labels


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 500), seed=st.integers(0, 2**16), spread=st.sampled_from(["uniform", "links"]))
def test_points_lie_in_the_mask(n, seed, spread):
    mask, labels = two_links()
    uv = sample_points(mask, n, np.random.default_rng(seed), labels, spread)
    assert uv.shape == (n, 2)
    assert np.all(mask[uv[:, 1].astype(int), uv[:, 0].astype(int)])
    np.testing.assert_array_equal(uv, np.round(uv))  # pixel centres


def test_links_spread_gives_small_links_a_sqrt_area_share():
    mask, labels = two_links()
    n = 300
    uniform = sample_points(mask, n, np.random.default_rng(0), labels, "uniform")
    spread = sample_points(mask, n, np.random.default_rng(0), labels, "links")
    small = lambda uv: int((labels[uv[:, 1].astype(int), uv[:, 0].astype(int)] == 1).sum())  # noqa: E731
    want = n * np.sqrt(100) / (np.sqrt(100) + np.sqrt(2000))  # 54.8
    assert abs(small(spread) - want) <= 1
    assert small(uniform) < 30  # about n * 100 / 2100 = 14
    assert len(np.unique(spread, axis=0)) == n  # no repeats while pixels last


def test_more_points_than_pixels_repeat_and_seeds_reproduce():
    mask = np.zeros((10, 10), dtype=bool)
    mask[2:4, 2:4] = True
    uv = sample_points(mask, 20, np.random.default_rng(1))
    assert len(uv) == 20 and len(np.unique(uv, axis=0)) == 4
    np.testing.assert_array_equal(sample_points(mask, 20, np.random.default_rng(1)), uv)


def test_bad_requests():
    mask, labels = two_links()
    rng = np.random.default_rng(0)
    with pytest.raises(InvalidInputError, match="empty mask"):
        sample_points(np.zeros((4, 4), dtype=bool), 3, rng)
    with pytest.raises(InvalidInputError, match="labels"):
        sample_points(mask, 3, rng, spread="links")
    with pytest.raises(InvalidInputError, match="spread"):
        sample_points(mask, 3, rng, labels, spread="even")
    with pytest.raises(InvalidInputError, match="bool"):
        sample_points(mask.astype(int), 3, rng)
    with pytest.raises(InvalidInputError, match="positive"):
        sample_points(mask, 0, rng)
