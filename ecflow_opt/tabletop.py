"""Objects on a table, from a depth image alone: what a robot without object segmentation can find.

The depth image is first median-filtered over its valid pixels (5x5: a sensor's axial noise is several millimetres
at a metre and a half; a missing pixel, reported as 0, is no depth and must not pull the median towards the camera),
then every valid pixel off the robot is lifted to the world (camera calibration). The table is the dominant
horizontal surface: the most common height of those points (a histogram mode, robust to the objects standing on it).
An object is a connected region of pixels standing at least ``MIN_HEIGHT_M`` above the table, regions being cut
apart where the depth jumps (an object in front of another), large and tall enough not to be a patch of the sensor's
noise; the one chosen is the region nearest to a given point, horizontally, within ``radius_m``.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .camera import Camera
from .errors import InvalidInputError

HEIGHT_BIN_M = 0.002  # histogram bin of the table-height estimate
MIN_HEIGHT_M = 0.01  # an object's pixels stand at least this far above the table,
MIN_TOP_M = 0.015  # its top at least this far (the sensor's noise raises patches of table past MIN_HEIGHT_M)
MIN_REGION_PX = 20  # and it covers at least this many pixels
DEPTH_JUMP_M = 0.02  # neighbouring pixels whose depths differ by more belong to different surfaces
SMOOTHING_PX = 5  # side of the median filter applied to the depth image first
ROBOT_MARGIN_PX = 3  # pixels this close to the robot's mask are not an object (the mask's edge is approximate)


def lift_image(depth: np.ndarray, camera: Camera, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (M, 2) where ``keep`` and the depth is valid, and their world points (M, 3)."""
    depth = np.asarray(depth, dtype=float)
    if depth.shape != (camera.height, camera.width) or keep.shape != depth.shape:
        raise InvalidInputError(f"depth and mask must be the camera's {camera.height}x{camera.width}")
    v, u = np.nonzero(keep & np.isfinite(depth) & (depth > 0))
    pix = np.column_stack([u, v]).astype(float)
    return pix, camera.unproject(pix, depth[v, u]) if len(pix) else np.zeros((0, 3))


def valid_median(depth: np.ndarray, size: int) -> np.ndarray:
    """``depth`` (H, W) median-filtered over a ``size`` x ``size`` window of its valid pixels (finite, > 0);
    0 (missing) where fewer than half of the window is valid."""
    d = np.asarray(depth, dtype=float)
    d = np.where(np.isfinite(d) & (d > 0), d, np.nan)
    r = size // 2
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(d, r, mode="reflect"), (size, size))
    windows = windows.reshape(*d.shape, size * size)
    valid = np.isfinite(windows).sum(axis=-1)
    out = np.where(valid == size * size, ndimage.median_filter(np.nan_to_num(d), size=size, mode="mirror"), 0.0)
    partial = (valid * 2 >= size * size) & (valid < size * size)  # the slow nan-aware median only where needed
    out[partial] = np.nanmedian(windows[partial], axis=-1)
    return out


def table_height(points: np.ndarray) -> float:
    """The most common height (m) of world points (N, 3): the table's, where it fills most of the view."""
    if len(points) == 0:
        raise InvalidInputError("no points to find the table in")
    z = points[:, 2]
    edges = np.arange(z.min(), z.max() + 2 * HEIGHT_BIN_M, HEIGHT_BIN_M)
    counts, edges = np.histogram(z, bins=edges)
    k = int(np.argmax(counts))
    return float(np.median(z[(z >= edges[k]) & (z <= edges[k + 1])]))


def object_points(depth: np.ndarray, camera: Camera, robot_mask: np.ndarray, near: np.ndarray,
                  radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (M, 2) and world points (M, 3) of the object standing on the table nearest (horizontally) to
    ``near`` (3,), if one lies within ``radius_m``; empty arrays otherwise."""
    depth = valid_median(depth, SMOOTHING_PX)
    off_robot = ~ndimage.binary_dilation(robot_mask, iterations=ROBOT_MARGIN_PX)
    pix, points = lift_image(depth, camera, off_robot)
    empty = np.zeros((0, 2)), np.zeros((0, 3))
    if len(points) == 0:
        return empty
    table = table_height(points)
    above = np.zeros(depth.shape, dtype=bool)
    high = points[:, 2] > table + MIN_HEIGHT_M
    above[pix[high, 1].astype(int), pix[high, 0].astype(int)] = True
    grown = ndimage.maximum_filter(depth, size=3) - ndimage.minimum_filter(np.where(depth > 0, depth, np.inf), size=3)
    regions, n = ndimage.label(above & (grown <= DEPTH_JUMP_M))
    if n == 0:
        return empty
    at = regions[pix[:, 1].astype(int), pix[:, 0].astype(int)]
    size = np.bincount(at, minlength=n + 1)
    top = np.full(n + 1, -np.inf)
    np.maximum.at(top, at, points[:, 2])
    real = (size >= MIN_REGION_PX) & (top >= table + MIN_TOP_M)
    at = np.where(real[at], at, 0)
    d = np.where(at > 0, np.linalg.norm(points[:, :2] - np.asarray(near)[:2], axis=1), np.inf)
    if not np.isfinite(d).any() or d.min() > radius_m:
        return empty
    mine = at == at[np.argmin(d)]
    return pix[mine], points[mine]
