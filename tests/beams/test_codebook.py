"""L1/L2 codebooks, their patterns, the L1 -> L2 refinement and measured-pattern files."""

import numpy as np
import pytest

from meshtwin.beams import (
    Codebook,
    angle_grid_deg,
    l1_codebook,
    l1_refinement,
    l2_codebook,
    load_patterns,
    pattern_at,
    save_patterns,
    steering_vector,
)


@pytest.fixture(scope="module")
def l2():
    return l2_codebook()


@pytest.fixture(scope="module")
def l1():
    return l1_codebook()


def test_l2_shapes_and_span(l2):
    assert l2.num_beams == 64
    assert l2.patterns.shape == (64, 180)
    assert l2.weights.shape == (64, 16)
    assert l2.steering_deg[0] == -50.0 and l2.steering_deg[-1] == 50.0
    np.testing.assert_allclose(np.linalg.norm(l2.weights, axis=1), 1.0)


def test_iso_l2_beam_peaks_at_its_steering_angle():
    cb = l2_codebook(element_pattern="iso")
    grid = angle_grid_deg()
    peaks = grid[np.argmax(cb.patterns, axis=1)]
    assert np.all(np.abs(peaks - cb.steering_deg) <= 0.5 + 1e-9)
    np.testing.assert_allclose(cb.patterns.max(axis=1), 16.0, rtol=0.02)


def test_pattern_is_array_factor_times_element_gain(l2):
    from meshtwin.beams import element_gain

    grid = angle_grid_deg()
    k = 17
    af = np.abs(steering_vector(grid) @ l2.weights[k].conj()) ** 2
    np.testing.assert_allclose(l2.patterns[k], af * element_gain(grid))


def test_sine_spacing_is_uniform_in_sine():
    cb = l2_codebook(spacing="sine")
    s = np.sin(np.radians(cb.steering_deg))
    np.testing.assert_allclose(np.diff(s), np.diff(s)[0])


def test_l1_is_wider_and_covers_the_span(l1, l2):
    assert l1.num_beams == 6
    np.testing.assert_allclose(l1.steering_deg, -50 + 100 / 6 * (np.arange(6) + 0.5))
    # only the 4 centre elements are excited
    np.testing.assert_array_equal(
        np.abs(l1.weights[0]) > 0, (np.arange(16) >= 6) & (np.arange(16) < 10)
    )
    grid = angle_grid_deg()

    def hpbw(p):
        return np.sum(p >= p.max() / 2)

    assert hpbw(l1.patterns[2]) > 2.5 * hpbw(l2.patterns[32])
    # The array factors cover the span: every direction is within 3 dB (in fact 1.2 dB) of the
    # best L1 beam's peak. (The element pattern's roll-off, -7 dB at 50 deg, is common to all
    # beams of both codebooks, so coverage is a property of the array factor.)
    iso = l1_codebook(element_pattern="iso")
    span = (grid >= -50) & (grid <= 50)
    best = (iso.patterns / iso.patterns.max(axis=1, keepdims=True)).max(axis=0)
    assert np.all(best[span] >= 10 ** (-1.2 / 10))
    assert np.all(grid[np.argmax(iso.patterns, axis=1)] - iso.steering_deg <= 0.5 + 1e-9)


def test_refinement_partitions_the_l2_beams(l1, l2):
    r = l1_refinement(l1, l2)
    assert r.shape == (6, 64)
    np.testing.assert_array_equal(r.sum(axis=0), 1)
    assert r.sum(axis=1).min() >= 9
    # contiguous, ordered blocks: L1 beam i refines the i-th slice of L2 beams
    owner = np.argmax(r, axis=0)
    assert np.all(np.diff(owner) >= 0)


def test_beam_powers_of_a_plane_wave(l2):
    h = steering_vector(-20.0)
    p = l2.beam_powers(h[None])
    assert p.shape == (1, 64)
    best = int(np.argmax(p))
    assert abs(l2.steering_deg[best] - -20.0) < 1.6 / 2 + 1e-9
    assert p[0, best] <= 16.0 + 1e-9


def test_pattern_at_interpolates(l2):
    mid = pattern_at(l2, [10.5])[0]
    grid = angle_grid_deg()
    j = np.searchsorted(grid, 10.0)
    np.testing.assert_allclose(mid, 0.5 * (l2.patterns[:, j] + l2.patterns[:, j + 1]))


def test_npz_round_trip(tmp_path, l2):
    path = save_patterns(l2, tmp_path / "cb.npz")
    back = load_patterns(path, name="L2")
    np.testing.assert_allclose(back.patterns, l2.patterns)
    np.testing.assert_allclose(back.steering_deg, l2.steering_deg)
    np.testing.assert_allclose(back.weights, l2.weights)
    assert not list(tmp_path.glob("*.tmp"))


def test_measured_csv_is_resampled_and_zero_outside(tmp_path):
    az = np.arange(-50.0, 50.5, 0.5)  # a measurement with 0.5 deg steps over -50..50
    pats = np.stack([np.exp(-(((az - c) / 8.0) ** 2)) for c in (-30.0, 0.0, 25.0)])
    table = np.column_stack([az, pats.T])
    f = tmp_path / "measured.csv"
    np.savetxt(f, table, delimiter=",", header="azimuth_deg,b0,b1,b2", comments="")
    cb = load_patterns(f)
    grid = angle_grid_deg()
    assert cb.patterns.shape == (3, 180)
    np.testing.assert_allclose(cb.steering_deg, [-30.0, 0.0, 25.0])
    inside = (grid >= -50) & (grid <= 50)
    np.testing.assert_allclose(
        cb.patterns[:, inside], np.stack([np.interp(grid[inside], az, p) for p in pats])
    )
    assert np.all(cb.patterns[:, ~inside] == 0)
    assert cb.weights is None
    with pytest.raises(ValueError, match="no weights"):
        cb.beam_powers(np.ones((1, 16)))


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("azimuth_deg,b0\n1,abc\n", "numeric CSV"),
        ("azimuth_deg,b0\n1,-0.5\n2,1\n", "linear power"),
        ("azimuth_deg,b0\n1,0.5\n1,1\n", "repeat"),
    ],
)
def test_bad_measured_files(tmp_path, content, match):
    f = tmp_path / "bad.csv"
    f.write_text(content)
    with pytest.raises(ValueError, match=match):
        load_patterns(f)


def test_missing_and_unknown_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_patterns(tmp_path / "none.npz")
    (tmp_path / "x.mat").write_bytes(b"")
    with pytest.raises(ValueError, match=r"\.npz or \.csv"):
        load_patterns(tmp_path / "x.mat")
    np.savez(tmp_path / "k.npz", angles=np.zeros(3))
    with pytest.raises(ValueError, match="azimuth_deg"):
        load_patterns(tmp_path / "k.npz")


def test_codebook_validation():
    with pytest.raises(ValueError, match=r"\(2, 180\)"):
        Codebook("x", np.zeros(2), np.zeros((2, 90)))
    with pytest.raises(ValueError, match="non-negative"):
        Codebook("x", np.zeros(1), -np.ones((1, 180)))
    with pytest.raises(ValueError, match="span_deg"):
        l2_codebook(span_deg=(50, -50))
    with pytest.raises(ValueError, match="subarray_elements"):
        l1_codebook(subarray_elements=17)
