"""Depth models: ground plane, disparity and scale fits, DepthModel on stub graphs, errors."""

import numpy as np
import pytest

from meshtwin.camera import pixel_centres
from meshtwin.perception.base import PerceptionError
from meshtwin.perception.onnx import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    DepthModel,
    depth_input_size,
    disparity_to_range,
    fit_disparity_to_ground,
    fit_ground_scale,
    ground_plane_range,
    ray_cosines,
)

from .onnx_graphs import (
    channel_mean_model,
    constant_model,
    disparity_from_range,
    raycast,
    street_camera,
)

A_TRUE, B_TRUE = -0.21 / 37, 1 / 37  # disparity = 37 / z + 0.21
CAM = street_camera(96, 54)
WALL = ("box", (10.0, -5.0, 0.0), (11.0, 5.0, 5.0))  # 10 m ahead, 10 m wide, 5 m tall


def _scene():
    rng, hit = raycast(CAM, [WALL])
    return rng, hit, disparity_from_range(rng, CAM, A_TRUE, B_TRUE)


def _image():
    return np.full((54, 96, 3), 128, np.uint8)


def test_ground_plane_range_is_exact_and_inf_above_the_horizon():
    cam = street_camera(97, 55, height_m=6.0, tilt_deg=10.0)
    g = ground_plane_range(cam)
    assert g.shape == (55, 97)
    assert g[27, 48] == pytest.approx(6.0 / np.sin(np.radians(10.0)))  # the optical axis
    rays = cam.pixel_to_world_ray(pixel_centres(cam.intrinsics))
    finite = np.isfinite(g)
    points = cam.pose.position_m + rays * np.where(finite, g, 0.0)[..., None]
    np.testing.assert_allclose(points[finite][:, 2], 0.0, atol=1e-9)
    assert np.all(rays[~finite][:, 2] >= 0)  # no ground where the ray looks up
    assert not finite[0].any() and finite[-1].all()


def test_fit_recovers_known_affine_parameters_despite_the_wall():
    rng, hit, disp = _scene()
    ground = ground_plane_range(CAM)
    cos = ray_cosines(CAM.intrinsics)
    wall = hit == 1
    assert wall.sum() > 0.15 * np.sum(np.isfinite(ground))  # the wall hides much of the ground
    a, b, inliers = fit_disparity_to_ground(disp, ground, cos)
    # Wall pixels at its foot agree with the plane within the 5 % band and stay in the fit.
    assert a == pytest.approx(A_TRUE, rel=0.01) and b == pytest.approx(B_TRUE, rel=0.01)
    assert inliers[(hit == 0) & (ground < 150)].all()
    assert inliers[wall].mean() < 0.2
    est = disparity_to_range(disp, a, b, cos)
    assert np.abs(est[wall] / rng[wall] - 1).max() < 0.02
    assert np.all(np.isinf(est[hit == -1]))  # sky: A + B * disp = 0
    # A single least-squares fit (no iteration) is pulled off by the wall pixels.
    a1, b1, _ = fit_disparity_to_ground(disp, ground, cos, iterations=1)
    err1 = np.abs(disparity_to_range(disp, a1, b1, cos)[wall] / rng[wall] - 1).mean()
    assert err1 > 10 * np.abs(est[wall] / rng[wall] - 1).mean()


def test_fit_with_noisy_disparity_stays_within_two_percent():
    rng, hit, disp = _scene()
    noise = np.random.default_rng(1).normal(0.0, 0.01, disp.shape)
    noisy = disp * (1 + noise)
    cos = ray_cosines(CAM.intrinsics)
    a, b, _ = fit_disparity_to_ground(noisy, ground_plane_range(CAM), cos)
    est = disparity_to_range(noisy, a, b, cos)
    wall = hit == 1
    assert np.mean(np.abs(est[wall] / rng[wall] - 1)) < 0.02


def test_fit_needs_ground_pixels():
    ground = np.full((10, 10), np.inf)
    with pytest.raises(PerceptionError, match="only 0 pixels see the ground plane"):
        fit_disparity_to_ground(np.ones((10, 10)), ground)


def test_fit_ground_scale_recovers_a_global_scale():
    rng, hit, _ = _scene()
    ground = ground_plane_range(CAM)
    scale, inliers = fit_ground_scale(rng * 1.25, ground)
    assert scale == pytest.approx(0.8, rel=1e-9)
    assert inliers[(hit == 0) & (ground < 150)].all() and inliers[hit == 1].mean() < 0.2


def test_depth_input_size_matches_depth_anything():
    assert depth_input_size((540, 960)) == (518, 924)
    assert depth_input_size((960, 540)) == (924, 518)
    assert depth_input_size((518, 518)) == (518, 518)
    h, w = depth_input_size((54, 96))
    assert h % 14 == 0 and w % 14 == 0 and min(h, w) >= 518


def test_relative_depth_model_end_to_end(tmp_path):
    rng, hit, disp = _scene()
    path = constant_model(tmp_path / "da.onnx", {"image": (1, 3, 54, 96)}, {"depth": disp[None]})
    model = DepthModel(path)
    assert model.input_size == (54, 96)
    pred = model.predict(_image(), CAM)
    finite = hit >= 0
    err = np.abs(pred.range_m[finite] / rng[finite] - 1)
    assert err.max() < 0.02
    assert np.all(np.isinf(pred.range_m[hit == -1]))
    assert pred.params["b_per_m"] == pytest.approx(B_TRUE, rel=1e-4)
    np.testing.assert_allclose(pred.raw, disp, rtol=1e-5)


def test_depth_model_output_may_have_a_channel_axis(tmp_path):
    rng, hit, disp = _scene()
    path = constant_model(
        tmp_path / "da4.onnx",
        {"pixel_values": (1, 3, 54, 96)},
        {"predicted_depth": disp[None, None]},
    )
    pred = DepthModel(path).predict(_image(), CAM)
    np.testing.assert_allclose(pred.range_m[hit == 1], rng[hit == 1], rtol=0.02)


def test_dynamic_depth_model_gets_the_preprocessed_image_at_518(tmp_path):
    model = DepthModel(channel_mean_model(tmp_path / "dyn.onnx"))
    assert model.input_size is None
    assert model.input_size_for((54, 96)) == depth_input_size((54, 96))
    img = np.zeros((54, 96, 3), np.uint8)
    img[:, 48:] = 255
    out = model.infer(img)
    assert out.shape == (54, 96)
    mean, std = np.array(IMAGENET_MEAN), np.array(IMAGENET_STD)
    np.testing.assert_allclose(out[:, :45], np.mean(-mean / std), rtol=1e-5)
    np.testing.assert_allclose(out[:, 51:], np.mean((1 - mean) / std), rtol=1e-5)
    small = DepthModel(channel_mean_model(tmp_path / "dyn2.onnx"), input_size=(28, 56))
    assert small.input_size_for((54, 96)) == (28, 56)
    assert small.infer(img).shape == (54, 96)


def test_metric_depth_model_with_and_without_ground_scale(tmp_path):
    rng, hit, _ = _scene()
    z = np.where(np.isfinite(rng), rng * ray_cosines(CAM.intrinsics), 80.0) * 1.25
    path = constant_model(tmp_path / "pf.onnx", {"input": (1, 3, 54, 96)}, {"output": z[None]})
    finite = hit >= 0
    plain = DepthModel(path, kind="metric").predict(_image(), CAM)
    np.testing.assert_allclose(plain.range_m[finite], 1.25 * rng[finite], rtol=1e-5)
    scaled = DepthModel(path, kind="metric", ground_scale=True).predict(_image(), CAM)
    assert scaled.params["scale"] == pytest.approx(0.8, rel=1e-5)
    np.testing.assert_allclose(scaled.range_m[finite], rng[finite], rtol=1e-5)


def test_metric_output_declared_relative_is_refused(tmp_path):
    rng, _, _ = _scene()
    z = np.where(np.isfinite(rng), rng, 80.0)
    path = constant_model(tmp_path / "m.onnx", {"image": (1, 3, 54, 96)}, {"depth": z[None]})
    with pytest.raises(PerceptionError, match=r"m\.onnx: .*B = .* <= 0.*kind='metric'"):
        DepthModel(path).predict(_image(), CAM)


def test_depth_model_interface_errors(tmp_path):
    nhwc = constant_model(
        tmp_path / "a.onnx", {"image": (1, 54, 96, 3)}, {"depth": np.zeros((1, 54, 96))}
    )
    with pytest.raises(PerceptionError) as err:
        DepthModel(nhwc)
    assert str(err.value) == (
        "a.onnx: expected one input of shape (1, 3, H, W), got 'image' (1, 54, 96, 3)"
    )
    two = constant_model(
        tmp_path / "b.onnx",
        {"image": (1, 3, 8, 8), "mask": (1, 1, 8, 8)},
        {"d": np.zeros((1, 8, 8))},
    )
    with pytest.raises(PerceptionError, match=r"got 'image' \(1, 3, 8, 8\), 'mask' \(1, 1, 8, 8\)"):
        DepthModel(two)
    bad_out = constant_model(
        tmp_path / "c.onnx", {"image": (1, 3, 8, 8)}, {"depth": np.zeros((8, 8))}
    )
    with pytest.raises(
        PerceptionError, match=r"\(1, H, W\) or \(1, 1, H, W\), got 'depth' \(8, 8\)"
    ):
        DepthModel(bad_out)
    two_ch = constant_model(
        tmp_path / "e.onnx", {"image": (1, 3, 8, 8)}, {"depth": np.zeros((1, 2, 8, 8))}
    )
    with pytest.raises(PerceptionError, match=r"got \(1, 2, 8, 8\)"):
        DepthModel(two_ch).infer(np.zeros((8, 8, 3), np.uint8))
    ok = constant_model(
        tmp_path / "f.onnx", {"image": (1, 3, 8, 8)}, {"depth": np.zeros((1, 8, 8))}
    )
    with pytest.raises(PerceptionError, match=r"input_size \(16, 16\) differs"):
        DepthModel(ok, input_size=(16, 16))
    with pytest.raises(PerceptionError, match="'relative' or 'metric'"):
        DepthModel(ok, kind="disparity")
    with pytest.raises(
        PerceptionError, match=r"depth_anything_v2\.onnx: relative depth model file"
    ):
        DepthModel(tmp_path / "depth_anything_v2.onnx")


def test_image_must_match_the_camera(tmp_path):
    _, _, disp = _scene()
    path = constant_model(tmp_path / "da.onnx", {"image": (1, 3, 54, 96)}, {"depth": disp[None]})
    with pytest.raises(PerceptionError, match=r"got 48x27 px, but the camera intrinsics are 96x54"):
        DepthModel(path).predict(np.zeros((27, 48, 3), np.uint8), CAM)
    with pytest.raises(
        PerceptionError, match=r"dtype uint8, got shape \(54, 96, 3\) and dtype float64"
    ):
        DepthModel(path).predict(np.zeros((54, 96, 3)), CAM)
