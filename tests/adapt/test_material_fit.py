"""Material calibration through Sionna RT's gradients moves a wrong permittivity to the truth."""

import dataclasses

from meshtwin.adapt.material_fit import CalibrationSample, fit_materials
from meshtwin.beams import l1_codebook, l2_codebook
from meshtwin.materials import MATERIALS
from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator


def _wall_twin(make_twin, material, ue):
    """BS 5 m up facing north; a 20 m wide, 10 m high wall of ``material`` 25 m north of it (no
    point reflector); the ground at z = 0."""
    wall = {
        "object_id": 2,
        "class_name": "building",
        "material": material,
        "size_m": (20.0, 1.0, 10.0),
        "base_m": (0.0, 25.0, 0.0),
    }
    return make_twin(
        objects=[wall],
        ue_m=ue,
        bs_m=(0.0, 0.0, 5.0),
        heading_deg=0.0,
        ground_z_m=0.0,
        ground_xy_m=(-60.0, 60.0, -20.0, 60.0),
    )


def test_wrong_permittivity_moves_toward_the_truth(make_twin):
    l2, l1 = l2_codebook(), l1_codebook()
    ues = [[-6.0, 12.0, 1.6], [0.0, 12.0, 1.6], [6.0, 12.0, 1.6]]
    cfg = MeshSimConfig.of(max_depth=1, diffuse=False, diffraction=False)
    measured = [
        MeshSimulator(_wall_twin(make_twin, "concrete", u), l2, l1, cfg).simulate().l2_powers
        for u in ues
    ]
    # the twin believes the wall is wood (eps_r 1.99); the truth is concrete (5.24)
    samples = [
        CalibrationSample(_wall_twin(make_twin, "wood", u), m)
        for u, m in zip(ues, measured, strict=True)
    ]
    fit = fit_materials(
        samples, l2, iterations=8, learning_rate=0.25, diffuse=False, fit_gain=False
    )
    eps0 = MATERIALS["wood"].relative_permittivity
    eps_true = MATERIALS["concrete"].relative_permittivity
    eps = fit.materials["building"].relative_permittivity
    assert eps > eps0 and abs(eps - eps_true) < 0.5 * abs(eps0 - eps_true), (eps0, eps, eps_true)
    assert fit.loss_curve[-1] < 0.5 * fit.loss_curve[0]
    report = fit.to_dict()
    assert set(report["fitted"]) == {"building", "ground"}
    assert dataclasses.asdict(fit.initial["building"])["name"] == "wood"
