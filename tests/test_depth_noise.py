"""The depth sensor model: its measured statistics are its parameters."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.sim.depth_noise import DepthSensor

QUIET = {"dropout": 0.0, "edge_dropout": 0.0, "surface_dropout": 0.0}


@pytest.mark.parametrize("z", [0.5, 1.0, 2.0])
def test_axial_noise_grows_as_the_square_of_depth(z):
    sensor = DepthSensor(**QUIET)
    plane = np.full((300, 300), z)
    err = sensor.measure(plane, seed=1) - plane
    expected = np.sqrt(sensor.sigma(z) ** 2 + sensor.depth_unit_m**2 / 12)  # noise plus quantisation
    assert err.std() == pytest.approx(expected, rel=0.03)
    assert abs(err.mean()) < 4 * expected / np.sqrt(err.size)
    assert sensor.sigma(2 * z) - sensor.floor_m == pytest.approx(4 * (sensor.sigma(z) - sensor.floor_m))


def test_quantised_to_the_depth_unit_and_seeded():
    sensor = DepthSensor()
    plane = np.full((50, 60), 1.2345)
    a, b, c = sensor.measure(plane, seed=3), sensor.measure(plane, seed=3), sensor.measure(plane, seed=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_allclose(a / sensor.depth_unit_m, np.round(a / sensor.depth_unit_m), atol=1e-6)


def test_random_misses_happen_at_their_rate():
    sensor = DepthSensor(dropout=0.1, edge_dropout=0.0, surface_dropout=0.0)
    out = sensor.measure(np.full((200, 200), 1.0), seed=0)
    assert (out == 0).mean() == pytest.approx(0.1, abs=0.006)  # 4 sigma of a binomial over 40,000 pixels


def test_depth_edges_lose_pixels_and_flat_regions_keep_them():
    sensor = DepthSensor(dropout=0.0, edge_dropout=0.5, surface_dropout=0.0)
    step = np.full((200, 200), 1.0)
    step[:, 100:] = 1.5  # a 0.5 m jump between columns 99 and 100
    lost = sensor.measure(step, seed=0) == 0
    band = np.zeros_like(lost)
    band[:, 99:101] = True
    assert lost[band].mean() == pytest.approx(0.5, abs=0.08)
    assert not lost[~band].any()


def test_dark_and_saturated_surfaces_lose_pixels():
    sensor = DepthSensor(dropout=0.0, edge_dropout=0.0, surface_dropout=0.7)
    rgb = np.full((100, 300, 3), 128, np.uint8)
    rgb[:, :100] = 3  # black
    rgb[:, 200:] = 255  # saturated
    lost = sensor.measure(np.full((100, 300), 1.0), rgb, seed=0) == 0
    assert lost[:, :100].mean() == pytest.approx(0.7, abs=0.03) and lost[:, 200:].mean() == pytest.approx(0.7, abs=0.03)
    assert not lost[:, 100:200].any()


def test_invalid_input_and_missing_truth():
    with pytest.raises(InvalidInputError, match="probability"):
        DepthSensor(dropout=1.5)
    with pytest.raises(InvalidInputError, match="positive"):
        DepthSensor(baseline_m=0.0)
    with pytest.raises(InvalidInputError, match=r"\(H, W\)"):
        DepthSensor().measure(np.zeros(5))
    z = np.full((4, 4), np.nan)
    assert np.all(DepthSensor().measure(z) == 0)  # nothing true, nothing reported
