"""The DeepSense-like codebook reproduces the measured properties it is built from."""

import numpy as np
import pytest

from meshtwin.beams import l2_codebook
from meshtwin.beams.array import angle_grid_deg
from meshtwin.beams.codebook import array_patterns
from meshtwin.beams.hardware import (
    beam_widths_deg,
    codebook_properties,
    deepsense_l2_codebook,
    peak_azimuths_deg,
)


@pytest.fixture(scope="module")
def cb():
    return deepsense_l2_codebook()


def test_uniform_broadside_beamwidth_is_the_analytic_one():
    # 16-element half-wavelength ULA, uniform weights, isotropic elements: HPBW = 0.886 * 2 / N rad
    iso = l2_codebook(num_beams=3, span_deg=(-10.0, 10.0), element_pattern="iso")
    width = beam_widths_deg(iso, element_pattern="iso")[1]
    assert width == pytest.approx(np.degrees(0.886 * 2 / 16), abs=0.1)


def test_steering_span_and_monotonic_peaks(cb):
    peaks = peak_azimuths_deg(cb)[1:-1]
    assert peaks[0] == pytest.approx(-49.0, abs=0.1)
    assert peaks[-1] == pytest.approx(35.0, abs=0.1)
    assert np.all(np.diff(peaks) > 0)
    np.testing.assert_allclose(peaks, cb.steering_deg[1:-1], atol=0.1)


def test_flat_peak_gains_and_degenerate_edge_beams(cb):
    props = codebook_properties(cb)
    assert props["peak_gain_spread_db"] <= 2.0 + 1e-6
    np.testing.assert_allclose(props["edge_beam_peaks_db"], [-8.6, -10.8], atol=0.05)
    # the edge beams have no clean main lobe: their half-power region is not one narrow lobe
    fine = cb.patterns[[0, -1]]
    assert np.all(np.sum(fine >= 0.5 * fine.max(axis=1, keepdims=True), axis=1) > 2)


def test_narrow_at_the_centre_wide_at_the_ends(cb):
    widths = beam_widths_deg(cb)[1:-1]
    centre = widths[np.argmin(np.abs(cb.steering_deg[1:-1] - (-7.0)))]
    assert 9.0 <= centre <= 10.0
    assert 24.0 <= widths[0] <= 28.5 and 24.0 <= widths[-1] <= 28.5
    assert widths.min() == pytest.approx(centre, abs=0.2)


def test_patterns_are_those_of_the_weights(cb):
    np.testing.assert_allclose(cb.patterns, array_patterns(cb.weights), rtol=1e-12)
    assert cb.patterns.shape == (64, angle_grid_deg().size)


def test_the_3gpp_codebook_rolls_off_where_the_hardware_does_not():
    props = codebook_properties(l2_codebook())
    assert props["peak_gain_spread_db"] > 6.0  # the roll-off the realism issue measured


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"num_beams": 3}, "at least 4"),
        ({"span_deg": (10.0, -10.0)}, "span_deg"),
        ({"centre_hpbw_deg": 30.0, "edge_hpbw_deg": 10.0}, "beamwidths"),
        ({"peak_rolloff_db": -1.0}, "peak_rolloff_db"),
        ({"edge_beam_peaks_db": (3.0, -1.0)}, "edge_beam_peaks_db"),
    ],
)
def test_bad_parameters_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        deepsense_l2_codebook(**kw)
