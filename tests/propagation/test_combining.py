"""The mesh mode's path combining: coherent |w^H sum_p c_p|^2 or incoherent sum_p |w^H c_p|^2,
the expected coherent power over unknown path phases."""

import numpy as np
import pytest

from meshtwin.beams import l1_codebook, l2_codebook, steering_vector
from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator, beam_powers_of_paths

L2, L1 = l2_codebook(), l1_codebook()
COHERENT = MeshSimConfig()
INCOHERENT = MeshSimConfig(combining="incoherent")


def _paths(azimuths_deg, amplitudes):
    """(16, num_paths) coefficients of plane waves from the given azimuths."""
    return np.stack(
        [a * steering_vector(az) for az, a in zip(azimuths_deg, amplitudes, strict=True)], axis=1
    )


def test_one_path_is_the_same_either_way():
    c = _paths([12.0], [0.3 - 0.4j])
    np.testing.assert_allclose(
        beam_powers_of_paths(L2, c, np.zeros(1), INCOHERENT),
        beam_powers_of_paths(L2, c, np.zeros(1), COHERENT),
        rtol=1e-12,
    )


def test_incoherent_is_the_mean_of_coherent_over_path_phases():
    # the mean of |a + e^{j phi} b|^2 over phi in {0, pi/2, pi, 3 pi/2} is |a|^2 + |b|^2 exactly;
    # three paths: average over 4 x 4 relative phases of paths 2 and 3
    c = _paths([-20.0, 5.0, 30.0], [1.0, 0.7j, -0.5])
    phases = np.exp(0.5j * np.pi * np.arange(4))
    mean = np.zeros(L2.num_beams)
    for p2 in phases:
        for p3 in phases:
            mean += beam_powers_of_paths(L2, c * [1.0, p2, p3], np.zeros(3), COHERENT) / 16
    np.testing.assert_allclose(
        beam_powers_of_paths(L2, c, np.zeros(3), INCOHERENT), mean, rtol=1e-12, atol=1e-12
    )


def test_a_cancelled_pair_keeps_its_power_incoherently():
    # the UE antenna above its car roof: line of sight and roof reflection from one direction,
    # equal power, opposite phase; a weaker reflection elsewhere
    c = _paths([-48.0, -48.0, -21.0], [1.0, -1.0, 0.4])
    coherent = beam_powers_of_paths(L2, c, np.zeros(3), COHERENT)
    incoherent = beam_powers_of_paths(L2, c, np.zeros(3), INCOHERENT)
    los_beam = int(np.argmax(L2.beam_powers(steering_vector(-48.0))))
    other_beam = int(np.argmax(L2.beam_powers(steering_vector(-21.0))))
    assert int(np.argmax(coherent)) == other_beam
    assert int(np.argmax(incoherent)) == los_beam


def test_no_paths_give_zeros_and_bad_shapes_are_named():
    np.testing.assert_array_equal(
        beam_powers_of_paths(L2, np.zeros((16, 0), complex), np.zeros(0), INCOHERENT),
        np.zeros(L2.num_beams),
    )
    with pytest.raises(ValueError, match=r"coefficients: expected shape \(16, num_paths\)"):
        beam_powers_of_paths(L2, np.zeros((8, 2), complex), np.zeros(2), INCOHERENT)
    with pytest.raises(ValueError, match="combining: expected one of coherent, incoherent"):
        MeshSimConfig(combining="random")


def test_the_simulator_recombines_its_own_paths(make_twin):
    # a metal wall beside the UE: line of sight plus a reflection; the incoherent simulator's
    # beam powers are the sum of each traced path's own beam power
    twin = make_twin(
        objects=[{"size_m": (30.0, 0.5, 12.0), "base_m": (0.0, 35.0, 0.0), "material": "metal"}],
        ue_m=(6.0, 20.0, 1.6),
    )
    cfg = MeshSimConfig.of(max_depth=1, samples_per_src=4000)
    coherent = MeshSimulator(twin, L2, L1, cfg).simulate()
    inc_cfg = MeshSimConfig.of(max_depth=1, samples_per_src=4000, combining="incoherent")
    incoherent = MeshSimulator(twin, L2, L1, inc_cfg).simulate()
    c = coherent.path_coefficients
    assert c.shape == (16, coherent.num_paths) and coherent.num_paths >= 2
    np.testing.assert_array_equal(incoherent.path_coefficients, c)
    expected = sum(np.abs(L2.weights.conj() @ c[:, p]) ** 2 for p in range(c.shape[1]))
    np.testing.assert_allclose(incoherent.l2_powers, expected, rtol=1e-9)
    np.testing.assert_allclose(
        coherent.l2_powers, np.abs(L2.weights.conj() @ c.sum(axis=1)) ** 2, rtol=1e-9
    )
    assert not np.allclose(incoherent.l2_powers, coherent.l2_powers, rtol=0.05, atol=0.0)
