"""Boundary checks used by the public API."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt import InvalidInputError
from ecflow_opt.validate import as_array, as_transform


def test_as_array_shapes():
    assert as_array([[1, 2, 3]], "x", (None, 3)).shape == (1, 3)
    with pytest.raises(InvalidInputError, match=r"x must have shape \[\*, 3\], got \[2, 2\]"):
        as_array(np.zeros((2, 2)), "x", (None, 3))
    with pytest.raises(InvalidInputError, match="numeric"):
        as_array("abc", "x")
    with pytest.raises(InvalidInputError, match="1 NaN"):
        as_array([1.0, np.nan], "x")
    assert np.isnan(as_array([np.nan], "x", finite=False)[0])


def test_as_transform():
    as_transform(np.eye(4), "T")
    bad = np.eye(4)
    bad[3, 0] = 1
    with pytest.raises(InvalidInputError, match="last row"):
        as_transform(bad, "T")
    with pytest.raises(InvalidInputError, match="rotation"):
        as_transform(np.diag([2.0, 1, 1, 1]), "T")
