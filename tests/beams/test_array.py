"""Steering vectors and the element pattern."""

import numpy as np
import pytest

from meshtwin.beams import angle_grid_deg, element_gain, steering_vector


def test_grid():
    g = angle_grid_deg()
    assert g.shape == (180,)
    assert g[0] == -90.0 and g[-1] == 89.0
    np.testing.assert_array_equal(np.diff(g), 1.0)


def test_steering_vector_unit_modulus_and_broadside():
    a = steering_vector([0.0, 30.0, -70.0])
    assert a.shape == (3, 16)
    np.testing.assert_allclose(np.abs(a), 1.0)
    np.testing.assert_allclose(a[0], 1.0)


def test_phase_step_matches_half_wavelength_spacing():
    a = steering_vector(30.0)
    step = np.angle(a[1:] / a[:-1])
    np.testing.assert_allclose(step, np.pi * np.sin(np.radians(30.0)))


def test_matched_filter_peaks_at_own_angle():
    grid = np.linspace(-90, 90, 3601)
    for theta in (-50.0, -12.3, 0.0, 41.0):
        w = steering_vector(theta) / 4.0
        gain = np.abs(steering_vector(grid) @ w.conj()) ** 2
        assert grid[np.argmax(gain)] == pytest.approx(theta, abs=0.05)
        assert gain.max() == pytest.approx(16.0)


def test_elevation_shrinks_the_phase_step():
    a = steering_vector(90.0, elevation_deg=60.0)
    np.testing.assert_allclose(np.angle(a[1] / a[0]), np.pi * 0.5)


def test_element_gain_3gpp():
    assert 10 * np.log10(element_gain(0.0)) == pytest.approx(8.0)
    assert 10 * np.log10(element_gain(32.5)) == pytest.approx(5.0)  # -3 dB at half the HPBW
    assert 10 * np.log10(element_gain(150.0)) == pytest.approx(-22.0)
    np.testing.assert_array_equal(element_gain([10.0, 80.0], "iso"), [1.0, 1.0])
    with pytest.raises(ValueError, match="tr38901"):
        element_gain(0.0, "dipole")


def test_bad_arguments():
    with pytest.raises(ValueError, match="num_antennas"):
        steering_vector(0.0, num_antennas=0)
    with pytest.raises(ValueError, match="spacing"):
        steering_vector(0.0, spacing_wavelengths=-0.5)
