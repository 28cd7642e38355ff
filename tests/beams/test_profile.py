"""The paper's Eq. 1 (profile reconstruction) and Eq. 2 (beam powers from a profile)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from meshtwin.beams import l2_codebook, profile_to_beam_powers, reconstruct_profile, unit_peak

CB = l2_codebook()
B = CB.patterns


def reference_profile(powers, patterns, top_k):
    """Plain loop transcription of Eq. 1, one sample at a time."""
    out = []
    for y in powers:
        order = sorted(range(len(y)), key=lambda k: -y[k])[:top_k]
        r = np.zeros(patterns.shape[1])
        for k in order:
            r += y[k] * patterns[k]
        out.append(np.abs(r))
    return np.array(out)


def test_one_beam_reconstructs_to_its_pattern():
    y = np.zeros((1, 64))
    y[0, 20] = 2.5
    np.testing.assert_allclose(reconstruct_profile(y, B), 2.5 * B[20:21])


def test_delta_profile_gives_the_patterns_column():
    r = np.zeros((1, 180))
    r[0, 95] = 1.0  # alpha = 5 deg
    np.testing.assert_allclose(profile_to_beam_powers(r, B), B[:, 95][None])
    best = int(np.argmax(profile_to_beam_powers(r, B)))
    assert abs(CB.steering_deg[best] - 5.0) < 1.0


def test_delta_profile_round_trip_recovers_the_beam():
    # A line-of-sight-like profile: a delta at a beam's own direction, through Eq. 2 and then
    # Eq. 1 with K = 1, reconstructs to (a multiple of) that beam's pattern.
    j = 90 + 17
    r = np.zeros((1, 180))
    r[0, j] = 1.0
    y = profile_to_beam_powers(r, B)
    k = int(np.argmax(y))
    rec = reconstruct_profile(y, B, top_k=1)
    np.testing.assert_allclose(rec, y[0, k] * B[k : k + 1])
    assert abs(int(np.argmax(rec)) - j) <= 1


def test_top_k_selects_the_strongest():
    y = np.arange(64, dtype=float)[None] / 64
    r16 = reconstruct_profile(y, B, top_k=16)
    np.testing.assert_allclose(r16[0], (y[0, 48:, None] * B[48:]).sum(axis=0))
    np.testing.assert_allclose(reconstruct_profile(y, B, top_k=500), y @ B)


@settings(max_examples=50, deadline=None)
@given(
    y=arrays(np.float64, (5, 64), elements=st.floats(0, 1e3), unique=True),
    k=st.integers(1, 64),
)
def test_matches_reference_loop(y, k):
    # unique powers: with ties, "the top K" is not unique and either choice is right
    np.testing.assert_allclose(
        reconstruct_profile(y, B, top_k=k), reference_profile(y, B, k), rtol=1e-9, atol=1e-9
    )


@settings(max_examples=30, deadline=None)
@given(r=arrays(np.float64, (3, 180), elements=st.floats(0, 10, allow_subnormal=False)))
def test_eq2_is_linear_and_matches_dot_products(r):
    y = profile_to_beam_powers(r, B)
    np.testing.assert_allclose(y, np.einsum("kj,sj->sk", B, r))
    np.testing.assert_allclose(profile_to_beam_powers(2 * r, B), 2 * y)
    np.testing.assert_allclose(profile_to_beam_powers(r[0], B), y[0])


def test_nan_powers_are_never_selected():
    y = np.full((3, 64), 0.1)
    y[0, 10] = np.nan  # missing beam: the other 63 are used
    y[1, :] = np.nan  # nothing measured
    y[2, :60] = np.nan  # only 4 finite beams: fewer than K
    y[2, 60:] = [1, 2, 3, 4]
    r = reconstruct_profile(y, B)
    assert np.all(np.isfinite(r[0])) and np.all(np.isnan(r[1]))
    np.testing.assert_allclose(r[2], np.array([1, 2, 3, 4.0]) @ B[60:])
    keep = np.delete(np.arange(64), 10)
    top16 = keep[:16]  # all powers equal: any 16 finite beams; check the total weight
    assert r[0].sum() == pytest.approx((0.1 * B[top16]).sum(), rel=0.2)


@pytest.mark.parametrize(
    ("powers", "match"),
    [
        (np.ones((2, 63)), r"\(num_samples, 64\)"),
        (-np.ones((2, 64)), ">= 0"),
        (np.full((2, 64), np.inf), ">= 0"),
    ],
)
def test_bad_powers(powers, match):
    with pytest.raises(ValueError, match=match):
        reconstruct_profile(powers, B)


def test_bad_patterns_and_profiles():
    with pytest.raises(ValueError, match=r"\(num_beams, 180\)"):
        reconstruct_profile(np.ones((1, 64)), B[:, :90])
    with pytest.raises(ValueError, match="top_k"):
        reconstruct_profile(np.ones((1, 64)), B, top_k=0)
    with pytest.raises(ValueError, match=r"\(num_samples, 180\)"):
        profile_to_beam_powers(np.ones((2, 179)), B)


def _rows_with_edge_cases(rng):
    x = rng.exponential(size=(40, 180))
    x[3] = 0.0
    x[4] = -0.0
    x[5, 7] = np.nan
    x[6] = np.nan
    x[7] *= -1.0
    return x


def test_unit_peak_with_fill_is_bitwise_the_old_row_normalisation():
    """The former ``adapt.linear.normalise_profiles``: rows without a positive peak become 0."""
    x = _rows_with_edge_cases(np.random.default_rng(1))
    peak = np.max(np.abs(x), axis=-1, keepdims=True)
    old = np.divide(x, peak, out=np.zeros_like(x), where=peak > 0)
    new = unit_peak(x, fill=0.0)
    assert new.tobytes() == old.tobytes()


def test_unit_peak_is_bitwise_the_old_plot_scaling():
    """The former plot/compare helpers: ``p / peak if peak > 0 else p`` on one whole array."""
    rng = np.random.default_rng(2)
    for p in [*_rows_with_edge_cases(rng), rng.exponential(size=(3, 180))]:
        peak = np.max(np.abs(p))
        old = p / peak if peak > 0 else p
        new = unit_peak(p, axis=None)
        assert new.tobytes() == old.tobytes() and new is not p
