import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nbvplan.camera import Camera, Intrinsics, rotation_cam_from_world
from nbvplan.errors import InputError

K = Intrinsics.from_hfov(640, 480, 90.0)


@given(pitch=st.floats(-90, 90), yaw=st.floats(-360, 360))
@settings(max_examples=50, deadline=None)
def test_rotation_is_proper(pitch, yaw):
    r = rotation_cam_from_world(math.radians(pitch), math.radians(yaw))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_nadir_yaw0_has_image_up_north_and_right_east():
    cam = Camera((0, 0, 10), -90, 0, K)
    pixels, depth = cam.project(np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], float))
    np.testing.assert_allclose(depth, 10.0)
    assert pixels[1, 0] > K.cx_px and pixels[1, 1] == pytest.approx(K.cy_px)  # east: right
    assert pixels[0, 1] < K.cy_px and pixels[0, 0] == pytest.approx(K.cx_px)  # north: up
    np.testing.assert_allclose(pixels[2], [K.cx_px, K.cy_px])


@pytest.mark.parametrize(("pitch", "yaw", "forward"), [
    (0, 0, (0, 1, 0)),
    (0, 90, (1, 0, 0)),
    (0, 180, (0, -1, 0)),
    (-45, 90, (math.sqrt(0.5), 0, -math.sqrt(0.5))),
    (-90, 37, (0, 0, -1)),
])
def test_viewing_direction(pitch, yaw, forward):
    np.testing.assert_allclose(Camera((0, 0, 0), pitch, yaw, K).forward_w, forward, atol=1e-12)


def test_horizon_camera_has_image_down_pointing_down():
    cam = Camera((0, 0, 0), 0, 0, K)
    pixels, _ = cam.project(np.array([[0, 10, -1.0]]))
    assert pixels[0, 1] > K.cy_px


def test_project_then_pixel_rays_round_trip():
    rng = np.random.default_rng(1)
    cam = Camera((3, -2, 20), -60, 123, K)
    points = cam.center_w + 30 * rng.normal(size=(50, 3))
    pixels, depth = cam.project(points)
    front = depth > 0
    rays = cam.pixel_rays_w(pixels[front])
    expected = points[front] - cam.center_w
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(rays, expected, atol=1e-10)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(2)
    cam = Camera((1, 2, 30), -70, 40, K)
    points = np.column_stack([rng.uniform(-10, 10, 20), rng.uniform(-10, 10, 20),
                              rng.uniform(0, 5, 20)])
    jac = cam.projection_jacobian(points)
    h = 1e-6
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        numeric = (cam.project(points + step)[0] - cam.project(points - step)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, :, axis], numeric, rtol=1e-6, atol=1e-6)


def test_hfov_focal_round_trip():
    k = Intrinsics.from_hfov(4000, 3000, 84.0)
    assert k.hfov_deg == pytest.approx(84.0)
    assert k.focal_px == pytest.approx(2000 / math.tan(math.radians(42)))
    assert k.scaled(0.5).hfov_deg == pytest.approx(84.0)


def test_in_image_excludes_points_behind_and_outside():
    cam = Camera((0, 0, 10), -90, 0, K)
    pts = np.array([[0, 0, 0], [0, 0, 20], [100, 0, 0], [9.99, 0, 0], [0, 7.49, 0]], float)
    assert cam.in_image(pts).tolist() == [True, False, False, True, True]


@pytest.mark.parametrize(("kwargs", "field"), [
    (dict(position_m=(0, 0, math.nan), pitch_deg=0, yaw_deg=0), "position_m"),
    (dict(position_m=(0, 0), pitch_deg=0, yaw_deg=0), "position_m"),
    (dict(position_m=(0, 0, 0), pitch_deg=400, yaw_deg=0), "pitch_deg"),
    (dict(position_m=(0, 0, 0), pitch_deg=-91, yaw_deg=0), "pitch_deg"),
    (dict(position_m=(0, 0, 0), pitch_deg=0, yaw_deg=math.inf), "yaw_deg"),
    (dict(position_m=(0, 0, 0), pitch_deg="0", yaw_deg=0), "pitch_deg"),
])
def test_bad_pose_raises_input_error(kwargs, field):
    with pytest.raises(InputError) as info:
        Camera(intrinsics=K, **kwargs)
    assert info.value.field == field


@pytest.mark.parametrize(("args", "field"), [
    ((640, 480, 0.0), "hfov_deg"), ((640, 480, 180.0), "hfov_deg"),
    ((640, 480, math.nan), "hfov_deg"), ((0, 480, 60.0), "width_px"),
])
def test_bad_intrinsics(args, field):
    with pytest.raises(InputError) as info:
        Intrinsics.from_hfov(*args)
    assert info.value.field == field
    with pytest.raises(InputError):
        Intrinsics(640, 480, 0.0)
    with pytest.raises(InputError):
        Intrinsics(640, 0, 100.0)


def _footprint_by_svd(camera, points_w, normals_w):
    """Reference ground sample distance: 1 / the smallest singular value of the projection's
    Jacobian restricted to each point's tangent plane (the plane's basis from an SVD)."""
    jacobians = camera.projection_jacobian(points_w)
    out = []
    for jacobian, normal in zip(jacobians, normals_w, strict=True):
        tangent = np.linalg.svd(np.asarray(normal)[None, :])[2][1:].T  # (3, 2) basis of n-perp
        out.append(1.0 / np.linalg.svd(jacobian @ tangent, compute_uv=False).min())
    return np.array(out)


def test_nadir_footprint_over_flat_ground_is_height_over_focal_everywhere():
    from nbvplan.camera import pixel_footprint_m

    camera = Camera((3.0, -2.0, 40.0), -90.0, 25.0, K)
    # The image centre and its four corners (just inside), on flat ground 40 m below.
    pixels = np.array([[320, 240], [0.5, 0.5], [639.5, 0.5], [0.5, 479.5], [639.5, 479.5]])
    rays = camera.pixel_rays_w(pixels)
    points = camera.center_w + rays * (40.0 / -rays[:, 2:3])
    up = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    gsd = camera.footprint_m(points, up)
    np.testing.assert_allclose(gsd, 40.0 / K.focal_px, rtol=1e-12)
    # The normal's sign does not matter, and a zero (ill-defined) normal faces the camera.
    np.testing.assert_allclose(camera.footprint_m(points, -up), gsd, rtol=1e-12)
    points_c = camera.to_camera_frame(points)
    np.testing.assert_allclose(pixel_footprint_m(points_c, np.zeros_like(points_c),
                                                 K.focal_px), points_c[:, 2] / K.focal_px)
    # The simpler z / (f |n . r|) overstates it off the axis by 1 / cos(phi).
    cos_phi = -rays[:, 2]
    assert np.all(40.0 / (K.focal_px * cos_phi[1:]) > 1.5 * gsd[1:])


@pytest.mark.parametrize("tilt_deg", [0.0, 40.0, 75.0])
def test_footprint_on_a_tilted_plane_on_the_axis_is_z_over_f_cos_tilt(tilt_deg):
    camera = Camera((0.0, -20.0, 0.0), 0.0, 0.0, K)  # level, looking north along +y
    tilt = math.radians(tilt_deg)
    normal = np.array([[0.0, -math.cos(tilt), math.sin(tilt)]])  # tilted back from the camera
    gsd = camera.footprint_m(np.array([[0.0, 0.0, 0.0]]), normal)
    assert gsd[0] == pytest.approx(20.0 / (K.focal_px * math.cos(tilt)), rel=1e-12)


def test_footprint_equals_the_singular_value_reference_anywhere():
    rng = np.random.default_rng(3)
    for _ in range(20):
        camera = Camera(rng.uniform(-5, 5, 3), rng.uniform(-90, 0), rng.uniform(-180, 180), K)
        pixels = rng.uniform([0, 0], [640, 480], size=(30, 2))
        points = camera.center_w + camera.pixel_rays_w(pixels) * rng.uniform(2, 60, (30, 1))
        normals = rng.normal(size=(30, 3))
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        np.testing.assert_allclose(camera.footprint_m(points, normals),
                                   _footprint_by_svd(camera, points, normals), rtol=1e-7)


def test_a_grazing_view_has_no_finite_footprint():
    camera = Camera((0.0, -20.0, 0.0), 0.0, 0.0, K)
    along_the_ray = np.array([[1.0, 0.0, 0.0]])  # the surface contains the ray
    assert np.isinf(camera.footprint_m(np.array([[0.0, 0.0, 0.0]]), along_the_ray)[0])
