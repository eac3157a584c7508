"""Pinhole camera: projection maths, and MuJoCo cameras checked against real segmentation renders."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecflow_opt import Camera, InvalidInputError


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


angles = st.floats(-np.pi, np.pi)
coords = st.floats(-2.0, 2.0)


@settings(max_examples=200, deadline=None)
@given(rx=angles, ry=angles, rz=angles, tx=coords, ty=coords, tz=coords,
       f=st.floats(50.0, 2000.0), skew=st.floats(-5.0, 5.0),
       px=st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.05, 10.0)),
                   min_size=1, max_size=20))
def test_unproject_inverts_project(rx, ry, rz, tx, ty, tz, f, skew, px):
    T = np.eye(4)
    T[:3, :3] = _rotation(rx, ry, rz)
    T[:3, 3] = [tx, ty, tz]
    cam = Camera(np.array([[f, skew, 320.0], [0.0, 1.1 * f, 240.0], [0, 0, 1]]), T, 640, 480)
    Xc = np.array(px)
    X = Xc @ T[:3, :3].T + T[:3, 3]  # world points in front of the camera
    uv, depth = cam.project(X)
    np.testing.assert_allclose(depth, Xc[:, 2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cam.unproject(uv, depth), X, atol=1e-9)


def test_principal_point_and_axes():
    cam = Camera.from_fov(60.0, 640, 480, np.eye(4))
    uv, z = cam.project(np.array([[0.0, 0.0, 2.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.0], [0.0, 0.0, -1.0]]))
    np.testing.assert_allclose(uv[0], [319.5, 239.5])  # pixel centres at integers
    assert uv[1, 0] > 319.5 and uv[2, 1] > 239.5  # x right -> u right, y down -> v down
    assert np.all(np.isnan(uv[3])) and z[3] < 0  # behind the camera
    np.testing.assert_allclose(cam.K[1, 1], 240.0 / np.tan(np.deg2rad(30.0)))


def test_bad_inputs_raise():
    with pytest.raises(InvalidInputError, match="K"):
        Camera(np.eye(2), np.eye(4), 10, 10)
    with pytest.raises(InvalidInputError, match="rotation"):
        Camera(np.eye(3), np.diag([1.0, 1.0, -1.0, 1.0]), 10, 10)
    with pytest.raises(InvalidInputError, match="width"):
        Camera(np.eye(3), np.eye(4), 0, 10)
    cam = Camera.from_fov(45.0, 64, 48, np.eye(4))
    with pytest.raises(InvalidInputError, match="NaN"):
        cam.project(np.array([[np.nan, 0, 1]]))
    with pytest.raises(InvalidInputError, match=r"\[\.\.\., 3\]"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(InvalidInputError, match="depth must have shape"):
        cam.unproject(np.zeros((4, 2)), np.ones(3))
    with pytest.raises(InvalidInputError, match="positive"):
        cam.unproject(np.zeros((1, 2)), np.zeros(1))
    with pytest.raises(InvalidInputError, match="fovy"):
        Camera.from_fov(190.0, 64, 48, np.eye(4))


def test_dict_round_trip():
    T = np.eye(4)
    T[:3, 3] = [1, 2, 3]
    cam = Camera.from_fov(45.0, 64, 48, T)
    back = Camera.from_dict(cam.to_dict())
    np.testing.assert_array_equal(back.K, cam.K)
    np.testing.assert_array_equal(back.T_world_camera, cam.T_world_camera)
    with pytest.raises(InvalidInputError, match="missing"):
        Camera.from_dict({"K": cam.K})


# ------------------------------------------------------------------------------- MuJoCo renders

MARKER_RADIUS = 0.01


def _render(model, data, camera, width, height, kind):
    import mujoco

    with mujoco.Renderer(model, height, width) as renderer:
        if kind == "segmentation":
            renderer.enable_segmentation_rendering()
        elif kind == "depth":
            renderer.enable_depth_rendering()
        renderer.update_scene(data, camera=camera)
        return renderer.render().copy()


def _check_markers(model, data, camera, width, height, marker_ids) -> set[int]:
    """Each fully visible marker sphere's segmentation centroid is within 1.5 px of its projection,
    and the rendered depth at that pixel matches the sphere's front surface within 1 cm."""
    import mujoco

    cam = Camera.from_mujoco(model, data, camera, width, height)
    seg = _render(model, data, camera, width, height, "segmentation")
    depth = _render(model, data, camera, width, height, "depth")
    verified = set()
    for gid in marker_ids:
        mask = (seg[..., 0] == gid) & (seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM)
        uv, z = cam.project(data.geom_xpos[gid])
        r_px = cam.K[1, 1] * MARKER_RADIUS / z
        if mask.sum() < 0.8 * np.pi * r_px**2 or mask.sum() < 6 or not cam.in_image(uv, margin=r_px + 1):
            continue  # partly occluded or outside: its centroid is not its centre
        rows, cols = np.nonzero(mask)
        centroid = np.array([cols.mean(), rows.mean()])
        assert np.linalg.norm(centroid - uv) < 1.5, (gid, centroid, uv)
        d = cam.sample_depth(depth, uv)
        assert abs(d - (z - MARKER_RADIUS)) < 0.01
        verified.add(gid)
    return verified


def _meta_world_with_markers():
    pytest.importorskip("metaworld")
    import metaworld
    import mujoco

    path = f"{metaworld.__path__[0]}/assets/sawyer_xyz/sawyer_door_pull.xml"
    spec = mujoco.MjSpec.from_file(path)
    names = []
    for body, offset in [("hand", (0.0, 0.0, 0.12)), ("right_l4", (0.0, 0.0, 0.18)),
                         ("right_l2", (0.0, 0.0, 0.2)), ("right_l6", (0.0, 0.1, 0.0)),
                         ("world", (0.1, 0.55, 0.05)), ("world", (-0.2, 0.6, 0.2)),
                         ("world", (0.25, 0.8, 0.1)), ("world", (-0.1, 0.45, 0.3))]:
        parent = spec.worldbody if body == "world" else spec.body(body)
        geom = parent.add_geom()
        geom.name = f"marker{len(names)}"
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [MARKER_RADIUS, 0, 0]
        geom.pos = offset
        geom.rgba = [1, 0, 0, 1]
        geom.contype = geom.conaffinity = 0
        names.append(geom.name)
    model = spec.compile()
    return model, [model.geom(n).id for n in names]


@pytest.mark.slow
@pytest.mark.parametrize("width,height", [(480, 480), (320, 240)])
def test_from_mujoco_matches_segmentation_render(width, height, sawyer, door_env):
    import mujoco

    model, marker_ids = _meta_world_with_markers()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    arm_adr = [model.jnt_qposadr[model.joint(n).id] for n in sawyer.joint_names]
    q_reset = door_env.data.qpos[arm_adr].copy()  # the arm as Meta-World resets it, in view
    checked: list[int] = []
    for camera in ("corner", "corner2", "corner3", "topview"):  # AVDC's three and one from above
        seen: list[int] = []
        for _ in range(2):
            data.qpos[arm_adr] = np.clip(q_reset + rng.normal(0.0, 0.15, 7), sawyer.lower, sawyer.upper)
            mujoco.mj_forward(model, data)
            seen += _check_markers(model, data, camera, width, height, marker_ids)
        assert seen, f"{camera}: no marker fully in view to verify"
        checked += seen
    assert len(checked) >= 16  # markers fully in view
    assert set(checked) & set(marker_ids[:4]), "no robot-attached marker was verified"


SENSOR_SCENE = """
<mujoco>
  <visual><global offwidth="400" offheight="300"/></visual>
  <worldbody>
    <light pos="0 0 3"/>
    <camera name="cam" pos="0.05 -0.02 0.3" xyaxes="1 0.1 0 -0.1 1 0.2"
            sensorsize="0.0064 0.0048" focal="0.004 0.0042" principal="0.0003 -0.0002" resolution="400 300"/>
    {markers}
  </worldbody>
</mujoco>
"""


def test_from_mujoco_sensor_camera_matches_render():
    """A camera defined by sensor size, focal length and principal offset (not fovy)."""
    mujoco = pytest.importorskip("mujoco")
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(-0.4, 0.4, 12), rng.uniform(-0.3, 0.3, 12), rng.uniform(-1.2, -0.6, 12)])
    markers = "\n".join(
        f'<geom name="m{i}" type="sphere" size="{MARKER_RADIUS}" pos="{x} {y} {z}" rgba="1 0 0 1"/>'
        for i, (x, y, z) in enumerate(pts)
    )
    model = mujoco.MjModel.from_xml_string(SENSOR_SCENE.format(markers=markers))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert len(_check_markers(model, data, "cam", 400, 300, [model.geom(f"m{i}").id for i in range(12)])) >= 6


@settings(max_examples=50, deadline=None)
@given(rx=angles, ry=angles, rz=angles, f=st.floats(50.0, 2000.0), skew=st.floats(-5.0, 5.0),
       xc=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.2, 5.0)))
def test_projection_jacobian_matches_finite_differences(rx, ry, rz, f, skew, xc):
    T = np.eye(4)
    T[:3, :3] = _rotation(rx, ry, rz)
    T[:3, 3] = [0.3, -0.2, 0.5]
    cam = Camera(np.array([[f, skew, 320.0], [0.0, 1.1 * f, 240.0], [0, 0, 1]]), T, 640, 480)
    X = np.array(xc) @ T[:3, :3].T + T[:3, 3]
    eps = 1e-6 * xc[2]
    fd = np.stack([(cam.project(X + eps * e)[0] - cam.project(X - eps * e)[0]) / (2 * eps) for e in np.eye(3)], 1)
    np.testing.assert_allclose(cam.project_jacobian(X), fd, rtol=1e-5, atol=1e-6 * f)
