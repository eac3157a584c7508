"""Input checks shared by the public API: arrays of a given shape, finite, in range."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import InvalidInputError


def as_array(
    value: object,
    name: str,
    shape: Sequence[int | None] | None = None,
    *,
    finite: bool = True,
    dtype: type = np.float64,
) -> np.ndarray:
    """Convert ``value`` to an array and check its shape and finiteness.

    Args:
        value: anything ``np.asarray`` accepts.
        name: the argument's name, used in error messages.
        shape: expected shape; ``None`` entries match any size. ``None`` skips the check.
        finite: reject NaN and inf.
        dtype: target dtype.

    Raises:
        InvalidInputError: on conversion failure, wrong shape, or non-finite entries.
    """
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric array-like, got {type(value).__name__}") from exc
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == d for s, d in zip(shape, arr.shape, strict=False))
        if not ok:
            want = "[" + ", ".join("*" if s is None else str(s) for s in shape) + "]"
            raise InvalidInputError(f"{name} must have shape {want}, got {list(arr.shape)}")
    if finite and not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise InvalidInputError(f"{name} contains {bad} NaN or infinite value(s)")
    return arr


def as_transform(value: object, name: str) -> np.ndarray:
    """Check a 4x4 rigid transform: orthonormal rotation with det +1 and last row [0, 0, 0, 1]."""
    T = as_array(value, name, (4, 4))
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InvalidInputError(f"{name} must have last row [0, 0, 0, 1], got {T[3].tolist()}")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InvalidInputError(f"{name} must hold a proper rotation (orthonormal, det +1)")
    return T


def local_weights(path: object, what: str) -> Path:
    """The path of a local weights file for ``what`` (e.g. "SAM 2"), or :class:`InvalidInputError`: weights
    are never downloaded by ecflow_opt."""
    path = Path(str(path))
    if not path.is_file():
        raise InvalidInputError(f"{what} checkpoint not found: {path} (weights are never downloaded here)")
    return path
