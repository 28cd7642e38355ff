"""Site file: exact round trip, defaults, strict schema errors, measured patterns, derived poses."""

import json

import numpy as np
import pytest

from meshtwin.beams import angle_grid_deg, l1_codebook, l2_codebook
from meshtwin.beams.codebook import array_patterns
from meshtwin.beams.hardware import deepsense_l2_codebook
from meshtwin.constants import CARRIER_FREQUENCY_HZ
from meshtwin.data import SITE_FORMAT, Site, load_site, save_site, site_from_dict

MINIMAL = {
    "name": "scenario31",
    "bs": {
        "latitude_deg": 33.42031,
        "longitude_deg": -111.92911,
        "height_m": 4.5,
        "heading_deg": 90,
    },
}


def _site(**kw):
    base = dict(
        name="s",
        bs_latitude_deg=33.42031,
        bs_longitude_deg=-111.92911,
        bs_height_m=4.5,
        bs_heading_deg=123.456789012345,
        image_width_px=640,
        image_height_px=480,
        hfov_deg=93.1,
        camera_tilt_deg=7.25,
        camera_roll_deg=-0.3,
        camera_offset_bs_m=(0.1, -0.2, 0.35),
        num_antennas=8,
        spacing_wavelengths=0.45,
        element_pattern="iso",
        carrier_frequency_hz=28e9,
        l2_num_beams=32,
        l2_model="3gpp",
        l2_span_deg=(-40.5, 45.0),
        l2_spacing="sine",
        l1_num_beams=4,
        l1_subarray_elements=2,
        ue_antenna_height_m=1.25,
        ue_gps_sigma_m=1.2,
    )
    base.update(kw)
    return Site(**base)


def _write(tmp_path, d, name="site.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def test_round_trip_is_exact(tmp_path):
    site = _site()
    path = save_site(site, tmp_path / "sub" / "site.json")
    back = load_site(path)
    assert back == site
    assert back.to_dict() == site.to_dict()
    np.testing.assert_array_equal(back.l2.patterns, site.l2.patterns)
    np.testing.assert_array_equal(back.camera.pose.position_m, site.camera.pose.position_m)
    assert json.loads(path.read_text())["format"] == SITE_FORMAT
    assert [p.name for p in path.parent.iterdir()] == ["site.json"]  # no temporary left


def test_defaults_follow_the_constants(tmp_path):
    site = load_site(_write(tmp_path, MINIMAL))
    assert (site.image_width_px, site.image_height_px, site.hfov_deg) == (960, 540, 110.0)
    assert site.camera.intrinsics.hfov_deg == pytest.approx(110.0)
    assert (site.camera_tilt_deg, site.camera_roll_deg, site.camera_offset_bs_m) == (
        0.0,
        0.0,
        (0.0, 0.0, 0.0),
    )
    assert (site.num_antennas, site.spacing_wavelengths, site.element_pattern) == (
        16,
        0.5,
        "tr38901",
    )
    assert site.carrier_frequency_hz == CARRIER_FREQUENCY_HZ
    assert site.ue_antenna_height_m == 1.6
    assert site.ue_gps_sigma_m == 0.5
    assert site.patterns_path is None
    assert site.l2_model == "deepsense" and site.l2_span_deg == (-49.0, 35.0)
    np.testing.assert_array_equal(site.l2.patterns, deepsense_l2_codebook().patterns)
    np.testing.assert_array_equal(site.l1.patterns, l1_codebook(span_deg=(-49.0, 35.0)).patterns)
    assert site.l2.num_beams == 64 and site.l1.num_beams == 6
    assert site.bs_heading_deg == 90.0 and isinstance(site.bs_heading_deg, float)


def test_a_format_1_file_keeps_its_3gpp_codebook(tmp_path):
    v1 = dict(MINIMAL, format="meshtwin-site/1")
    site = load_site(_write(tmp_path, v1))
    assert site.l2_model == "3gpp" and site.l2_span_deg == (-50.0, 50.0)
    np.testing.assert_array_equal(site.l2.patterns, l2_codebook().patterns)
    # written back in format 2 with the model spelled out, it stays the same site
    again = load_site(save_site(site, tmp_path / "v2.json"))
    assert again == site and json.loads((tmp_path / "v2.json").read_text())["format"] == SITE_FORMAT


def test_the_codebook_model_is_chosen_by_name(tmp_path):
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"l2": {"model": "3gpp"}}
    site = load_site(_write(tmp_path, d))
    np.testing.assert_array_equal(site.l2.patterns, l2_codebook().patterns)
    d["codebook"] = {"l2": {"model": "deepsense", "span_deg": [-40.0, 30.0]}}
    site = load_site(_write(tmp_path, d))
    ref = deepsense_l2_codebook(span_deg=(-40.0, 30.0))
    np.testing.assert_array_equal(site.l2.weights, ref.weights)


def test_codebooks_are_built_from_the_parameters():
    site = _site()
    ref = l2_codebook(32, (-40.5, 45.0), 8, 0.45, "sine", "iso")
    np.testing.assert_array_equal(site.l2.steering_deg, ref.steering_deg)
    np.testing.assert_array_equal(site.l2.patterns, ref.patterns)
    ref1 = l1_codebook(4, (-40.5, 45.0), 8, 2, 0.45, "iso")
    np.testing.assert_array_equal(site.l1.patterns, ref1.patterns)


def test_bs_and_camera_poses():
    site = _site(bs_heading_deg=90.0, camera_offset_bs_m=(0.5, 0.25, -0.3))
    np.testing.assert_array_equal(site.bs.position_m, [0.0, 0.0, 4.5])
    assert site.bs.heading_deg == 90.0
    # heading 90 = east: boresight +x(east), left = +y(north)
    np.testing.assert_allclose(site.camera.pose.position_m, [0.5, 0.25, 4.2], atol=1e-12)
    assert site.camera.pose.heading_deg == 90.0
    assert site.camera.pose.tilt_deg == 7.25 and site.camera.pose.roll_deg == -0.3
    assert (site.camera.intrinsics.width_px, site.camera.intrinsics.height_px) == (640, 480)
    assert site.camera.intrinsics.hfov_deg == pytest.approx(93.1)
    north = _site(bs_heading_deg=0.0, camera_offset_bs_m=(1.0, 0.0, 0.0))
    np.testing.assert_allclose(north.camera.pose.position_m, [0.0, 1.0, 4.5], atol=1e-12)


def test_unknown_key_is_named_with_its_path(tmp_path):
    d = json.loads(json.dumps(MINIMAL))
    d["camera"] = {"fov": 100}
    with pytest.raises(ValueError, match=r"site\.json: unknown key 'camera\.fov'; expected one of"):
        load_site(_write(tmp_path, d))
    d = dict(MINIMAL, extra=1)
    with pytest.raises(ValueError, match=r"unknown key 'extra'"):
        site_from_dict(d)
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"l2": {"num_beams": 64, "width_deg": 3}}
    with pytest.raises(ValueError, match=r"unknown key 'codebook\.l2\.width_deg'"):
        site_from_dict(d)


@pytest.mark.parametrize(
    ("section", "key", "value", "match"),
    [
        ("camera", "width_px", "960", r"'camera\.width_px': expected an integer, got str '960'"),
        ("camera", "width_px", 960.0, r"'camera\.width_px': expected an integer"),
        ("camera", "hfov_deg", 180, r"'camera\.hfov_deg': expected a field of view in \(0, 180\)"),
        ("camera", "offset_m", [1, 2], r"'camera\.offset_m': expected a list of 3 numbers"),
        ("array", "element_pattern", "dipole", r"'array\.element_pattern': expected one of"),
        ("ue", "antenna_height_m", True, r"'ue\.antenna_height_m': expected a number, got bool"),
        ("ue", "gps_sigma_m", -0.5, r"'ue\.gps_sigma_m': expected a finite standard deviation"),
        ("bs", "latitude_deg", 95.0, r"'bs\.latitude_deg': expected a latitude in \[-90, 90\]"),
        ("camera", "lens_distortion", 0.8, r"'camera\.lens_distortion': expected a division"),
        ("camera", "lens_distortion", "k", r"'camera\.lens_distortion': expected a number"),
    ],
)
def test_wrong_types_and_values_are_named(section, key, value, match):
    d = json.loads(json.dumps(MINIMAL))
    d.setdefault(section, {})[key] = value
    with pytest.raises(ValueError, match=match):
        site_from_dict(d, source="site.json")


def test_structure_errors():
    with pytest.raises(ValueError, match=r"missing required key 'bs\.height_m'"):
        site_from_dict(
            {"name": "x", "bs": {"latitude_deg": 1, "longitude_deg": 2, "heading_deg": 0}}
        )
    with pytest.raises(ValueError, match=r"missing required key 'name'"):
        site_from_dict({"bs": MINIMAL["bs"]})
    with pytest.raises(ValueError, match=r"key 'camera': expected an object"):
        site_from_dict(dict(MINIMAL, camera=[1]))
    with pytest.raises(ValueError, match=r"key 'format': expected 'meshtwin-site/2'.*got 'v2'"):
        site_from_dict(dict(MINIMAL, format="v2"))
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"l2": {"model": "dft"}}
    with pytest.raises(ValueError, match=r"'codebook\.l2\.model': expected one of"):
        site_from_dict(d)
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"l2": {"span_deg": [10, -10]}}
    with pytest.raises(ValueError, match=r"'codebook\.l2\.span_deg': expected \[min, max\]"):
        site_from_dict(d)
    d = dict(MINIMAL, array={"num_antennas": 2})
    with pytest.raises(
        ValueError,
        match=r"'codebook\.l1\.subarray_elements': expected at most array\.num_antennas=2, got 4",
    ):
        site_from_dict(d)


def test_bad_json_and_missing_file(tmp_path):
    bad = tmp_path / "site.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=r"site\.json: not valid JSON"):
        load_site(bad)
    with pytest.raises(FileNotFoundError, match=r"nope\.json"):
        load_site(tmp_path / "nope.json")


def _measured_npz(path, num_beams):
    """Hand-made 'measured' patterns: Gaussian lobes on a 0.5 deg grid, no weights."""
    az = np.arange(-90.0, 90.0, 0.5)
    peaks = np.linspace(-45.0, 45.0, num_beams)
    pat = np.exp(-0.5 * ((az[None, :] - peaks[:, None]) / 4.0) ** 2)
    np.savez(path, azimuth_deg=az, patterns=pat)
    return peaks


def test_measured_patterns_file(tmp_path):
    (tmp_path / "cb").mkdir()
    peaks = _measured_npz(tmp_path / "cb" / "patterns.npz", 64)
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"patterns_file": "cb/patterns.npz"}
    site = load_site(_write(tmp_path, d))
    assert site.patterns_path == tmp_path / "cb" / "patterns.npz"
    assert site.l2.patterns.shape == (64, 180)
    # weights fitted to the measured patterns, so that coherent beam powers use the same beams
    fitted = array_patterns(site.l2.weights)
    err = np.linalg.norm(fitted - site.l2.patterns, axis=1) / np.linalg.norm(
        site.l2.patterns, axis=1
    )
    assert err.max() < 0.05
    np.testing.assert_allclose(site.l2.steering_deg, peaks, atol=0.5)
    grid = angle_grid_deg()
    np.testing.assert_allclose(
        site.l2.patterns[10], np.exp(-0.5 * ((grid - peaks[10]) / 4.0) ** 2), atol=1e-12
    )
    l1 = l1_codebook(span_deg=site.l2_span_deg)
    np.testing.assert_array_equal(site.l1.patterns, l1.patterns)  # L1 stays synthetic
    # the relative reference survives a save elsewhere
    out = save_site(site, tmp_path / "elsewhere" / "site.json")
    assert json.loads(out.read_text())["codebook"]["patterns_file"] == "../cb/patterns.npz"
    assert load_site(out) == site


def test_measured_patterns_with_the_wrong_beam_count(tmp_path):
    _measured_npz(tmp_path / "p32.npz", 32)
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"patterns_file": "p32.npz"}
    with pytest.raises(ValueError, match=r"p32\.npz: expected 64 beam patterns .* got 32"):
        load_site(_write(tmp_path, d))
    d["codebook"] = {"patterns_file": "missing.npz"}
    with pytest.raises(FileNotFoundError, match=r"codebook\.patterns_file.*missing\.npz"):
        load_site(_write(tmp_path, d))


def test_direct_construction_is_checked():
    with pytest.raises(ValueError, match=r"Site\.hfov_deg: expected a field of view"):
        _site(hfov_deg=0.0)
    with pytest.raises(ValueError, match=r"Site\.l2_spacing: expected one of"):
        _site(l2_spacing="log")
    with pytest.raises(ValueError, match="save_site"):
        save_site({"name": "x"}, "x.json")


def test_a_calibrated_codebook_and_lens_round_trip(tmp_path):
    """The keys a calibrated site adds: the lens coefficient and the L2 beams' steering offsets
    and gains, whose beams are the model's steered (the pattern's peak moves by the offset)."""
    n = 32
    offsets = tuple(np.linspace(-2.0, 2.0, n))
    site = _site(
        camera_lens_distortion=-0.05,
        l2_steering_offsets_deg=offsets,
        l2_gain_offsets_db=(-1.0,) * n,
    )
    back = load_site(save_site(site, tmp_path / "site.json"))
    assert back == site and back.camera_lens_distortion == -0.05
    np.testing.assert_array_equal(back.l2.patterns, site.l2.patterns)
    model = _site()
    np.testing.assert_allclose(
        site.l2.patterns.max(axis=1), model.l2.patterns.max(axis=1) * 10**-0.1, rtol=0.05
    )
    assert np.argmax(site.l2.patterns[0]) < np.argmax(model.l2.patterns[0])  # steered by -2 deg


@pytest.mark.parametrize(
    ("offsets", "gains", "match"),
    [
        ([0.0] * 3, [0.0] * 3, r"'codebook\.l2\.steering_offsets_deg': expected none or one value"),
        ([0.0] * 64, [], r"give both or neither"),
        ([12.0] * 64, [0.0] * 64, r"expected a list of steering offsets in \[-10, 10\] deg"),
        ("abc", [0.0] * 64, r"expected a list of numbers, got str"),
    ],
)
def test_bad_beam_offsets_are_named(offsets, gains, match):
    d = json.loads(json.dumps(MINIMAL))
    d["codebook"] = {"l2": {"steering_offsets_deg": offsets, "gain_offsets_db": gains}}
    with pytest.raises(ValueError, match=match):
        site_from_dict(d, source="site.json")
