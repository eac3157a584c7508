"""Where to close the fingers on an object grasped from above or from the side, from a depth image.

A flow's sparse frames rarely catch the moment the fingers close: the hand descends to an object between two
frames and rises after, and both frames show it high above the grasp, a centimetre or so to the side. The
depth sensor shows the object. Back-projected to world points X = T_wc (z K⁻¹ [u, v, 1]ᵀ), the object's top is
the highest of them near the vertical through the grasp (within ``COLUMN_M``), its top face the points within
``TOP_BAND_M`` of that height and ``FACE_M`` of the axis, whose centroid is the new axis; its support (a table,
a bin's floor) the low heights of a ring around the axis no more than ``MAX_HEIGHT_M`` below the top (what
lies deeper, a floor seen past the support's edge, holds nothing up). The fingers close on the axis, halfway
up but no deeper than ``FINGER_DEPTH_M`` below the top: z_grasp = max((z_top + z_support) / 2,
z_top − FINGER_DEPTH_M). Where nothing stands under the estimate, an object within ``search_m`` of it may be
taken instead: the one whose raised points (MIN_HEIGHT_M over the area's low heights) come nearest.

From the side (a hand coming in level, along −d): the object ahead is the points within ``SIDE_CORRIDOR_M``
of the line through the estimate along d and of the estimate along it; its face towards the hand those within
``SIDE_FACE_M`` of the nearest of them along −d (``SIDE_FRONT_PERCENTILE``). The fingers close on the face's
centre across the way in (midway across its extent), as deep along it as the estimate: a lever's height and a
flow's are centimetres apart (robosuite Door, validation seeds 26, 28 and 32: 2.1-3.3 cm), and the fingers
strike the lever where they should straddle it. The corridor is centred once more about what it found.

The estimate itself comes from a plan fitted to the image, which places the hand well across the camera's
ray but poorly along it (robosuite, docs/robosuite.md). A hand that grasps touches what it grasps, and what
lies on its ray is what the camera saw there: :func:`along_ray` moves the estimate along the ray to the
surface the depth image shows at its pixel, X' = T_wc (d K⁻¹ [u, v, 1]ᵀ) with d the median known depth within
``RAY_WINDOW_PX`` of the estimate's pixel (u, v).
"""

from __future__ import annotations

import numpy as np

from .camera import Camera

COLUMN_M = 0.02
"""Radius about the vertical through the grasp in which the object's top is looked for, m."""
SUPPORT_RING_M = (0.07, 0.14)
"""Radii between which the object's support is looked for, m (clear of a can's 3.3 cm radius)."""
FACE_M, TOP_BAND_M = 0.04, 0.006
"""The top face: points within FACE_M of the axis and TOP_BAND_M of the top's height, m."""
TOP_PERCENTILE, SUPPORT_PERCENTILE = 95.0, 20.0
MIN_POINTS = 5
FINGER_DEPTH_M = 0.03
"""The Panda's fingers close at most this far below an object's top: its palm's collision box lies 4 cm above
the tool centre point (grasped 4 cm deep, it pressed on PickPlaceCan's lid: validation seed 47)."""
ABOVE_ESTIMATE_M = 0.06
"""The object's top lies at most this far above the flow's grasp estimate, m (whose frames show the hand at
the grasp or above it): the edge of the fingers, past the robot's mask, stood 17 cm above Stack's cube and was
taken for its top (validation seed 27)."""
MIN_HEIGHT_M, MAX_HEIGHT_M = 0.01, 0.25
"""An object lower than MIN_HEIGHT_M above its support is no object (no grasp height is given); one taller
than MAX_HEIGHT_M is not grasped from above by a hand with 8 cm fingers' reach."""


SIDE_CORRIDOR_M = 0.04
"""From the side: the object ahead is looked for within this of the way in's line through the estimate, and of
the estimate along it, m (a lever 4 cm tall, a flow's estimate 2-3.3 cm off it)."""
SIDE_FACE_M, SIDE_FRONT_PERCENTILE, SIDE_SPAN_PERCENTILES = 0.015, 5.0, (5.0, 95.0)
"""From the side: the face towards the hand, the points within SIDE_FACE_M (m) of the nearest along the way in
(its SIDE_FRONT_PERCENTILE, clear of stray depth); its extent across the way in, between SIDE_SPAN_PERCENTILES."""

RAY_WINDOW_PX = 2
"""The depth along an estimate's ray: the median of the known depths within this many pixels of its pixel."""


def along_ray(surface: np.ndarray, camera: Camera, point: np.ndarray, window_px: int = RAY_WINDOW_PX
              ) -> np.ndarray | None:
    """Where the camera's ray through ``point`` (3,), world, meets the ``surface`` (H, W) the depth image
    shows (camera-frame depth, m, NaN where unknown: :func:`ecflow_opt.free_space.surface_depth`); None where
    the point leaves the image or no depth is known about its pixel."""
    uv = camera.project(np.asarray(point, dtype=float)[None])[0][0]
    if not np.all(np.isfinite(uv)) or not camera.in_image(uv):
        return None
    u, v = np.rint(uv).astype(int)
    patch = surface[max(v - window_px, 0): v + window_px + 1, max(u - window_px, 0): u + window_px + 1]
    known = patch[np.isfinite(patch) & (patch > 0)]
    return camera.unproject(uv, float(np.median(known))) if len(known) else None


def _top(points: np.ndarray, xy: np.ndarray) -> tuple[float, np.ndarray] | None:
    """The height of the top under ``xy`` and the centroid (x, y) of its face, or None (too few points)."""
    r = np.linalg.norm(points[:, :2] - xy, axis=1)
    column = points[r < COLUMN_M, 2]
    if len(column) < MIN_POINTS:
        return None
    top = float(np.percentile(column, TOP_PERCENTILE))
    face = points[(r < FACE_M) & (np.abs(points[:, 2] - top) < TOP_BAND_M), :2]
    return top, face.mean(axis=0)


def grasp_on_object(points: np.ndarray, estimate: np.ndarray, search_m: float = 0.0) -> np.ndarray | None:
    """The grasp (x, y, z), m, world, on the object standing under the grasp ``estimate`` (3,) in the world
    ``points`` (N, 3): on the axis of its top face, halfway up (at most ``FINGER_DEPTH_M`` deep); None when too
    few points show it or it rises less than ``MIN_HEIGHT_M`` above its support. Points more than
    ``ABOVE_ESTIMATE_M`` above the estimate are not the object (a fingertip's edge beyond the robot's mask).
    With ``search_m`` > 0, where nothing stands under the estimate the nearest object within ``search_m`` of
    it (horizontally, m) is taken (:func:`nearest_raised`), among the points no more than ``MAX_HEIGHT_M`` below
    the estimate (a floor seen past a table's edge is no support)."""
    estimate = np.asarray(estimate, dtype=float)
    points = points[points[:, 2] < estimate[2] + ABOVE_ESTIMATE_M]
    grasp = _grasp_under(points, estimate[:2])
    if grasp is None and search_m > 0:
        near = nearest_raised(points[points[:, 2] > estimate[2] - MAX_HEIGHT_M], estimate[:2], search_m)
        grasp = None if near is None else _grasp_under(points, near)
    return grasp


def nearest_raised(points: np.ndarray, xy: np.ndarray, radius_m: float) -> np.ndarray | None:
    """The (x, y) of the point nearest ``xy`` within ``radius_m`` that rises ``MIN_HEIGHT_M`` above the low
    heights (``SUPPORT_PERCENTILE``) of the points within ``radius_m`` + the support ring's outer radius; None
    where there is none."""
    r = np.linalg.norm(points[:, :2] - xy, axis=1)
    area = points[r < radius_m + SUPPORT_RING_M[1], 2]
    if len(area) < MIN_POINTS:
        return None
    raised = (r < radius_m) & (points[:, 2] > np.percentile(area, SUPPORT_PERCENTILE) + MIN_HEIGHT_M)
    if raised.sum() < MIN_POINTS:
        return None
    return points[np.flatnonzero(raised)[np.argmin(r[raised])], :2]


def _grasp_under(points: np.ndarray, xy: np.ndarray) -> np.ndarray | None:
    """The grasp on the object standing under ``xy``, or None (see :func:`grasp_on_object`)."""
    found = _top(points, xy)
    if found is None:
        return None
    found = _top(points, found[1]) or found  # once more about the face's centre
    top, axis = found
    r = np.linalg.norm(points[:, :2] - axis, axis=1)
    ring = points[(r > SUPPORT_RING_M[0]) & (r < SUPPORT_RING_M[1]), 2]
    ring = ring[ring > top - MAX_HEIGHT_M]
    if len(ring) < MIN_POINTS:
        return None
    support = float(np.percentile(ring, SUPPORT_PERCENTILE))
    if top - support < MIN_HEIGHT_M:
        return None
    return np.array([*axis, max(0.5 * (top + support), top - FINGER_DEPTH_M)])


def grasp_from_side(points: np.ndarray, estimate: np.ndarray, way_in: np.ndarray) -> np.ndarray | None:
    """The grasp, m, world, on the object ahead of a hand coming in along −``way_in`` (3,) to the grasp
    ``estimate`` (3,), from the world ``points`` (N, 3): the centre across the way in of the object's face
    towards the hand, at the estimate's depth along it (module docstring); None when fewer than
    ``MIN_POINTS`` lie in the corridor."""
    d = np.asarray(way_in, dtype=float) / np.linalg.norm(way_in)
    grasp = np.asarray(estimate, dtype=float)
    for _ in range(2):  # the corridor centred once more about the face it found
        face = _face_ahead(points - grasp, d)
        if face is None:
            return None
        grasp = grasp + face
    return grasp


def _face_ahead(rel: np.ndarray, d: np.ndarray) -> np.ndarray | None:
    """The centre, across the way in ``d``, of the face ahead in points ``rel`` (N, 3) relative to the grasp
    (midway between its ``SIDE_SPAN_PERCENTILES`` along the vertical across d and along the level axis across
    it: a face's centroid leans to the top the camera sees beside it), or None (too few in the corridor)."""
    along = rel @ d
    across = rel - np.outer(along, d)
    near = (np.linalg.norm(across, axis=1) < SIDE_CORRIDOR_M) & (np.abs(along) < SIDE_CORRIDOR_M)
    if near.sum() < MIN_POINTS:
        return None
    ahead = -along[near]  # depth past the grasp, along the hand's motion
    face = across[near][ahead < np.percentile(ahead, SIDE_FRONT_PERCENTILE) + SIDE_FACE_M]
    up = np.array([0.0, 0.0, 1.0]) - d[2] * d
    up /= np.linalg.norm(up)
    axes = np.stack([up, np.cross(d, up)])
    lo, hi = np.percentile(face @ axes.T, SIDE_SPAN_PERCENTILES, axis=0)
    return 0.5 * (lo + hi) @ axes
