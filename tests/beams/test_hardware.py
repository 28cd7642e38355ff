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


def test_the_shipped_default_weights_are_what_the_search_gives():
    from meshtwin.beams.hardware import DEFAULT_WEIGHTS_FILE, _default_arguments, _search

    args = _default_arguments()
    with np.load(DEFAULT_WEIGHTS_FILE) as data:
        shipped = data["weights"]
        assert str(data["arguments"]) == repr(args)
    np.testing.assert_allclose(_search(*args[:-1]), shipped, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(deepsense_l2_codebook().weights, shipped)


def test_write_default_weights_round_trips(tmp_path):
    from meshtwin.beams.hardware import write_default_weights

    path = write_default_weights(tmp_path / "w.npz")
    with np.load(path) as data:
        np.testing.assert_allclose(data["weights"], deepsense_l2_codebook().weights, atol=1e-12)


def _scalar_beam_for_width(target, width, n, spacing, element):
    """The search one beam at a time, as first written (the reference for the batched one)."""
    from meshtwin.beams.array import steering_vector
    from meshtwin.beams.hardware import _FINE_GRID_DEG, _fine_patterns, _half_power_widths

    def taper(sigma):
        x = np.arange(n) - (n - 1) / 2.0
        t = np.exp(-0.5 * (x / sigma) ** 2)
        return t / np.linalg.norm(t)

    def hpbw(sigma):
        w = taper(sigma) * steering_vector(target, n, spacing)
        return _half_power_widths(_fine_patterns(w[None], spacing, element))[0]

    lo, hi = 0.3, 1e3
    if hpbw(hi) < width:
        for _ in range(60):
            mid = np.sqrt(lo * hi)
            lo, hi = (mid, hi) if hpbw(mid) > width else (lo, mid)
            if hi / lo < 1.002:
                break
    steer = float(target)
    for _ in range(10):
        w = taper(hi) * steering_vector(steer, n, spacing)
        peak = _FINE_GRID_DEG[np.argmax(_fine_patterns(w[None], spacing, element)[0])]
        if abs(peak - target) < 0.05:
            break
        steer = float(np.clip(steer + (target - peak), -89.0, 89.0))
    return w


def test_other_arguments_run_the_batched_search_which_matches_the_scalar_one():
    from meshtwin.beams.hardware import _beams_for_widths

    targets = np.linspace(-49.0, 35.0, 14)
    u = np.abs(targets - targets.mean()) / (np.ptp(targets) / 2)
    widths = 12.0 + 12.0 * u**2
    batched = _beams_for_widths(targets, widths, 16, 0.5, "tr38901")
    scalar = [
        _scalar_beam_for_width(t, w, 16, 0.5, "tr38901")
        for t, w in zip(targets, widths, strict=True)
    ]
    np.testing.assert_allclose(batched, scalar, rtol=0, atol=1e-12)
    cb = deepsense_l2_codebook(num_beams=16, centre_hpbw_deg=12.0, edge_hpbw_deg=24.0)
    got = beam_widths_deg(cb)[1:-1]
    # narrow at the centre, wide at the ends (the phase steps widen the ends by up to 2 deg)
    assert got.min() == pytest.approx(12.0, abs=0.5)
    assert 23.0 <= got[0] <= 27.0 and 23.0 <= got[-1] <= 27.0


def test_vectorised_half_power_widths_match_a_scalar_walk():
    from meshtwin.beams.hardware import _FINE_GRID_DEG, _half_power_widths

    rng = np.random.default_rng(3)
    patterns = rng.random((20, _FINE_GRID_DEG.size)) ** 8  # many separate lobes

    def walk(p):
        k = int(np.argmax(p))
        lo = hi = k
        while lo > 0 and p[lo - 1] >= 0.5 * p[k]:
            lo -= 1
        while hi < p.size - 1 and p[hi + 1] >= 0.5 * p[k]:
            hi += 1
        return _FINE_GRID_DEG[hi] - _FINE_GRID_DEG[lo]

    np.testing.assert_array_equal(_half_power_widths(patterns), [walk(p) for p in patterns])
    flat = np.ones((1, _FINE_GRID_DEG.size))
    assert _half_power_widths(flat)[0] == pytest.approx(180.0)
