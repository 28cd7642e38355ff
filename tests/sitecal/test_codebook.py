"""The codebook fit against a plain-NumPy reference: line-of-sight powers formed from known
per-beam steering offsets and gains, with azimuth noise like a DGPS track's, are recovered; a
codebook without errors gets none; a beam seen on one side of its peak only keeps its model."""

import numpy as np
import pytest

from meshtwin.beams.array import steering_vector
from meshtwin.beams.codebook import steered_weights
from meshtwin.data.site import Site
from meshtwin.sitecal.codebook import MIN_BEAM_SAMPLES, fit_codebook

SITE = Site(
    name="x", bs_latitude_deg=0.0, bs_longitude_deg=0.0, bs_height_m=4.0, bs_heading_deg=0.0
)
L2 = SITE.l2
B = L2.num_beams


def _los_powers(weights, azimuth_deg, rng, sample_spread_db=3.0, beam_noise_db=0.3):
    """Linear powers |w^H a|^2 of plane waves, each sample scaled by its own path gain and
    each power by a small measurement noise."""
    a = steering_vector(azimuth_deg, 16, 0.5)
    p = np.abs(weights.conj() @ a.T).T ** 2
    p = p * 10 ** (rng.normal(0.0, sample_spread_db, azimuth_deg.size) / 10)[:, None]
    return p * 10 ** (rng.normal(0.0, beam_noise_db, p.shape) / 10)


def test_known_offsets_and_gains_are_recovered():
    rng = np.random.default_rng(1)
    offsets, gains = rng.normal(0.0, 1.0, B), rng.normal(0.0, 0.5, B)
    true_w = steered_weights(L2.weights, L2.steering_deg, offsets, gains, 16, 0.5)
    theta = rng.uniform(-50.0, 36.0, 300)
    measured_theta = theta + rng.normal(0.0, 0.3, theta.size)  # a DGPS track's azimuth error
    fit = fit_codebook(
        _los_powers(true_w, theta, rng), measured_theta, L2.weights, L2.steering_deg, 0.5
    )
    f = fit.fitted
    assert f.sum() >= 50
    want_offsets = offsets - offsets[f].mean()
    want_gains = gains - gains[f].mean()
    err_offsets = np.sqrt(np.mean((fit.offsets_deg[f] - want_offsets[f]) ** 2))
    err_gains = np.sqrt(np.mean((fit.gains_db[f] - want_gains[f]) ** 2))
    assert err_offsets < 0.3 and err_gains < 0.25
    assert fit.residual_db < 0.6 * fit.model_residual_db
    assert fit.offsets_deg[f].mean() == pytest.approx(0.0, abs=1e-9)
    assert np.all(fit.offsets_deg[~f] == 0.0) and np.all(fit.gains_db[~f] == 0.0)


def test_a_codebook_without_errors_gets_none():
    rng = np.random.default_rng(2)
    theta = rng.uniform(-50.0, 36.0, 300)
    p = _los_powers(L2.weights, theta, rng)
    fit = fit_codebook(
        p, theta + rng.normal(0.0, 0.3, theta.size), L2.weights, L2.steering_deg, 0.5
    )
    assert np.sqrt(np.mean(fit.offsets_deg[fit.fitted] ** 2)) < 0.15
    assert np.sqrt(np.mean(fit.gains_db[fit.fitted] ** 2)) < 0.15


def test_a_beam_seen_on_one_side_of_its_peak_keeps_its_model():
    rng = np.random.default_rng(3)
    k = 32
    peak = float(L2.steering_deg[k])
    theta = peak + np.array([0.5, 1.0, 1.5, 2.0, 2.5])  # all left of the peak
    fit = fit_codebook(_los_powers(L2.weights, theta, rng), theta, L2.weights, L2.steering_deg, 0.5)
    assert fit.samples[k] >= MIN_BEAM_SAMPLES and not fit.fitted[k]
    assert fit.offsets_deg[k] == 0.0 and fit.gains_db[k] == 0.0


def test_shapes_that_do_not_agree_are_refused():
    with pytest.raises(ValueError, match="do not agree"):
        fit_codebook(np.ones((3, B)), np.zeros(4), L2.weights, L2.steering_deg, 0.5)
