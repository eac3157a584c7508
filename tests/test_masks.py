"""Embodiment masks: the kinematic silhouette against the robot's own surface and MuJoCo's segmentation;
mask images; the SAM 2 hook."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt.camera import Camera
from ecflow_opt.data.masks import Sam2Masker, frame0_mask, iou, kinematic_mask, mask_from_image
from ecflow_opt.data.video import Video
from ecflow_opt.errors import InvalidInputError, MissingDependencyError
from ecflow_opt.kinematics import frame_poses
from ecflow_opt.synthetic import look_at


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_kinematic_mask_is_the_silhouette_of_the_robot_surface(franka, seed):
    """Every surface point projects into the mask, and every mask pixel is near a projected surface point."""
    rng = np.random.default_rng(seed)
    q = franka.random_configuration(rng, margin=0.1)
    cam = Camera.from_fov(60, 160, 120, look_at(np.array([1.6, 0.4, 0.9]), np.array([0.0, 0.0, 0.45])))
    mask, labels = kinematic_mask(franka, cam, q)
    np.testing.assert_array_equal(mask, labels >= 0)
    poses = frame_poses(franka, q)
    X = np.concatenate([link.surface_points @ T[:3, :3].T + T[:3, 3] for link, T in zip(franka.links, poses,
                                                                                           strict=True)])
    uv, _ = cam.project(X)
    uv = uv[cam.in_image(uv)]
    px = np.rint(uv).astype(int)
    assert mask[px[:, 1], px[:, 0]].mean() > 0.99
    hit = np.zeros_like(mask, dtype=np.uint8)
    hit[px[:, 1], px[:, 0]] = 1
    far = cv2.distanceTransform((1 - hit).astype(np.uint8), cv2.DIST_L2, 3)
    assert np.percentile(far[mask], 99) < 4.0  # the mask is no bigger than the robot


def test_kinematic_mask_matches_mujoco_segmentation(sawyer, demo_video):
    """On the corner camera: IoU with the simulator's robot mask (measured 0.955-0.962) and link labels."""
    v = demo_video
    names = np.array(v.body_names)
    for f in (0, v.n_frames // 2, v.n_frames - 1):
        mask, labels = kinematic_mask(sawyer, v.camera, v.q[f], v.gripper[f])
        assert iou(mask, v.robot_mask[f]) > 0.93
        both = mask & v.robot_mask[f]
        link_names = np.array(sawyer.link_names)[labels[both]]
        assert (link_names == names[v.body_index[f][both]]).mean() > 0.9


def test_mask_images(tmp_path):
    img = np.zeros((24, 32), dtype=np.uint8)
    img[5:10, 8:20] = 255
    cv2.imwrite(str(tmp_path / "clip.png"), img)
    mask = mask_from_image(tmp_path / "clip.png", (32, 24))
    assert mask.dtype == bool and mask.sum() == 60
    with pytest.raises(InvalidInputError, match="the video 40x24"):
        mask_from_image(tmp_path / "clip.png", (40, 24))
    cv2.imwrite(str(tmp_path / "empty.png"), np.zeros((24, 32), dtype=np.uint8))
    with pytest.raises(InvalidInputError, match="empty"):
        mask_from_image(tmp_path / "empty.png", (32, 24))
    video = Video(np.zeros((3, 24, 32, 3), dtype=np.uint8), 10, name="clip")
    got, labels = frame0_mask(video, "image", mask_dir=tmp_path)
    np.testing.assert_array_equal(got, mask)
    assert labels is None


def test_mask_sources_say_what_they_need(tmp_path):
    video = Video(np.zeros((3, 24, 32, 3), dtype=np.uint8), 10, name="clip")
    with pytest.raises(InvalidInputError, match="no simulator mask"):
        frame0_mask(video, "simulator")
    with pytest.raises(InvalidInputError, match="camera and the frame-0 joint state"):
        frame0_mask(video, "kinematic", robot="franka")
    with pytest.raises(InvalidInputError, match="unknown mask source"):
        frame0_mask(video, "magic")


def test_sam2_hook_skips_cleanly_without_weights_or_package(tmp_path):
    with pytest.raises(InvalidInputError, match="checkpoint not found"):
        Sam2Masker(tmp_path / "sam2.pt", "configs/sam2.1/sam2.1_hiera_t.yaml")
    ckpt = tmp_path / "sam2.pt"
    ckpt.write_bytes(b"weights")
    try:
        import sam2  # noqa: F401
    except ImportError:
        with pytest.raises(MissingDependencyError, match="sam2"):
            Sam2Masker(ckpt, "configs/sam2.1/sam2.1_hiera_t.yaml")
    else:
        pytest.skip("sam2 is installed; its weights are not available here")


def test_rasterize_keeps_the_nearest_surface_with_its_exact_depth():
    """Two slanted planar triangles through a pinhole camera: a pixel whose centre both cover shows the nearer
    one, and a pixel inside a triangle gets the depth where its ray meets that triangle's plane
    (perspective-correct interpolation is exact for planes)."""
    from ecflow_opt.data.masks import rasterize

    cam = Camera(np.array([[100.0, 0.0, 32.0], [0.0, 100.0, 24.0], [0, 0, 1]]), np.eye(4), 64, 48)
    near_tri = np.array([[-0.3, -0.2, 1.0], [0.3, -0.2, 1.4], [0.0, 0.3, 1.2]])
    far_tri = np.array([[-0.5, -0.4, 2.0], [0.5, -0.4, 2.0], [0.0, 0.5, 1.6]])
    uv, z = cam.project(np.stack([near_tri, far_tri]))
    labels, zbuf = rasterize(uv, z, np.array([7, 3]), cam.width, cam.height)
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    centres = np.stack([u, v], -1).astype(float)
    rays = np.stack([(u - 32.0) / 100.0, (v - 24.0) / 100.0, np.ones(u.shape)], -1)

    def covers(tri_uv, margin=0.6):  # pixel centres further than margin inside every edge, either winding
        e1, e2 = tri_uv[1] - tri_uv[0], tri_uv[2] - tri_uv[0]
        out, sign = np.ones(u.shape, dtype=bool), np.sign(e1[0] * e2[1] - e1[1] * e2[0])
        for a, b in ((0, 1), (1, 2), (2, 0)):
            e, d = tri_uv[b] - tri_uv[a], centres - tri_uv[a]
            out &= sign * (e[0] * d[..., 1] - e[1] * d[..., 0]) / np.hypot(*e) > margin
        return out

    inside_near, far_only = covers(uv[0]), covers(uv[1]) & ~covers(uv[0], -0.6)
    assert inside_near.sum() > 100 and far_only.sum() > 100 and (inside_near & covers(uv[1])).sum() > 50
    assert np.all(labels[inside_near] == 7) and np.all(labels[far_only] == 3)
    for sel, tri in ((inside_near, near_tri), (far_only, far_tri)):
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        np.testing.assert_allclose(zbuf[sel], (n @ tri[0]) / (rays[sel] @ n), rtol=1e-5)
    assert np.all(labels[np.isinf(zbuf)] == -1)


def test_a_kinematic_render_loses_the_pixels_the_depth_shows_hidden():
    from ecflow_opt.data.masks import OCCLUDER_MARGIN_M, drop_occluded

    labels = np.full((4, 6), -1)
    labels[1:3, 1:5] = 2
    z_robot = np.full((4, 6), np.inf)
    z_robot[1:3, 1:5] = 1.0
    depth = np.full((4, 6), 1.0)
    depth[:, 3:] = 1.0 - 2 * OCCLUDER_MARGIN_M  # a table edge in front of the right half
    depth[1, 1] = 0.0  # the sensor reports nothing here: its nearest pixel (at the robot's depth) stands in
    out = drop_occluded(labels, z_robot, depth)
    assert np.all(out[1:3, 1:3] == 2) and np.all(out[1:3, 3:5] == -1) and np.all(out[0] == -1)
    # within the margin (sensor noise) nothing is dropped
    assert np.all(drop_occluded(labels, z_robot, np.full((4, 6), 1.0 - 0.5 * OCCLUDER_MARGIN_M)) == labels)
    assert labels[1, 4] == 2  # the input is left as it was


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_rasteriser_renders_what_numpy_renders(franka, seed):
    """The numba rasteriser against the numpy one on the Franka's meshes: the same robot pixels, links and
    depths but for a pixel centre on a triangle's edge now and then (their projections round differently)."""
    pytest.importorskip("numba")
    from ecflow_opt.data.masks import kinematic_render

    rng = np.random.default_rng(seed)
    q = franka.random_configuration(rng, margin=0.1)
    cam = Camera.from_fov(60, 320, 240, look_at(np.array([1.6, 0.4, 0.9]), np.array([0.0, 0.0, 0.45])))
    ref_labels, ref_z = kinematic_render(franka, cam, q, depth=True, compiled=False)
    labels, z = kinematic_render(franka, cam, q, depth=True, compiled=True)
    robot = ref_labels >= 0
    assert robot.sum() > 1000
    assert np.mean((labels >= 0) != robot) * robot.size < 0.002 * robot.sum()
    assert (labels == ref_labels)[robot].mean() > 0.998
    assert np.mean(np.abs(z[robot] - ref_z[robot]) < 1e-5) > 0.998
    assert np.all(np.isinf(z[labels < 0]))
