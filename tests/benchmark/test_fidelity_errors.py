"""The ladder's error-source rows: the corrected site holds exactly the true value of its
source, the true codebook moves each beam by its offset, a world without the error skips the
row, and GPS-LoS told the true heading beats the nominal one on a world with a large offset."""

import copy

import numpy as np
import pytest

from meshtwin.benchmark import fidelity_errors
from meshtwin.benchmark.fidelity import FidelitySettings, run_ladder
from meshtwin.data import read_scenario
from meshtwin.parallel import ClusterConfig
from meshtwin.synth.deployment import DeploymentTruth, read_truth
from meshtwin.synth.generate import generate_scenario
from meshtwin.synth.scenario import scenario_from_dict
from tests.conftest import TINY

#: The tiny street with a large heading offset (5.5 deg at its seed 7: about 4 beams), a camera
#: turned against the array, a lens, a lag and codebook errors; the UE within 10 deg of the
#: boresight, away from the edge beams that a few degrees do not change.
ERRORS = copy.deepcopy(TINY) | {
    "name": "errors",
    "num_samples": 4,
    "image": {"width_px": 128, "height_px": 72},
    "ue": {"lanes": [1], "speed_mps": [8.0, 8.0], "max_azimuth_deg": 10.0, "gps_noise_m": 0.0},
    "radio": {"max_depth": 1, "samples_per_src": 20000, "diffuse": False},
    "errors": {
        "bs_heading_max_deg": 10.0,
        "camera_yaw_max_deg": 5.0,
        "camera_pitch_max_deg": 3.0,
        "lens_distortion": -0.05,
        "gps_lag_s": [0.1, 0.2],
        "beam_steering_sigma_deg": 1.0,
        "beam_gain_ripple_db": 0.5,
    },
}
RAYS, DEPTH = 20000, 1


@pytest.fixture(scope="module")
def errors_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("errors") / "errors"
    generate_scenario(scenario_from_dict(ERRORS), root, cluster=ClusterConfig(workers=1))
    return root


def _settings(rows, samples=4):
    return FidelitySettings(
        samples=samples, max_depth=DEPTH, samples_per_src=RAYS, rows=tuple(rows), seed=0
    )


def test_the_true_site_corrects_exactly_its_sources(errors_dataset):
    ds = read_scenario(errors_dataset)
    truth = read_truth(errors_dataset)
    nominal = ds.site
    heading = fidelity_errors.true_site(nominal, truth, ["heading"])
    assert heading.bs_heading_deg == pytest.approx(
        (nominal.bs_heading_deg + truth.heading_offset_deg) % 360
    )
    assert heading.camera_yaw_deg == nominal.camera_yaw_deg == 0.0
    camera = fidelity_errors.true_site(nominal, truth, ["camera"])
    assert camera.bs_heading_deg == nominal.bs_heading_deg
    assert camera.camera_yaw_deg == truth.camera_yaw_deg
    assert camera.camera_tilt_deg == pytest.approx(nominal.camera_tilt_deg + truth.camera_pitch_deg)
    assert fidelity_errors.true_site(nominal, truth, ["lens"]).camera_lens_distortion == -0.05
    assert fidelity_errors.true_site(nominal, truth, ["lag"]).ue_gps_lag_s == truth.gps_lag_s
    assert fidelity_errors.true_site(nominal, truth, ["codebook"]) == nominal
    with pytest.raises(ValueError, match="unknown error sources"):
        fidelity_errors.true_site(nominal, truth, ["compass"])


def test_the_true_codebook_moves_each_beam_by_its_offset(tiny_ds):
    site = tiny_ds.site
    n = site.l2.num_beams
    none = DeploymentTruth(beam_steering_offset_deg=np.zeros(n), beam_gain_db=np.zeros(n))
    np.testing.assert_allclose(fidelity_errors.true_codebook(site, none).patterns, site.l2.patterns)
    steered = DeploymentTruth(beam_steering_offset_deg=np.full(n, 4.0), beam_gain_db=np.zeros(n))
    moved = fidelity_errors.true_codebook(site, steered)
    centre = range(20, 44)  # the regular beams near boresight (1-deg bins of the 180 grid)
    shift = [np.argmax(moved.patterns[k]) - np.argmax(site.l2.patterns[k]) for k in centre]
    assert np.all(np.abs(np.array(shift) - 4) <= 1)
    scaled = DeploymentTruth(beam_steering_offset_deg=np.zeros(n), beam_gain_db=np.full(n, -3.0))
    np.testing.assert_allclose(
        fidelity_errors.true_codebook(site, scaled).patterns, site.l2.patterns * 10 ** (-0.3)
    )


def test_a_world_without_the_error_skips_its_rows(tiny_dataset, monkeypatch):
    rows = ["noisy_mild+all+true_heading", "gps_los_track+true_site"]
    rec = run_ladder(tiny_dataset, _settings(rows, samples=1), log=lambda _: None)
    assert rec["rows"] == []
    assert set(rec["settings"]["skipped"]) == set(rows)
    assert rec["settings"]["skipped"][rows[0]] == "the dataset has no heading error"
    # data written before the sidecar existed (or real data) have none
    monkeypatch.setattr("meshtwin.synth.deployment.read_truth", lambda root: None)
    rec = run_ladder(tiny_dataset, _settings(rows[:1], samples=1), log=lambda _: None)
    assert "deployment-error sidecar" in rec["settings"]["skipped"][rows[0]]


def test_gps_los_told_the_true_site_beats_the_nominal_one(errors_dataset):
    truth = read_truth(errors_dataset)
    assert abs(truth.heading_offset_deg) > 4.0
    rows = ["gps_los_track", "gps_los_track+true_site"]
    rec = run_ladder(errors_dataset, _settings(rows), log=lambda _: None)
    got = {r["name"]: r for r in rec["rows"]}
    nominal, told = got["gps_los_track"], got["gps_los_track+true_site"]
    # about 4 beams off (the UE within 10 deg of boresight, where the beams are regular)
    assert told["dba"] > nominal["dba"] and told["top1"] > nominal["top1"]
    assert told["p50_top1_db"] < nominal["p50_top1_db"]


def test_each_twin_row_is_built_on_its_corrected_site(errors_dataset, monkeypatch):
    """The rows hand the dt_mesh twin the corrected site (and the true codebook), nothing else."""
    seen = {}

    def spy(**kw):
        def row(ctx, rows):
            seen[ctx.current] = (ctx.ds.site, kw)
            return np.tile(np.arange(64), (len(rows), 1))

        return row

    monkeypatch.setattr(fidelity_errors, "dt_mesh_row", spy)
    names = [f"noisy_mild+all+true_{s}" for s in fidelity_errors.ERROR_SOURCES]
    names += ["noisy_mild+all+true_site", "noisy_mild+all+true_site+exact_gps"]
    rec = run_ladder(errors_dataset, _settings(names, samples=1), log=lambda _: None)
    assert [r["name"] for r in rec["rows"]] == names
    nominal = read_scenario(errors_dataset).site
    truth = read_truth(errors_dataset)
    for name, (site, kw) in seen.items():
        source = name.split("+true_")[1]
        want = fidelity_errors.ERROR_SOURCES if source.startswith("site") else (source,)
        assert site == fidelity_errors.true_site(nominal, truth, want)
        assert (kw["l2"] is not None) == ("codebook" in want)
        assert kw["exact_gps"] == name.endswith("exact_gps")


def test_the_lens_and_codebook_rows_run_on_a_distorted_world(errors_dataset):
    rows = ["noisy_mild+all", "noisy_mild+all+true_lens", "noisy_mild+all+true_codebook"]
    rec = run_ladder(errors_dataset, _settings(rows, samples=2), log=lambda _: None)
    assert [r["name"] for r in rec["rows"]] == rows
    assert all(r["n"] == 2 for r in rec["rows"])
