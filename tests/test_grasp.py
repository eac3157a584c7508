"""The grasp placed on an object from a depth image: ray-cast scenes of a box on a table, seen obliquely."""

from __future__ import annotations

import numpy as np
import pytest

from ecflow_opt.camera import Camera
from ecflow_opt.grasp import FINGER_DEPTH_M, along_ray, grasp_from_side, grasp_on_object
from ecflow_opt.tabletop import lift_image

TABLE_Z, TABLE_HALF_M = 0.8, 0.3  # a table top 0.6 m square at 0.8 m, the floor at 0 beyond its edge


def _camera(eye=(0.9, 0.1, 1.45), target=(0.0, 0.0, TABLE_Z)) -> Camera:
    """A 320x240 camera at ``eye`` looking at ``target`` (OpenCV axes: z forward, y down)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.column_stack([x, np.cross(z, x), z]), eye
    return Camera.from_fov(45.0, 320, 240, T)


def _depth(camera: Camera, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Depth (along the optical axis) of the nearest of: the box [lo, hi], the table top, the floor."""
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    uv = np.stack([u, v], axis=-1).reshape(-1, 2).astype(float)
    origin = camera.T_world_camera[:3, 3]
    rays = camera.unproject(uv, np.ones(len(uv))) - origin  # world direction of unit optical depth
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - origin) / rays, (hi - origin) / rays
        t_box = np.where(np.max(np.minimum(t1, t2), axis=1) <= np.min(np.maximum(t1, t2), axis=1),
                         np.max(np.minimum(t1, t2), axis=1), np.inf)
        t_table = (TABLE_Z - origin[2]) / rays[:, 2]
        on_table = np.all(np.abs((origin + t_table[:, None] * rays)[:, :2]) < TABLE_HALF_M, axis=1)
        t_table = np.where(on_table & (t_table > 0), t_table, np.inf)
        t_floor = np.where(rays[:, 2] < 0, -origin[2] / rays[:, 2], np.inf)
    t = np.minimum(np.minimum(t_box, t_table), t_floor)
    return np.where(np.isfinite(t), t, 0.0).reshape(camera.height, camera.width)


@pytest.mark.parametrize(("centre", "half", "offset"), [((0.0, 0.0), (0.02, 0.02, 0.02), (0.01, -0.008)),
                                                       ((-0.1, 0.15), (0.033, 0.033, 0.06), (-0.012, 0.0)),
                                                       ((0.2, -0.25), (0.025, 0.025, 0.025), (0.0, 0.012))])
def test_the_grasp_lands_on_the_box_axis_halfway_up(centre, half, offset):
    """From a point 1-1.5 cm off the axis (as a sparse flow gives it), the grasp lands within 6 mm of the
    box's axis and 2 mm of its mid-height (of FINGER_DEPTH_M below its top, for the 12 cm box), even with
    the floor showing past the table's edge."""
    half = np.asarray(half)
    mid = np.array([*centre, TABLE_Z + half[2]])
    camera = _camera()
    depth = _depth(camera, mid - half, mid + half)
    points = lift_image(depth, camera, np.ones(depth.shape, bool))[1]
    grasp = grasp_on_object(points, np.array([*(mid[:2] + np.asarray(offset)), mid[2] + 0.09]))  # 9 cm high
    assert grasp is not None
    height = max(mid[2], mid[2] + half[2] - FINGER_DEPTH_M)
    assert np.linalg.norm(grasp[:2] - mid[:2]) < 0.006 and abs(grasp[2] - height) < 0.002


def test_no_object_no_grasp_and_masked_pixels_are_left_out():
    camera = _camera()
    lo, hi = np.array([0.0, 0.0, TABLE_Z]) - 0.02, np.array([0.0, 0.0, TABLE_Z]) + 0.02
    lo[2] = TABLE_Z
    depth = _depth(camera, lo, hi)
    above = np.array([0.0, 0.0, TABLE_Z + 0.05])
    points = lift_image(depth, camera, np.ones(depth.shape, bool))[1]
    assert grasp_on_object(points, above + [0.15, 0.1, 0.0]) is None  # bare table
    assert grasp_on_object(points, above) is not None
    assert grasp_on_object(lift_image(depth, camera, np.zeros(depth.shape, bool))[1], above) is None
    assert grasp_on_object(points, above - [0.0, 0.0, 0.12]) is None  # all above the estimate


@pytest.mark.parametrize("offset", [(0.05, 0.0), (-0.03, 0.04), (0.0, -0.055)])
def test_a_search_finds_the_box_beside_the_estimate(offset):
    """An estimate 5-5.5 cm beside a 4 cm cube (as a learned flow gives it) finds nothing under it, and with a
    6 cm search the grasp lands within 6 mm of the cube's axis, halfway up; the search stops at its radius."""
    half = np.array([0.02, 0.02, 0.02])
    mid = np.array([0.05, -0.05, TABLE_Z + half[2]])
    camera = _camera()
    depth = _depth(camera, mid - half, mid + half)
    points = lift_image(depth, camera, np.ones(depth.shape, bool))[1]
    estimate = np.array([*(mid[:2] + np.asarray(offset)), mid[2] + 0.05])
    assert grasp_on_object(points, estimate) is None
    grasp = grasp_on_object(points, estimate, search_m=0.06)
    assert grasp is not None
    assert np.linalg.norm(grasp[:2] - mid[:2]) < 0.006 and abs(grasp[2] - mid[2]) < 0.002
    assert grasp_on_object(points, estimate, search_m=0.02) is None


@pytest.mark.parametrize("along_m", [-0.25, -0.1, 0.15, 0.3])
def test_an_estimate_off_along_the_ray_is_brought_to_the_box(along_m):
    """An estimate 10-30 cm off the cube along the camera's ray (what a plan fitted to the image gets wrong)
    finds no cube under it; moved along the ray to the surface the depth shows, the grasp lands within 6 mm of
    the cube's axis, halfway up."""
    half = np.array([0.02, 0.02, 0.02])
    mid = np.array([0.05, -0.05, TABLE_Z + half[2]])
    camera = _camera()
    depth = _depth(camera, mid - half, mid + half)
    points = lift_image(depth, camera, np.ones(depth.shape, bool))[1]
    ray = mid - camera.T_world_camera[:3, 3]
    estimate = mid + along_m * ray / np.linalg.norm(ray)
    assert grasp_on_object(points, estimate) is None
    on_surface = along_ray(depth, camera, estimate)
    assert np.linalg.norm(on_surface - mid) < 0.035  # on the cube's face
    grasp = grasp_on_object(points, on_surface)
    assert np.linalg.norm(grasp[:2] - mid[:2]) < 0.006 and abs(grasp[2] - mid[2]) < 0.002


def test_no_ray_where_nothing_is_known():
    camera = _camera()
    unknown = np.full((camera.height, camera.width), np.nan)
    assert along_ray(unknown, camera, np.array([0.0, 0.0, TABLE_Z])) is None
    assert along_ray(np.ones_like(unknown), camera, np.array([0.0, 5.0, TABLE_Z])) is None  # out of the image


@pytest.mark.parametrize("lengthwise", [False, True])
@pytest.mark.parametrize(("dz", "dy"), [(-0.029, 0.01), (0.033, 0.0), (-0.021, -0.02), (0.0, 0.03)])
def test_a_grasp_from_the_side_lands_on_the_lever_across_the_way_in(dz, dy, lengthwise):
    """A lever 15 cm long, 4 cm tall and 3 cm thick, 25 cm over the table, approached level from the camera's
    side, across it or along its length: from an estimate 2-3.3 cm above or below its middle (as a learned
    flow gives Door's), the grasp lands within 5 mm of its mid-height, as deep along the way in as the
    estimate (and, along its length, within 5 mm of its middle across); in empty air there is none."""
    half = np.array([0.075, 0.015, 0.02]) if lengthwise else np.array([0.015, 0.075, 0.02])
    mid = np.array([0.0, 0.0, TABLE_Z + 0.25])
    camera = _camera()
    points = lift_image(_depth(camera, mid - half, mid + half), camera, np.ones((240, 320), bool))[1]
    estimate = mid + np.array([half[0] + (0.015 if lengthwise else 0.0), dy, dz])
    grasp = grasp_from_side(points, estimate, np.array([1.0, 0.0, 0.0]))
    assert grasp is not None
    assert abs(grasp[2] - mid[2]) < 0.005 and abs(grasp[0] - estimate[0]) < 1e-9
    assert not lengthwise or abs(grasp[1] - mid[1]) < 0.005
    assert grasp_from_side(points, mid + [0.0, 0.0, 0.15], np.array([1.0, 0.0, 0.0])) is None
