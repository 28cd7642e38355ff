"""Pinhole camera and frames: analytic cases, round trips and random poses."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from meshtwin.camera import (
    BSPose,
    Camera,
    CameraIntrinsics,
    CameraPose,
    azimuth_deg,
    camera_to_pixel,
    depth_to_points,
    elevation_deg,
    in_image,
    pixel_centres,
    pixel_to_ray,
    rotation_bs_to_world,
    rotation_camera_to_bs,
)

K = CameraIntrinsics.from_fov(960, 540, 110.0)


def test_intrinsics_from_fov():
    assert K.fx_px == pytest.approx(480 / np.tan(np.radians(55)))
    assert K.hfov_deg == pytest.approx(110.0)
    assert K.vfov_deg == pytest.approx(np.degrees(2 * np.arctan(270 / K.fy_px)))
    assert (K.cx_px, K.cy_px) == (480.0, 270.0)
    np.testing.assert_allclose(K.matrix @ [0, 0, 1], [480, 270, 1])


def test_image_edge_rays_span_the_field_of_view():
    left, right = pixel_to_ray([[0.0, 270.0], [960.0, 270.0]], K)
    assert np.degrees(np.arccos(left @ right)) == pytest.approx(110.0)
    assert left[0] < 0  # u = 0 is the image's left edge, camera x points right


def test_pixel_centres_convention():
    c = pixel_centres(CameraIntrinsics.from_fov(4, 3, 90))
    assert c.shape == (3, 4, 2)
    np.testing.assert_array_equal(c[2, 1], [1.5, 2.5])


@settings(max_examples=100, deadline=None)
@given(u=st.floats(0, 960), v=st.floats(0, 540), depth=st.floats(0.5, 500))
def test_pixel_ray_pixel_round_trip(u, v, depth):
    ray = pixel_to_ray([u, v], K)
    assert np.linalg.norm(ray) == pytest.approx(1.0)
    uv, front = camera_to_pixel(ray * depth, K)
    assert front
    np.testing.assert_allclose(uv, [u, v], atol=1e-7)


def test_range_and_z_depth_agree_on_a_fronto_parallel_plane():
    k = CameraIntrinsics.from_fov(64, 36, 110.0)
    z = np.full((36, 64), 10.0)
    p_z = depth_to_points(z, k, kind="z")
    np.testing.assert_allclose(p_z[..., 2], 10.0)
    rng = np.linalg.norm(p_z, axis=-1)
    p_r = depth_to_points(rng, k, kind="range")
    np.testing.assert_allclose(p_r, p_z, atol=1e-9)
    uv, _ = camera_to_pixel(p_r, k)
    np.testing.assert_allclose(uv, pixel_centres(k), atol=1e-9)


def test_invalid_depth_gives_nan_points():
    k = CameraIntrinsics.from_fov(4, 2, 90.0)
    d = np.array([[1.0, 0.0, np.inf, -2.0], [np.nan, 1.0, 1.0, 1.0]])
    p = depth_to_points(d, k)
    bad = ~np.isfinite(p).all(axis=-1)
    np.testing.assert_array_equal(bad, [[False, True, True, True], [True, False, False, False]])


def test_depth_shape_is_checked():
    with pytest.raises(ValueError, match=r"expected shape \(540, 960\)"):
        depth_to_points(np.ones((960, 540)), K)


def test_points_behind_are_flagged():
    uv, front = camera_to_pixel([[0, 0, -1.0], [0, 0, 1.0]], K)
    np.testing.assert_array_equal(front, [False, True])
    assert np.isnan(uv[0]).all()
    np.testing.assert_array_equal(in_image(uv, K), [False, True])


@pytest.mark.parametrize(
    ("heading", "boresight", "left"),
    [(0, [0, 1, 0], [-1, 0, 0]), (90, [1, 0, 0], [0, 1, 0]), (180, [0, -1, 0], [1, 0, 0])],
)
def test_bs_axes_for_compass_headings(heading, boresight, left):
    r = rotation_bs_to_world(heading)
    np.testing.assert_allclose(r[:, 0], boresight, atol=1e-12)
    np.testing.assert_allclose(r[:, 1], left, atol=1e-12)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_azimuth_is_counter_clockwise_from_boresight():
    bs = BSPose([0.0, 0.0, 5.0], heading_deg=90.0)  # facing east
    north_east = bs.azimuth_deg([[10.0, 10.0, 0.0]])  # left of an east-facing boresight
    south_east = bs.azimuth_deg([[10.0, -10.0, 0.0]])
    np.testing.assert_allclose(north_east, 45.0)
    np.testing.assert_allclose(south_east, -45.0)
    assert azimuth_deg([1.0, 0, 0]) == 0.0
    assert elevation_deg([1.0, 0, 1.0]) == pytest.approx(45.0)


def test_positive_azimuth_is_on_the_left_of_the_image():
    bs = BSPose([0.0, 0.0, 5.0], heading_deg=30.0)
    cam = Camera.on_bs(bs, K)
    p_bs = np.array([[10.0, 3.0, 0.0], [10.0, -3.0, 0.0]])
    uv, _ = cam.project(bs.bs_to_world(p_bs))
    assert uv[0, 0] < K.cx_px < uv[1, 0]


def test_down_tilt_moves_the_horizon_up_in_the_image():
    bs = BSPose([0.0, 0.0, 5.0], heading_deg=0.0)
    far_horizon = bs.bs_to_world([[1e6, 0.0, 0.0]])
    level, _ = Camera.on_bs(bs, K).project(far_horizon)
    tilted, _ = Camera.on_bs(bs, K, tilt_deg=10.0).project(far_horizon)
    assert level[0, 1] == pytest.approx(K.cy_px)
    assert tilted[0, 1] == pytest.approx(K.cy_px - K.fy_px * np.tan(np.radians(10.0)))


def test_roll_rotates_clockwise_seen_from_behind():
    r = rotation_camera_to_bs(0.0, 90.0)
    # rolled 90 deg clockwise, the image's x axis (right) points down in the BS frame
    np.testing.assert_allclose(r[:, 0], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    heading=st.floats(-360, 360),
    tilt=st.floats(-60, 60),
    roll=st.floats(-30, 30),
    x=st.floats(-50, 50),
    y=st.floats(-50, 50),
    z=st.floats(0, 20),
)
def test_world_camera_round_trips(heading, tilt, roll, x, y, z):
    cam = Camera(K, CameraPose(np.array([x, y, z]), heading, tilt, roll))
    pts = np.random.default_rng(0).normal(size=(20, 3)) * 30
    np.testing.assert_allclose(cam.camera_to_world(cam.world_to_camera(pts)), pts, atol=1e-9)
    bs = BSPose(np.array([x, y, z]), heading)
    np.testing.assert_allclose(bs.world_to_bs(bs.bs_to_world(pts)), pts, atol=1e-9)
    # pixel -> world ray -> pixel
    uv = np.array([[10.5, 20.5], [480.0, 270.0], [900.25, 500.75]])
    ray = cam.pixel_to_world_ray(uv)
    back, front = cam.project(cam.pose.position_m + 7.0 * ray)
    assert front.all()
    np.testing.assert_allclose(back, uv, atol=1e-6)


def test_depth_to_world_lands_on_the_ground_plane():
    # A camera 6 m up, tilted 20 deg down, sees the ground z = 0: range depth from an exact
    # ray-plane intersection must back-project onto z = 0.
    k = CameraIntrinsics.from_fov(96, 54, 110.0)
    cam = Camera(k, CameraPose(np.array([0.0, 0.0, 6.0]), 45.0, 20.0))
    rays = cam.pixel_to_world_ray(pixel_centres(k))
    t = np.where(rays[..., 2] < 0, -6.0 / rays[..., 2], np.nan)
    pts = cam.depth_to_world(t, kind="range")
    hit = np.isfinite(t)
    assert hit.mean() > 0.5
    np.testing.assert_allclose(pts[hit][:, 2], 0.0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"hfov_deg": 180.0}, "hfov_deg"),
        ({"hfov_deg": np.nan}, "finite"),
        ({"width_px": 0}, "positive"),
    ],
)
def test_bad_intrinsics(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CameraIntrinsics.from_fov(**kwargs)


def test_bad_poses():
    with pytest.raises(ValueError, match="position_m"):
        BSPose([0.0, 1.0], 0.0)
    with pytest.raises(ValueError, match="tilt_deg"):
        CameraPose(np.zeros(3), 0.0, tilt_deg=120.0)
    with pytest.raises(ValueError, match="heading_deg"):
        BSPose(np.zeros(3), float("nan"))


def test_a_step_to_the_image_right_is_found():
    # BS facing north (heading 0): east is to the right of the image, west to the left
    cam = Camera.on_bs(BSPose([0.0, 0.0, 5.0], heading_deg=0.0), K)
    ahead = [0.0, 20.0, 1.0]
    assert cam.moves_right(ahead, [1.0, 0.0, 0.0])
    assert not cam.moves_right(ahead, [-1.0, 0.0, 0.0])
    assert not cam.moves_right([0.0, -20.0, 1.0], [1.0, 0.0, 0.0])  # behind the camera
