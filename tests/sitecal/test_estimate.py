"""The calibration estimators on arrays: analytic cases with known answers, outliers included."""

import numpy as np
import pytest

from meshtwin.beams import l2_codebook
from meshtwin.beams.codebook import pattern_at
from meshtwin.sitecal.estimate import (
    beam_azimuths_deg,
    fit_camera_yaw,
    fit_ground_pitch,
    fit_heading_and_lag,
    image_azimuths_deg,
)


def test_a_plane_wave_profile_is_matched_to_its_azimuth():
    cb = l2_codebook()
    truth = np.array([-33.3, -5.0, 0.0, 12.35, 40.1])
    powers = 7.0 * pattern_at(cb, truth)  # any scale
    az, sim = beam_azimuths_deg(powers, lambda a: pattern_at(cb, a), (-60.0, 60.0))
    np.testing.assert_allclose(az, truth, atol=0.05)
    np.testing.assert_allclose(sim, 1.0, atol=1e-9)
    # a missing beam is left out; an all-missing row has no similarity
    powers[1, 3] = np.nan
    powers[2] = np.nan
    az, sim = beam_azimuths_deg(powers, lambda a: pattern_at(cb, a), (-60.0, 60.0))
    assert az[1] == pytest.approx(truth[1], abs=0.1) and np.isnan(sim[2])


def test_heading_and_lag_are_recovered_despite_outliers():
    rng = np.random.default_rng(0)
    n = 120
    gps = rng.uniform(-40, 40, n)
    rate = np.where(np.arange(n) < n // 2, 1.0, -1.0) * rng.uniform(10, 40, n)  # both ways
    offset, lag = 2.5, 0.08
    beam = gps + offset + rate * lag + rng.normal(0, 0.3, n)
    beam[::10] += rng.uniform(15, 40, 12)  # blocked line of sight: a reflection's azimuth
    fit = fit_heading_and_lag(beam, gps, rate)
    assert fit.values[0] == pytest.approx(offset, abs=0.1)
    assert fit.values[1] == pytest.approx(lag, abs=0.005)
    assert not np.any(fit.inliers[::10])
    assert np.all(fit.sigmas > 0)


def test_a_fit_with_fewer_samples_than_unknowns_is_refused():
    with pytest.raises(ValueError, match="more than 2 usable samples"):
        fit_heading_and_lag([1.0, np.nan], [0.0, 0.0], [1.0, 1.0])


def test_the_camera_yaw_is_the_robust_mean_difference():
    rng = np.random.default_rng(1)
    array_az = rng.uniform(-40, 40, 60)
    image_az = array_az - 1.7 + rng.normal(0, 0.2, 60)
    image_az[:5] += 9.0  # another car taken for the UE's
    fit = fit_camera_yaw(array_az, image_az)
    assert fit.values[0] == pytest.approx(1.7, abs=0.08) and not np.any(fit.inliers[:5])


def test_an_instance_azimuth_is_the_middle_of_its_mask():
    az = np.tile(np.linspace(40, -40, 81), (10, 1))  # columns from left to right
    inst = np.zeros(az.shape, dtype=int)
    inst[2:8, 10:21] = 4  # azimuths 30..20 deg
    out = image_azimuths_deg(inst, [4, 9], az)
    assert out[0] == pytest.approx(25.0) and np.isnan(out[1])


def test_the_ground_slope_gives_the_pitch_error():
    rng = np.random.default_rng(2)
    x = rng.uniform(3, 40, 2000)
    y = rng.uniform(-15, 15, 2000)
    delta = np.radians(1.2)
    z = -4.0 + np.tan(delta) * x + rng.normal(0, 0.02, x.size)
    pts = np.stack([x, y, z], axis=1)
    pts[:50, 2] += 1.0  # a curb, a parked car's wheel: off the plane
    pitch, sigma = fit_ground_pitch(pts, max_range_m=30.0)
    assert pitch == pytest.approx(1.2, abs=0.02) and 0 < sigma < 0.02
    with pytest.raises(ValueError, match="ground points"):
        fit_ground_pitch(pts[:3], 30.0)
