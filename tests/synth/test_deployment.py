"""Deployment errors: each source changes the data as stated, the nominal site never holds a true
value, and the ground-truth sidecar round-trips."""

import copy

import numpy as np
import pytest

from meshtwin.beams.array import steering_vector
from meshtwin.camera import BSPose, CameraIntrinsics, distort_division, undistort_division
from meshtwin.data import load_site
from meshtwin.gps import latlon_to_enu
from meshtwin.synth import generate as gen
from meshtwin.synth.deployment import (
    TRUTH_FILE,
    DeploymentErrors,
    DeploymentTruth,
    draw_truth,
    fix_lag_s,
    fix_position,
    installed_camera,
    installed_weights,
    read_truth,
    write_truth,
)
from meshtwin.synth.fingerprint import fingerprint
from meshtwin.synth.scenario import ScenarioError, scenario_from_dict
from meshtwin.synth.site_file import site_for
from tests.conftest import EMPTY

#: Deployment errors large enough to see in every check (within the schema's bounds).
ERRORS = {
    "bs_heading_max_deg": 5.0,
    "camera_yaw_max_deg": 3.0,
    "camera_pitch_max_deg": 2.0,
    "lens_distortion": -0.1,
    "gps_lag_s": [0.1, 0.1],
    "gps_lag_jitter_s": 0.0,
    "beam_steering_sigma_deg": 1.0,
    "beam_gain_ripple_db": 0.5,
}


def _with_errors(errors=ERRORS, **changes):
    data = copy.deepcopy(EMPTY) | {"errors": errors} | changes
    data["ue"] = dict(data["ue"], gps_noise_m=0.0)
    return scenario_from_dict(data)


# --- the draws -----------------------------------------------------------------------------------


def test_a_world_without_errors_draws_none():
    truth = draw_truth(DeploymentErrors(), 31, 64)
    assert truth.heading_offset_deg == truth.camera_yaw_deg == truth.camera_pitch_deg == 0.0
    assert truth.gps_lag_s == 0.0 and truth.lens_distortion == 0.0
    assert not np.any(truth.beam_steering_offset_deg) and not np.any(truth.beam_gain_db)


def test_the_draws_stay_in_their_bounds_and_follow_the_seed():
    errors = _with_errors().errors
    draws = [draw_truth(errors, seed, 64) for seed in range(200)]
    heading = np.array([d.heading_offset_deg for d in draws])
    assert np.all(np.abs(heading) <= 5.0) and heading.std() > 2.0  # uniform in +-5: std 2.9
    assert all(abs(d.camera_yaw_deg) <= 3.0 and abs(d.camera_pitch_deg) <= 2.0 for d in draws)
    assert all(d.gps_lag_s == pytest.approx(0.1) for d in draws)
    steer = np.concatenate([d.beam_steering_offset_deg for d in draws])
    assert steer.std() == pytest.approx(1.0, rel=0.05)
    assert draw_truth(errors, 3, 64).to_dict() == draw_truth(errors, 3, 64).to_dict()
    assert draws[3].heading_offset_deg != draws[4].heading_offset_deg


def test_one_magnitude_changes_only_its_own_error():
    base = draw_truth(_with_errors().errors, 5, 64)
    more = draw_truth(_with_errors(ERRORS | {"camera_yaw_max_deg": 6.0}).errors, 5, 64)
    assert more.camera_yaw_deg == pytest.approx(2 * base.camera_yaw_deg)
    assert more.heading_offset_deg == base.heading_offset_deg
    assert np.array_equal(more.beam_gain_db, base.beam_gain_db)


def test_the_schema_refuses_out_of_range_errors():
    with pytest.raises(ScenarioError, match=r"errors\.bs_heading_max_deg"):
        _with_errors(ERRORS | {"bs_heading_max_deg": 90.0})
    with pytest.raises(ScenarioError, match=r"errors\.gps_lag_s"):
        _with_errors(ERRORS | {"gps_lag_s": [0.3, 0.1]})
    with pytest.raises(ScenarioError, match="unknown key 'heading'"):
        _with_errors({"heading": 1.0})


def test_a_scenario_without_errors_keeps_its_earlier_fingerprint():
    plain = scenario_from_dict(copy.deepcopy(EMPTY))
    assert "errors" not in fingerprint(plain)
    assert fingerprint(_with_errors())["errors"]["bs_heading_max_deg"] == 5.0


# --- each source, analytically -------------------------------------------------------------------


def test_a_steering_offset_moves_the_beam_peak_by_the_offset():
    n, d = 16, 0.5
    steer = np.array([-20.0, 0.0, 25.0])
    weights = steering_vector(steer, n, d) / np.sqrt(n)
    truth = DeploymentTruth(
        beam_steering_offset_deg=np.array([1.5, -2.0, 0.7]), beam_gain_db=np.array([0.0, 3.0, 0.0])
    )
    true = installed_weights(weights, steer, truth, n, d)
    grid = np.arange(-60.0, 60.0, 0.01)
    a = steering_vector(grid, n, d)
    pattern = np.abs(true.conj() @ a.T) ** 2
    model = np.abs(weights.conj() @ a.T) ** 2
    peaks = grid[np.argmax(pattern, axis=1)]
    np.testing.assert_allclose(peaks, steer + truth.beam_steering_offset_deg, atol=0.02)
    gain_db = 10 * np.log10(pattern.max(axis=1) / model.max(axis=1))
    np.testing.assert_allclose(gain_db, [0.0, 3.0, 0.0], atol=1e-9)


def test_the_camera_yaw_and_pitch_move_a_known_point_in_the_image():
    site = site_for(_with_errors())
    yaw, pitch = 2.0, 1.5
    cam = installed_camera(site, DeploymentTruth(camera_yaw_deg=yaw, camera_pitch_deg=pitch))
    nominal = site.camera
    # a far point on the nominal optical axis
    axis = nominal.pose.rotation[:, 2]
    point = nominal.pose.position_m + 200.0 * axis
    (u0, v0), _ = nominal.project(point)
    (u1, v1), _ = cam.project(point)
    k = nominal.intrinsics
    assert (u0, v0) == pytest.approx((k.cx_px, k.cy_px), abs=1e-6)
    # a counter-clockwise (left) yaw moves the point right, a down-pitch moves it up
    assert u1 - u0 == pytest.approx(k.fx_px * np.tan(np.radians(yaw)), rel=0.01)
    assert v0 - v1 == pytest.approx(k.fy_px * np.tan(np.radians(pitch)), rel=0.01)


def test_the_heading_offset_turns_the_whole_bs():
    site = site_for(_with_errors())
    cam = installed_camera(site, DeploymentTruth(heading_offset_deg=4.0))
    assert cam.pose.heading_deg == pytest.approx(site.camera.pose.heading_deg + 4.0)


def test_the_division_model_round_trips_and_keeps_the_centre():
    k = CameraIntrinsics.from_fov(960, 540, 80.0)
    rng = np.random.default_rng(0)
    uv = rng.uniform([0, 0], [960, 540], (50, 2))
    for c in (-0.2, 0.0, 0.15):
        np.testing.assert_allclose(undistort_division(distort_division(uv, k, c), k, c), uv)
    centre = [[k.cx_px, k.cy_px]]
    np.testing.assert_allclose(undistort_division(centre, k, -0.2), centre)
    # barrel: a corner's ideal point lies farther out than the pixel that shows it
    corner = np.array([[0.5, 0.5]])
    assert np.all(undistort_division(corner, k, -0.2)[0] < corner[0])


def test_the_fix_lags_along_the_velocity():
    truth = DeploymentTruth(gps_lag_s=0.05, gps_lag_jitter_s=0.01)
    lags = np.array([fix_lag_s(truth, 3, i) for i in range(2000)])
    assert lags.mean() == pytest.approx(0.05, abs=0.001)
    assert lags.std() == pytest.approx(0.01, rel=0.1)
    p = fix_position([1.0, 2.0, 1.5], [10.0, 0.0, 0.0], truth, 3, 7)
    np.testing.assert_allclose(p, [1.0 - 10.0 * fix_lag_s(truth, 3, 7), 2.0, 1.5])
    still = fix_position([1.0, 2.0, 1.5], [10.0, 0.0, 0.0], DeploymentTruth(), 3, 7)
    np.testing.assert_allclose(still, [1.0, 2.0, 1.5])


# --- the generator -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def with_and_without():
    """One sample of the empty street with the errors and without them."""
    errors = _with_errors()
    plain = _with_errors({})
    return errors, gen.simulate_sample(errors, 1), gen.simulate_sample(plain, 1)


def test_the_heading_offset_moves_the_line_of_sight_against_the_nominal_frame(with_and_without):
    scenario, got, _ = with_and_without
    truth = draw_truth(scenario.errors, scenario.seed, 64)
    site = site_for(scenario)
    los = got.paths.azimuth_deg[np.argmax(got.paths.is_los)]
    bs = BSPose(site.bs.position_m, site.bs_heading_deg)
    nominal = float(bs.azimuth_deg(got.ue_position_m[None])[0])
    # a clockwise heading offset moves every azimuth counter-clockwise by it: nominal = true - o
    assert nominal == pytest.approx(los - truth.heading_offset_deg, abs=0.05)


def test_the_fix_is_taken_a_lag_before_the_measurement(with_and_without):
    scenario, got, _ = with_and_without
    bs = scenario.bs
    east, north, _ = latlon_to_enu(*got.ue_latlon_deg, bs.latitude_deg, bs.longitude_deg)
    shift = np.hypot(east - got.ue_gps_antenna_m[0], north - got.ue_gps_antenna_m[1])
    assert shift == pytest.approx(0.1 * scenario.ue.speed_mps[0], rel=1e-3)


def test_the_lens_distortion_bends_the_render_but_not_its_centre(with_and_without):
    _, _, plain = with_and_without
    bent = gen.simulate_sample(_with_errors({"lens_distortion": -0.2}), 1).render.range_m
    flat = plain.render.range_m
    h, w = flat.shape
    # the pixels next to the optical axis (the 240x135 image's centre row, two middle columns)
    # see the same points to within the model's r^2 (1e-4 there); the edges see farther out
    centre = (h // 2, slice(w // 2 - 1, w // 2 + 1))
    np.testing.assert_allclose(bent[centre], flat[centre], rtol=1e-3)
    assert not np.allclose(bent[-1], flat[-1], rtol=1e-3, equal_nan=True)


def test_the_codebook_error_changes_the_beam_powers_only(with_and_without):
    _, _, plain = with_and_without
    scenario = _with_errors({"beam_gain_ripple_db": 1.0})
    beams = gen.simulate_sample(scenario, 1)
    np.testing.assert_array_equal(beams.render.rgb, plain.render.rgb)
    ratio_db = 10 * np.log10(beams.noiseless_powers_mw / plain.noiseless_powers_mw)
    truth = draw_truth(scenario.errors, scenario.seed, 64)
    np.testing.assert_allclose(ratio_db, truth.beam_gain_db, atol=1e-6)


def test_the_site_file_is_nominal_and_the_truth_is_a_sidecar(tmp_path):
    scenario = _with_errors(num_samples=1)
    gen.generate_scenario(scenario, tmp_path / "ds", cluster=gen.ClusterConfig(workers=1))
    site = load_site(tmp_path / "ds" / "site.json")
    truth = read_truth(tmp_path / "ds")
    assert truth.to_dict() == draw_truth(scenario.errors, scenario.seed, 64).to_dict()
    assert truth.heading_offset_deg != 0.0
    assert site.bs_heading_deg == scenario.bs.heading_deg
    assert site.camera_tilt_deg == scenario.bs.camera_tilt_deg
    assert site.l2_model == scenario.radio.codebook
    assert (tmp_path / "ds" / TRUTH_FILE).is_file()


def test_the_truth_sidecar_round_trips(tmp_path):
    truth = draw_truth(_with_errors().errors, 11, 64)
    write_truth(tmp_path, truth)
    back = read_truth(tmp_path)
    for name in ("heading_offset_deg", "camera_yaw_deg", "camera_pitch_deg", "gps_lag_s"):
        assert getattr(back, name) == getattr(truth, name)
    np.testing.assert_array_equal(back.beam_steering_offset_deg, truth.beam_steering_offset_deg)
    np.testing.assert_array_equal(back.beam_gain_db, truth.beam_gain_db)
    assert read_truth(tmp_path / "none") is None
    (tmp_path / TRUTH_FILE).write_text('{"heading_offset_deg": 1.0}')
    with pytest.raises(ValueError, match="expected the keys"):
        read_truth(tmp_path)
