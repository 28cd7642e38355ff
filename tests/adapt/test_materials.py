"""Material calibration through Sionna RT's gradients moves a wrong permittivity to the truth."""

import dataclasses

import numpy as np

from meshtwin import geometry as g
from meshtwin.adapt.materials import CalibrationSample, fit_materials
from meshtwin.beams import l1_codebook, l2_codebook
from meshtwin.camera import BSPose, Camera, CameraIntrinsics
from meshtwin.materials import MATERIALS
from meshtwin.propagation.sionna_mesh import MeshConfig, MeshSimulator
from meshtwin.reconstruct.meshing import ObjectMesh
from meshtwin.twin import DigitalTwin, TwinObject


def _twin(material, ue):
    bs = BSPose([0.0, 0.0, 5.0], 0.0)
    cam = Camera.on_bs(bs, CameraIntrinsics.from_fov(64, 36, 110.0))
    v, f = g.box([20.0, 1.0, 10.0], [0.0, 25.0, 0.0])
    wall = TwinObject(
        2,
        "building_2",
        "building",
        1.0,
        material,
        np.zeros((1, 3), np.float32),
        None,
        ObjectMesh(v, f, "box"),
    )
    gv, gf = g.quad([[-60, -20, 0], [60, -20, 0], [60, 60, 0], [-60, 60, 0]])
    return DigitalTwin(
        (wall,),
        ObjectMesh(gv, gf, "plane"),
        cam,
        bs,
        np.array([33.4, -111.9]),
        np.asarray(ue, float),
        True,
        None,
        {},
    )


def test_wrong_permittivity_moves_toward_the_truth():
    l2, l1 = l2_codebook(), l1_codebook()
    ues = [[-6.0, 12.0, 1.6], [0.0, 12.0, 1.6], [6.0, 12.0, 1.6]]
    cfg = MeshConfig(max_depth=1, diffuse=False, diffraction=False)
    measured = [MeshSimulator(_twin("concrete", u), l2, l1, cfg).simulate().l2_powers for u in ues]
    # the twin believes the wall is wood (eps_r 1.99); the truth is concrete (5.24)
    samples = [CalibrationSample(_twin("wood", u), m) for u, m in zip(ues, measured, strict=True)]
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
