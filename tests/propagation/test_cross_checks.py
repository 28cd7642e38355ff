"""Cross-checks between the point-reflector and the Sionna RT mesh modes, and against the truth."""

import warnings

import numpy as np
import pytest

from meshtwin import geometry as g
from meshtwin.beams import element_gain, l1_codebook, l2_codebook
from meshtwin.camera import BSPose, Camera, CameraIntrinsics
from meshtwin.perception.oracle import oracle_perception
from meshtwin.propagation.point_reflector import simulate_point
from meshtwin.propagation.sionna_mesh import MeshConfig, MeshSimulator, UEInsideMeshError
from meshtwin.reconstruct.build import build_twin
from meshtwin.reconstruct.meshing import ObjectMesh
from meshtwin.twin import DigitalTwin, PointReflector, TwinObject, TwinWarning

L2, L1 = l2_codebook(), l1_codebook()


def _plate_twin(ue):
    """BS 5 m up facing north; a 4 x 4 m metal plate 8 m east of the BS-UE line, facing it,
    centred at the specular point between BS and UE; the ground moved far below (no ground
    reflection), so the only paths are the line of sight and the plate's reflection."""
    bs = BSPose([0.0, 0.0, 5.0], heading_deg=0.0)
    cam = Camera.on_bs(bs, CameraIntrinsics.from_fov(64, 36, 110.0))
    centre = np.array([8.0, 10.0, 5.0])
    v, f = g.box([0.05, 4.0, 4.0], [8.025, 10.0, 3.0])
    plate = TwinObject(
        7,
        "car_7",
        "car",
        1.0,
        "metal",
        np.zeros((1, 3), np.float32),
        PointReflector(centre, float(bs.azimuth_deg(centre[None])[0]), 1.0),
        ObjectMesh(v, f, "box"),
    )
    gv, gf = g.quad(
        [[-500, -500, -1000], [500, -500, -1000], [500, 500, -1000], [-500, 500, -1000]]
    )
    return DigitalTwin(
        (plate,),
        ObjectMesh(gv, gf, "plane"),
        cam,
        bs,
        np.array([33.4, -111.9]),
        np.asarray(ue, float),
        True,
        None,
        {},
    )


def test_one_flat_reflector_both_modes_agree():
    twin = _plate_twin([0.0, 20.0, 5.0])
    point = simulate_point(twin, L2.patterns, L1.patterns)
    mesh = MeshSimulator(twin, L2, L1, MeshConfig(max_depth=1, diffuse=False, diffraction=False))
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


def test_ue_inside_a_mesh_is_refused():
    twin = _plate_twin([8.02, 10.0, 3.0])  # inside the plate
    with pytest.raises(UEInsideMeshError, match="inside the mesh of 'car_7'"):
        MeshSimulator(twin, L2, L1, MeshConfig(max_depth=1)).simulate()


def test_mesh_mode_reproduces_the_true_best_beam(tiny_ds):
    agree = []
    for row in range(len(tiny_ds)):
        per = oracle_perception(tiny_ds.sidecar_paths[row], (135, 240))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TwinWarning)
            twin = build_twin(
                per,
                tiny_ds.site.camera,
                tiny_ds.site.bs,
                tiny_ds.site.bs_latlon_deg,
                tiny_ds.ue_latlon_deg[row, 0],
                1.6,
            )
        res = MeshSimulator(
            twin, tiny_ds.site.l2, tiny_ds.site.l1, MeshConfig(max_depth=2, samples_per_src=20000)
        ).simulate()
        agree.append(abs(int(np.argmax(res.l2_powers)) - int(tiny_ds.beam[row])) <= 1)
    assert np.mean(agree) >= 2 / 3
