"""Cross-checks between the point-reflector and the Sionna RT mesh modes, and against the truth."""

import numpy as np
import pytest

from meshtwin.beams import element_gain, l1_codebook, l2_codebook
from meshtwin.propagation.point_reflector import simulate_point
from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator, UEInsideMeshError

L2, L1 = l2_codebook(), l1_codebook()

#: A 4 x 4 m metal plate (0.05 m thick) 8 m east of the BS-UE line, facing it, its point
#: reflector (gamma = 1) at the plate's centre.
PLATE = {
    "object_id": 7,
    "class_name": "car",
    "material": "metal",
    "size_m": (0.05, 4.0, 4.0),
    "base_m": (8.025, 10.0, 3.0),
    "reflector_m": (8.0, 10.0, 5.0),
    "reflectance": 1.0,
}


def _plate_twin(make_twin, ue):
    """BS 5 m up facing north; the plate centred at the specular point between BS and UE; the
    ground moved far below (no ground reflection), so the only paths are the line of sight and
    the plate's reflection."""
    return make_twin(
        objects=[PLATE],
        ue_m=ue,
        bs_m=(0.0, 0.0, 5.0),
        heading_deg=0.0,
        ground_z_m=-1000.0,
        ground_xy_m=(-500.0, 500.0, -500.0, 500.0),
    )


def test_one_flat_reflector_both_modes_agree(make_twin):
    twin = _plate_twin(make_twin, [0.0, 20.0, 5.0])
    point = simulate_point(twin, L2.patterns, L1.patterns)
    mesh = MeshSimulator(
        twin, L2, L1, MeshSimConfig.of(max_depth=1, diffuse=False, diffraction=False)
    )
    res = mesh.simulate()
    # the ground, 1 km below, still gives a -158 dB bounce: leave it out
    kinds = np.where(np.array(res.path_object) == "ground", "far-ground", np.array(res.path_kind))
    assert sorted(kinds[kinds != "far-ground"]) == ["LoS", "R"]
    az_mesh = {k: res.path_azimuth_deg[kinds == k][0] for k in ("LoS", "R")}
    az_point = dict(zip(point.path_kind, point.path_azimuth_deg, strict=True))
    assert az_mesh["LoS"] == pytest.approx(az_point["LoS"], abs=1.0)
    assert az_mesh["R"] == pytest.approx(az_point["P"], abs=1.0)
    assert az_point["P"] == pytest.approx(np.degrees(np.arctan2(-8.0, 10.0)))
    # the mesh mode's powers include the BS element pattern; remove it to compare
    p_mesh = {k: res.path_power[kinds == k][0] / element_gain(az_mesh[k]) for k in az_mesh}
    p_point = dict(zip(point.path_kind, point.path_power, strict=True))
    ratio_mesh = 10 * np.log10(p_mesh["R"] / p_mesh["LoS"])
    ratio_point = 10 * np.log10(p_point["P"] / p_point["LoS"])
    # documented tolerance: 0.5 dB (metal |Gamma|^2 = 1 vs gamma = 1; finite plate)
    assert ratio_mesh == pytest.approx(ratio_point, abs=0.5)
    assert ratio_point == pytest.approx(20 * np.log10(20.0 / (2 * np.hypot(8.0, 10.0))))


def test_ue_inside_a_mesh_is_refused(make_twin):
    twin = _plate_twin(make_twin, [8.02, 10.0, 3.0])  # inside the plate
    with pytest.raises(UEInsideMeshError, match="inside the mesh of 'car_7'"):
        MeshSimulator(twin, L2, L1, MeshSimConfig.of(max_depth=1)).simulate()


def test_simulate_or_why_names_the_fallback(make_twin):
    from meshtwin.propagation.sionna_mesh import MESH_FALLBACKS, simulate_or_why

    inside = MeshSimulator(_plate_twin(make_twin, [8.02, 10.0, 3.0]), L2, L1)
    assert simulate_or_why(inside) == (None, "ue_inside_mesh")
    res, why = simulate_or_why(
        MeshSimulator(
            _plate_twin(make_twin, [0.0, 20.0, 5.0]), L2, L1, MeshSimConfig.of(max_depth=1)
        )
    )
    assert why is None and res.num_paths > 0

    class NoPaths:  # a tracer that found nothing
        def simulate(self):
            return type("R", (), {"num_paths": 0})()

    assert simulate_or_why(NoPaths()) == (None, "no_paths")
    assert MESH_FALLBACKS == ("ue_inside_mesh", "no_paths")


def test_mesh_mode_reproduces_the_true_best_beam(tiny_ds, make_twin):
    agree = []
    for row in range(len(tiny_ds)):
        twin = make_twin(sample=row, ue_antenna_height_m=1.6)
        res = MeshSimulator(
            twin,
            tiny_ds.site.l2,
            tiny_ds.site.l1,
            MeshSimConfig.of(max_depth=2, samples_per_src=20000),
        ).simulate()
        agree.append(abs(int(np.argmax(res.l2_powers)) - int(tiny_ds.beam[row])) <= 1)
    assert np.mean(agree) >= 2 / 3
