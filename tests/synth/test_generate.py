"""Ground truth: ray tracing, the measurement model, renders, writing and resuming."""

import json

import numpy as np
import pytest

from meshtwin._paths import canonical_path_order
from meshtwin.beams import l2_codebook, steering_vector
from meshtwin.camera import BSPose
from meshtwin.constants import GPS_RECEIVER_SIGMA_M
from meshtwin.data import read_scenario
from meshtwin.gps import latlon_to_enu
from meshtwin.parallel import ClusterConfig
from meshtwin.synth import generate as gen
from meshtwin.synth.scenario import load_scenario, scenario_from_dict

from .conftest import EMPTY, TINY


def test_written_dataset_reads_back(tiny_dataset, tiny_file):
    s = load_scenario(tiny_file)
    ds = read_scenario(tiny_dataset)
    assert len(ds) == 3
    assert ds.site.name == "tiny" and ds.site.camera.intrinsics.width_px == 240
    # the receiver's specification (its class's datasheet figure), not the noise it draws
    assert ds.site.ue_gps_sigma_m == GPS_RECEIVER_SIGMA_M[s.ue.gps_receiver] == 0.5
    assert s.ue.gps_noise_m == 0.1
    np.testing.assert_array_equal(ds.index, [1, 2, 3])
    assert np.all(np.isfinite(ds.powers)) and ds.powers.shape == (3, 64)
    # the label is the argmax of the written powers (0-based inside, 1-based in the CSV)
    np.testing.assert_array_equal(ds.beam, np.argmax(ds.powers, axis=1))
    rows = (tiny_dataset / "tiny.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[5]) for r in rows] == list(np.argmax(ds.powers, axis=1) + 1)
    for i in range(3):
        meta = json.loads((ds.sidecar_paths[i] / "sample.json").read_text())
        true = np.array(meta["ue_position_m"])
        fix = latlon_to_enu(*ds.ue_latlon_deg[i, 0], s.bs.latitude_deg, s.bs.longitude_deg)
        # DGPS-like noise of 0.1 m per axis: within 5 sigma
        assert np.linalg.norm(fix[:2] - true[:2]) < 5 * 0.1 * np.sqrt(2)
        assert ds.image_paths[i][0].is_file()
        images = np.load(ds.sidecar_paths[i] / "images.npz")
        assert images["range_m"].shape == (135, 240)
        ue = [o for o in meta["objects"] if o["is_ue"]]
        assert len(ue) == 1 and ue[0]["class"] == "car"


def test_known_pixel_back_projects_onto_the_true_surface(tiny_dataset):
    ds = read_scenario(tiny_dataset)
    meta = json.loads((ds.sidecar_paths[0] / "sample.json").read_text())
    images = np.load(ds.sidecar_paths[0] / "images.npz")
    cam = ds.site.camera
    pts = cam.depth_to_world(images["range_m"], kind="range")
    world = {o["instance_id"]: o for o in meta["objects"]}
    from meshtwin.synth.world import build_static_world

    static = {o.name: o for o in build_static_world(scenario_from_dict(TINY)).objects}
    checked = 0
    for cls in ("building", "ground", "tree", "pole"):
        ids = np.unique(images["instance_id"][images["class_id"] == _cid(cls)])
        for inst in ids[:2]:
            rows, cols = np.nonzero(images["instance_id"] == inst)
            k = len(rows) // 2
            p = pts[rows[k], cols[k]]
            parts = [static[part["name"]] for part in world[int(inst)]["parts"]]
            d = min(_distance_to_faces(p, o.vertices_m, o.faces) for o in parts)
            assert d < 0.01, (cls, inst, d)
            checked += 1
    assert checked >= 4


def _cid(name):
    from meshtwin.classes import CLASS_IDS

    return CLASS_IDS[name]


def _distance_to_faces(p, vertices, faces, tol=1e-6):
    """Distance from p (3,) to the plane of every triangle whose interior its projection hits."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    dist = np.sum((p - a) * n, axis=1)
    q = p - dist[:, None] * n
    inside = np.ones(len(faces), dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.sum(np.cross(v - u, q - u) * n, axis=1) >= -tol
    return float(np.min(np.abs(dist[inside]))) if inside.any() else np.inf


def test_sample_is_a_pure_function_of_its_index(tiny_file):
    s = load_scenario(tiny_file)
    first = gen.simulate_sample(s, 2)
    warm = [gen.simulate_sample(s, i) for i in (0, 1, 2)]
    gen._CONTEXTS.clear()
    fresh = gen.simulate_sample(s, 2)
    # bit for bit, whether the process simulated other samples before (moved objects), the
    # same sample before (a warm scene) or nothing (a scene built afresh)
    for other in (warm[2], fresh):
        np.testing.assert_array_equal(other.powers_mw, first.powers_mw)
        np.testing.assert_array_equal(other.noiseless_powers_mw, first.noiseless_powers_mw)
        np.testing.assert_array_equal(other.paths.coefficients, first.paths.coefficients)
        np.testing.assert_array_equal(other.render.rgb, first.render.rgb)
        np.testing.assert_array_equal(other.render.range_m, first.render.range_m)
    assert not np.array_equal(warm[0].powers_mw, first.powers_mw)


def test_path_order_is_canonical():
    rng = np.random.default_rng(3)
    n = 50
    tau = rng.choice([1e-7, 2e-7, 3e-7], n)  # ties in delay, broken by the later keys
    phi = rng.choice([0.0, 10.0], n)
    theta = rng.uniform(80, 100, n)
    inter = rng.integers(0, 3, (n, 2))
    objs = rng.integers(0, 5, (n, 2))
    coef = rng.normal(size=n) + 1j * rng.normal(size=n)
    ref = canonical_path_order(tau, phi, theta, inter, objs, coef)
    perm = rng.permutation(n)
    again = canonical_path_order(
        tau[perm], phi[perm], theta[perm], inter[perm], objs[perm], coef[perm]
    )
    np.testing.assert_array_equal(perm[again], ref)  # same paths in the same order
    assert np.all(np.diff(tau[ref]) >= 0)


def test_best_beam_points_at_the_ue_in_an_empty_world(tmp_path):
    # UE azimuths inside the codebook's span: the best beam is the one steered nearest the UE
    ue = {**EMPTY["ue"], "azimuth_range_deg": [-40.0, 30.0]}
    s = scenario_from_dict({**EMPTY, "ue": ue})
    cb = gen.site_for(s).l2
    assert gen.site_for(s).l2_model == "deepsense"
    bs = BSPose([0.0, 0.0, s.bs.height_m], s.bs.heading_deg)
    seen = []
    for i in range(s.num_samples):
        r = gen.simulate_sample(s, i)
        az = float(bs.azimuth_deg(r.ue_position_m[None])[0])
        seen.append(az)
        assert not r.los_blocked
        nearest = 1 + int(np.argmin(np.abs(cb.steering_deg[1:-1] - az)))  # a regular beam
        assert abs(int(np.argmax(r.powers_mw)) - nearest) <= 1, (az, i)
        los = r.paths.is_los
        assert r.paths.azimuth_deg[los][0] == pytest.approx(az, abs=0.01)
    assert -40.0 - 1e-9 <= min(seen) and max(seen) <= 30.0 + 1e-9


def test_the_3gpp_codebook_stays_available_by_name():
    s = scenario_from_dict({**EMPTY, "radio": {**EMPTY["radio"], "codebook": "3gpp"}})
    site = gen.site_for(s)
    assert site.l2_model == "3gpp"
    np.testing.assert_array_equal(site.l2.patterns, l2_codebook().patterns)


def test_measurement_model():
    cb = l2_codebook()
    h = 1e-4 * steering_vector(12.0)
    rng = np.random.default_rng(0)
    clean_only, clean = gen.measure_beam_powers(h, cb.weights, 20.0, 0.0, np.zeros(16), 4, rng)
    np.testing.assert_allclose(clean_only, clean)
    np.testing.assert_allclose(clean, 100.0 * np.abs(cb.weights.conj() @ h) ** 2)
    noise_only, _ = gen.measure_beam_powers(0 * h, cb.weights, 20.0, 1e-9, np.zeros(16), 500, rng)
    np.testing.assert_allclose(noise_only.mean(), 1e-9, rtol=0.05)
    # thermal noise floor: kTBF for 100 MHz and 7 dB is -87 dBm
    assert 10 * np.log10(gen.KT_MW_PER_HZ * 100e6 * 10**0.7) == pytest.approx(-87.0, abs=0.05)


def test_wideband_channel_two_ray_analytic():
    # two equal rays in anti-phase at the carrier, 20 ns apart: a deep narrowband notch that the
    # band average fills in: mean_m |1 - exp(-j 2 pi f_m tau)|^2 = 2 - 2 mean_m cos(2 pi f_m tau)
    a = steering_vector(10.0)
    coeff = np.stack([a, -a], axis=1)  # (16, 2)
    tau = np.array([50e-9, 70e-9])
    narrow = gen.wideband_channel(coeff, tau, 100e6, 1)
    np.testing.assert_allclose(narrow[0], coeff.sum(axis=1), atol=1e-15)
    h = gen.wideband_channel(coeff, tau, 100e6, 32)
    f = (np.arange(32) - 15.5) * 100e6 / 32
    expected = 2.0 - 2.0 * np.mean(np.cos(2 * np.pi * f * 20e-9))
    gain = np.mean(np.abs(h[:, 0]) ** 2)
    assert gain == pytest.approx(expected, rel=1e-12)
    assert gain > 1.5  # nearly the two rays' power sum, not the notch
    w = l2_codebook().weights
    _, clean = gen.measure_beam_powers(h, w, 0.0, 0.0, np.zeros(16), 2, np.random.default_rng(0))
    np.testing.assert_allclose(clean, np.mean(np.abs(h @ w.conj().T) ** 2, axis=0), rtol=1e-12)
    noise_only, _ = gen.measure_beam_powers(
        0 * h, w, 0.0, 1e-9, np.zeros(16), 50, np.random.default_rng(1)
    )
    np.testing.assert_allclose(noise_only.mean(), 1e-9, rtol=0.05)  # same floor as narrowband


def test_generation_resumes_and_never_leaves_partial_samples(tmp_path, tiny_file, monkeypatch):
    s = load_scenario(tiny_file)
    root = tmp_path / "out"
    real = gen.write_one
    calls = []

    def flaky(scenario, index, writer):
        calls.append(index)
        if index == 1:
            raise KeyboardInterrupt
        return real(scenario, index, writer)

    monkeypatch.setattr(gen, "write_one", flaky)
    with pytest.raises(KeyboardInterrupt):
        gen.generate_scenario(s, root, cluster=ClusterConfig(workers=1))
    assert len(read_scenario(root)) == 1  # sample 0 is finished and listed
    assert not list(root.rglob("*.tmp"))
    monkeypatch.setattr(gen, "write_one", real)
    summary = gen.generate_scenario(s, root, cluster=ClusterConfig(workers=1))
    assert (summary["written"], summary["skipped"]) == (2, 1)
    ds = read_scenario(root)
    assert len(ds) == 3 and list(ds.seq_index) == [1, 1, 1]


def test_cli_rejects_a_bad_scenario(tmp_path, capsys):
    from meshtwin.cli import main

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "x", "bs": {}, "world": {"kind": "procedural"}}))
    assert main(["synth", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "bs.latitude_deg: required key is missing" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
