"""Site calibration on generated data: known offsets injected by the generator and recovered
from 100 samples at 10 Hz, only the calibration samples read, and one clear line for each bad
input of ``meshtwin calibrate``."""

import copy
import dataclasses
import json

import numpy as np
import pytest

from meshtwin.cli import main
from meshtwin.data import load_site, read_scenario, save_site
from meshtwin.parallel import ClusterConfig
from meshtwin.sitecal import CalibrationInputError, calibrate_site, calibrated_site
from meshtwin.synth.deployment import read_truth
from meshtwin.synth.generate import generate_scenario
from meshtwin.synth.scenario import scenario_from_dict
from tests.conftest import EMPTY

#: An empty street (every sample in line of sight but for the other road users), both lanes
#: (passes in both directions), DGPS-like fixes, and every deployment error the calibration
#: estimates, with lags and offsets of the size the paper's setting implies.
CALIB = copy.deepcopy(EMPTY) | {
    "name": "calib",
    "num_samples": 100,
    "image": {"width_px": 160, "height_px": 90},
    "ue": {"lanes": [0, 1], "speed_mps": [8.0, 12.0], "max_azimuth_deg": 40.0, "gps_noise_m": 0.1},
    "radio": {"max_depth": 1, "samples_per_src": 20000, "diffuse": False},
    "errors": {
        "bs_heading_max_deg": 3.0,
        "camera_yaw_max_deg": 3.0,
        "camera_pitch_max_deg": 2.0,
        "gps_lag_s": [0.05, 0.15],
        "gps_lag_jitter_s": 0.01,
        "beam_steering_sigma_deg": 0.5,
        "beam_gain_ripple_db": 0.5,
    },
}


@pytest.fixture(scope="module")
def calib_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("calib") / "calib"
    generate_scenario(scenario_from_dict(CALIB), root, cluster=ClusterConfig(workers=1))
    return root


@pytest.fixture(scope="module")
def oracle_fit(calib_dataset):
    ds = read_scenario(calib_dataset)
    return ds, calibrate_site(ds, range(100))


def test_the_injected_offsets_are_recovered(calib_dataset, oracle_fit):
    _, cal = oracle_fit
    truth = read_truth(calib_dataset)
    assert abs(truth.heading_offset_deg) > 0.5 and abs(truth.camera_yaw_deg) > 0.5
    assert cal.heading_offset_deg == pytest.approx(truth.heading_offset_deg, abs=0.5)
    assert cal.camera_yaw_deg == pytest.approx(truth.camera_yaw_deg, abs=0.5)
    assert cal.gps_lag_s == pytest.approx(truth.gps_lag_s, abs=0.020)
    assert cal.camera_pitch_deg == pytest.approx(truth.camera_pitch_deg, abs=0.5)
    assert cal.samples == 100 and cal.used["heading_and_lag"] >= 50


def test_the_noisy_perception_still_recovers_the_camera_yaw(calib_dataset, oracle_fit):
    ds, _ = oracle_fit
    cal = calibrate_site(ds, range(100), perception="noisy", noise="mild", seed=3)
    truth = read_truth(calib_dataset)
    assert cal.camera_yaw_deg == pytest.approx(truth.camera_yaw_deg, abs=0.5)


def test_only_the_calibration_samples_are_read(oracle_fit):
    ds, _ = oracle_fit
    first = calibrate_site(ds, range(60))
    powers = ds.powers.copy()
    powers[60:] = np.nan
    fixes = ds.ue_latlon_deg.copy()
    fixes[60:] += 0.01  # a kilometre away
    spoiled = dataclasses.replace(ds, powers=powers, ue_latlon_deg=fixes)
    assert calibrate_site(spoiled, range(60)).to_dict() == first.to_dict()


def test_the_calibrated_site_holds_the_estimates(oracle_fit):
    ds, cal = oracle_fit
    site = calibrated_site(ds.site, cal)
    assert site.bs_heading_deg == pytest.approx(ds.site.bs_heading_deg + cal.heading_offset_deg)
    assert site.camera_yaw_deg == cal.camera_yaw_deg and site.ue_gps_lag_s == cal.gps_lag_s
    assert site.camera_tilt_deg == pytest.approx(ds.site.camera_tilt_deg + cal.camera_pitch_deg)
    # the camera is turned by the yaw against the corrected boresight
    assert site.camera.pose.heading_deg == pytest.approx(site.bs_heading_deg - cal.camera_yaw_deg)


def test_the_codebooks_beam_errors_are_recovered(calib_dataset, oracle_fit):
    """The per-beam steering offsets and gains, against the truth with the mean removed (a
    common offset is the heading's): on 100 samples at 10 Hz the errors are halved."""
    ds, cal = oracle_fit
    truth = read_truth(calib_dataset)
    offsets, gains = np.array(cal.beam_steering_offsets_deg), np.array(cal.beam_gain_offsets_db)
    fitted = offsets != 0.0
    assert cal.used["codebook_beams"] == fitted.sum() >= 40
    want_offsets = truth.beam_steering_offset_deg - truth.beam_steering_offset_deg[fitted].mean()
    want_gains = truth.beam_gain_db - truth.beam_gain_db[fitted].mean()

    def rms(x):
        return float(np.sqrt(np.mean(x[fitted] ** 2)))

    assert rms(offsets - want_offsets) < 0.6 * rms(want_offsets)
    assert rms(gains - want_gains) < 0.6 * rms(want_gains)
    assert cal.codebook_residual_db < cal.codebook_model_residual_db
    site = calibrated_site(ds.site, cal)
    assert site.l2_steering_offsets_deg == cal.beam_steering_offsets_deg
    # the calibrated site's beams are the model's steered by the estimates
    moved = np.argmax(site.l2.patterns, axis=1) - np.argmax(ds.site.l2.patterns, axis=1)
    assert np.any(moved != 0)
    again = calibrated_site(site, cal)  # an increment on a calibrated site adds up
    np.testing.assert_allclose(again.l2_gain_offsets_db, 2 * np.array(cal.beam_gain_offsets_db))


def test_no_line_of_sight_is_one_clear_error(oracle_fit):
    ds, _ = oracle_fit
    rng = np.random.default_rng(0)
    blocked = dataclasses.replace(ds, powers=rng.uniform(1e-9, 2e-9, ds.powers.shape))
    with pytest.raises(CalibrationInputError, match="no line-of-sight sample"):
        calibrate_site(blocked, range(100))


def test_the_command_writes_the_site_and_the_estimates(calib_dataset, oracle_fit, tmp_path, capsys):
    _, cal = oracle_fit
    out = tmp_path / "site.json"
    assert main(["calibrate", str(calib_dataset), "--calibration", "100", "--out", str(out)]) == 0
    assert "heading offset" in capsys.readouterr().out
    site = load_site(out)
    assert site.l2_steering_offsets_deg == pytest.approx(cal.beam_steering_offsets_deg)
    record = json.loads((tmp_path / "site.calibration.json").read_text())
    assert record["estimates"]["heading_offset_deg"] == pytest.approx(cal.heading_offset_deg)
    assert site.bs_heading_deg == pytest.approx(
        record["nominal"]["bs_heading_deg"] + cal.heading_offset_deg
    )
    # its own output is replaced by a rerun; another file is not
    assert main(["calibrate", str(calib_dataset), "--out", str(out)]) == 0
    other = tmp_path / "mine.json"
    other.write_text("{}")
    assert main(["calibrate", str(calib_dataset), "--out", str(other)]) == 2
    assert "did not write" in capsys.readouterr().err and other.read_text() == "{}"


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("too-few", "at least 20 are needed"),
        ("another-bs", "a site file of another BS"),
        ("not-json", "ending in .json"),
    ],
)
def test_bad_input_gets_one_line(calib_dataset, tmp_path, capsys, case, message):
    argv = ["calibrate", str(calib_dataset), "--out", str(tmp_path / "s.json")]
    if case == "too-few":
        argv += ["--calibration", "5"]
    if case == "another-bs":
        site = load_site(calib_dataset / "site.json")
        moved = dataclasses.replace(site, bs_latitude_deg=site.bs_latitude_deg + 0.01)
        save_site(moved, tmp_path / "b.json")
        argv += ["--site", str(tmp_path / "b.json")]
    if case == "not-json":
        argv[-1] = str(tmp_path / "s.txt")
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "s.json").exists()


def test_samples_of_two_sites_are_refused(calib_dataset, tmp_path, capsys, monkeypatch):
    import meshtwin.data as data

    real = data.read_scenario

    def two_sites(path):
        ds = real(path)
        return dataclasses.replace(ds, scenario=tuple(["a"] * 50 + ["b"] * (len(ds.index) - 50)))

    monkeypatch.setattr(data, "read_scenario", two_sites)
    argv = ["calibrate", str(calib_dataset), "--out", str(tmp_path / "s.json")]
    assert main(argv) == 2
    assert "from 2 sites" in capsys.readouterr().err
