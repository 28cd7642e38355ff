"""The mesh mode's wideband beam powers: the mean over the band of |w^H h(f)|^2."""

import numpy as np
import pytest

from meshtwin.beams import l1_codebook, l2_codebook
from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator

L2, L1 = l2_codebook(), l1_codebook()


@pytest.fixture(scope="module")
def wall_twin(make_twin):
    # a metal wall beside the UE: line of sight plus a reflection with a different delay
    return make_twin(
        objects=[{"size_m": (30.0, 0.5, 12.0), "base_m": (0.0, 35.0, 0.0), "material": "metal"}],
        ue_m=(6.0, 20.0, 1.6),
    )


def test_one_subcarrier_is_the_narrowband_power(wall_twin):
    narrow = MeshSimulator(wall_twin, L2, L1, MeshSimConfig.of(max_depth=1, samples_per_src=4000))
    one = MeshSimulator(
        wall_twin,
        L2,
        L1,
        MeshSimConfig.of(max_depth=1, samples_per_src=4000, subcarriers=1, bandwidth_hz=1e8),
    )
    np.testing.assert_array_equal(narrow.simulate().l2_powers, one.simulate().l2_powers)


def test_wideband_powers_average_the_band(wall_twin):
    # an independent recomputation from the traced paths: mean over f of |w^H h(f)|^2 with
    # h(f) = sum_p c_p exp(-j 2 pi f (tau_p - tau_min)), f_m = (m - (M - 1) / 2) B / M
    from meshtwin import _rt

    m, bw = 16, 1e8
    cfg = MeshSimConfig.of(max_depth=1, samples_per_src=4000, subcarriers=m, bandwidth_hz=bw)
    sim = MeshSimulator(wall_twin, L2, L1, cfg)
    res = sim.simulate()
    paths = _rt.trace(
        sim.rts,
        wall_twin.ue_position_m,
        wall_twin.bs.position_m,
        wall_twin.bs.heading_deg,
        cfg.trace,
    )
    assert paths.num_paths >= 2
    tau = paths.delay_s - paths.delay_s.min()
    expected = np.zeros(L2.num_beams)
    for k in range(m):
        f = (k - (m - 1) / 2) * bw / m
        h = paths.coefficients @ np.exp(-2j * np.pi * f * tau)
        expected += np.abs(L2.weights.conj() @ h) ** 2 / m
    np.testing.assert_allclose(res.l2_powers, expected, rtol=1e-9)
    narrow = MeshSimulator(wall_twin, L2, L1, MeshSimConfig.of(max_depth=1, samples_per_src=4000))
    assert not np.allclose(res.l2_powers, narrow.simulate().l2_powers, rtol=0.05, atol=0.0)


def test_bad_wideband_settings_are_named():
    with pytest.raises(ValueError, match="bandwidth_hz"):
        MeshSimConfig.of(subcarriers=8)
    with pytest.raises(ValueError, match="subcarriers"):
        MeshSimConfig.of(subcarriers=0)
