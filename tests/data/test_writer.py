"""DeepSense writer: exact round trip through the reader, 1-based CSV labels, resumability."""

import csv
import io
import json
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from PIL import Image

from meshtwin.data import CSV_COLUMNS, DeepSenseWriter, Site, load_site, read_scenario

W, H = 24, 16
BS_LATLON = (33.4203112345, -111.9291198765)


@pytest.fixture
def site():
    return Site(
        "synth01",
        33.42031,
        -111.92911,
        bs_height_m=5.0,
        bs_heading_deg=75.0,
        image_width_px=W,
        image_height_px=H,
        camera_tilt_deg=4.0,
    )


def _image(k):
    """A smooth colour gradient (JPEG keeps it close), different per k."""
    v, u = np.mgrid[0:H, 0:W]
    rgb = np.stack([10 * u + 20 * k, 15 * v, 200 - 5 * u - 5 * v], axis=-1)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def _powers(k):
    rng = np.random.default_rng(100 + k)
    p = rng.random(64) * 1e-9  # realistic tiny linear powers, full float64 precision
    if k == 2:
        p[[3, 7]] = np.nan
    return p


SAMPLES = [
    # index, seq_index, time stamp, UE fix
    (173, 2, "11-46-18.585075", (33.4205112345678, -111.9290187654321)),
    (174, 2, "11-46-18.685075", (33.4205212345678, -111.9290287654321)),
    (180, 5, "11-47-02.100000", (33.4206112345678, -111.9293187654321)),
]


def _write_all(writer, which=range(3), sidecars=True):
    for k in which:
        i, seq, ts, ue = SAMPLES[k]
        gt = None
        if sidecars and k != 1:
            gt = {
                "depth.npz": {"range_m": np.full((H, W), 7.5, dtype=np.float32)},
                "objects.json": [{"class": "car", "position_m": np.array([1.0, 2.0, 0.0])}],
                "instances.png": b"\x89PNG fake",
            }
        image = _image(k)
        if k == 1:  # JPEG bytes are written unchanged
            buf = io.BytesIO()
            Image.fromarray(image).save(buf, format="JPEG", quality=80)
            image = buf.getvalue()
        elif k == 2:
            image = Image.fromarray(image)
        writer.write_sample(i, seq, ts, image, _powers(k), ue, gt)


def _files(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_round_trip(tmp_path, site):
    root = tmp_path / "synth01"
    w = DeepSenseWriter(root, "synth01", site, BS_LATLON)
    _write_all(w)
    assert w.finalize() == root / "synth01.csv"
    ds = read_scenario(root)
    np.testing.assert_array_equal(ds.index, [173, 174, 180])
    np.testing.assert_array_equal(ds.seq_index, [2, 2, 5])
    assert ds.time_stamp == tuple(s[2] for s in SAMPLES)
    expected = np.stack([_powers(k) for k in range(3)])
    np.testing.assert_array_equal(ds.powers, expected)  # bit-exact, NaN included
    np.testing.assert_array_equal(ds.beam, [int(np.nanargmax(p)) for p in expected])
    assert ds.label_fixes == 0
    np.testing.assert_allclose(ds.ue_latlon_deg[:, 0], [s[3] for s in SAMPLES], rtol=0, atol=1e-10)
    np.testing.assert_allclose(ds.bs_latlon_deg, [BS_LATLON] * 3, rtol=0, atol=1e-10)
    assert ds.image_paths == tuple(
        (root / "unit1" / "camera_data" / f"image_{i}.jpg",) for i in (173, 174, 180)
    )
    assert ds.site == site and load_site(root / "site.json") == site
    gt = root / "ground_truth"
    assert ds.sidecar_paths == (gt / "sample_173", None, gt / "sample_180")
    with np.load(gt / "sample_173" / "depth.npz") as z:
        np.testing.assert_array_equal(z["range_m"], np.full((H, W), 7.5, dtype=np.float32))
    objects = json.loads((gt / "sample_180" / "objects.json").read_text())
    assert objects == [{"class": "car", "position_m": [1.0, 2.0, 0.0]}]
    assert (gt / "sample_173" / "instances.png").read_bytes() == b"\x89PNG fake"
    with Image.open(ds.image_paths[0][0]) as im:
        assert im.format == "JPEG" and im.size == (W, H)
        # lossy, but close to what was written
        assert np.abs(np.asarray(im, dtype=float) - _image(0)).mean() < 4
    assert not any(".tmp" in f for f in _files(root))


def test_csv_text_is_deepsense_like(tmp_path, site):
    root = tmp_path / "s"
    w = DeepSenseWriter(root, "synth01", site, BS_LATLON)
    _write_all(w)
    w.finalize()
    text = (root / "synth01.csv").read_text()
    assert text.splitlines()[0] == ",".join(CSV_COLUMNS)
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [r["index"] for r in rows] == ["173", "174", "180"]
    for k, r in enumerate(rows):
        p = _powers(k)
        assert r["unit1_beam"] == str(int(np.nanargmax(p)) + 1)  # 1-based in the file
        assert float(r["unit1_max_pwr"]) == np.nanmax(p)
        i = r["index"]
        assert r["unit1_rgb"] == f"./unit1/camera_data/image_{i}.jpg"
        assert r["unit1_pwr_60ghz"] == f"./unit1/mmWave_data/mmWave_power_{i}.txt"
        assert r["unit1_loc"] == "./unit1/GPS_data/gps_location.txt"
        assert r["unit2_loc"] == f"./unit2/GPS_data/GPS_location_{i}.txt"
    assert (root / "unit1/GPS_data/gps_location.txt").read_text() == (
        "33.4203112345\n-111.9291198765\n"
    )
    lines = (root / "unit1/mmWave_data/mmWave_power_180.txt").read_text().splitlines()
    assert len(lines) == 64 and lines[3] == "nan"


def test_all_nan_powers_write_an_empty_label(tmp_path, site):
    w = DeepSenseWriter(tmp_path / "s", "s", site)
    w.write_sample(1, 0, "", _image(0), np.full(64, np.nan), (33.0, -111.0))
    w.finalize()
    row = next(csv.DictReader(io.StringIO((tmp_path / "s" / "s.csv").read_text())))
    assert row["unit1_beam"] == "" and row["unit1_max_pwr"] == ""
    ds = read_scenario(tmp_path / "s")
    assert ds.beam[0] == -1 and ds.label_fixes == 0
    np.testing.assert_array_equal(ds.bs_latlon_deg, [site.bs_latlon_deg])  # default BS fix


def test_resumability(tmp_path, site):
    root = tmp_path / "s"
    w = DeepSenseWriter(root, "synth01", site, BS_LATLON)
    _write_all(w, which=[0, 2])
    assert w.is_done(173) and w.is_done(180) and not w.is_done(174)
    w.finalize()
    ds = read_scenario(root)
    np.testing.assert_array_equal(ds.index, [173, 180])
    # a sample whose record is missing is not done, even if its data files exist
    (root / ".records" / "sample_180.json").unlink()
    assert not w.is_done(180) and w.done_indices() == [173]
    assert (root / "unit1/camera_data/image_180.jpg").is_file()
    # a new writer (a rerun) on the same folder resumes: it skips what is done
    w2 = DeepSenseWriter(root, "synth01", site, BS_LATLON)
    todo = [k for k in range(3) if not w2.is_done(SAMPLES[k][0])]
    assert todo == [1, 2]
    _write_all(w2, which=todo)
    w2.finalize()
    np.testing.assert_array_equal(read_scenario(root).index, [173, 174, 180])
    # rewriting is idempotent
    before = {f: (root / f).read_bytes() for f in _files(root)}
    _write_all(w2)
    w2.finalize()
    after = {f: (root / f).read_bytes() for f in _files(root)}
    assert after == before


def test_rewrite_removes_stale_sidecars(tmp_path, site):
    w = DeepSenseWriter(tmp_path / "s", "s", site)
    w.write_sample(1, 0, "", _image(0), _powers(0), (33.0, -111.0), {"a.json": 1, "b.json": 2})
    w.write_sample(1, 0, "", _image(0), _powers(0), (33.0, -111.0), {"a.json": 3})
    assert sorted(p.name for p in w.sidecar_dir(1).iterdir()) == ["a.json"]


def test_reopening_with_another_site_is_refused(tmp_path, site):
    DeepSenseWriter(tmp_path / "s", "s", site, BS_LATLON)
    other = Site("synth01", 33.42031, -111.92911, bs_height_m=6.0, bs_heading_deg=75.0)
    with pytest.raises(ValueError, match=r"site\.json: the folder was written with another site"):
        DeepSenseWriter(tmp_path / "s", "s", other, BS_LATLON)
    with pytest.raises(ValueError, match=r"gps_location\.txt: the folder was written with another"):
        DeepSenseWriter(tmp_path / "s", "s", site, (33.0, -111.0))


def test_failure_in_encoding_leaves_nothing(tmp_path, site):
    root = tmp_path / "s"
    w = DeepSenseWriter(root, "s", site)
    static = _files(root)
    with pytest.raises(
        ValueError, match=r"index=7\): sidecar 'objects\.json': not JSON-serialisable"
    ):
        w.write_sample(7, 0, "", _image(0), _powers(0), (33.0, -111.0), {"objects.json": object()})
    assert not w.is_done(7)
    assert _files(root) == static  # no temporary files, no record, no partial sample


def test_failure_while_writing_leaves_no_record_and_no_temporary(tmp_path, site):
    root = tmp_path / "s"
    w = DeepSenseWriter(root, "s", site)
    # a folder where the UE GPS file should go makes the rename fail midway through the sample
    (root / "unit2" / "GPS_data" / "GPS_location_7.txt").mkdir(parents=True)
    with pytest.raises(OSError):
        w.write_sample(7, 0, "", _image(0), _powers(0), (33.0, -111.0))
    assert not w.is_done(7)
    assert not any(".tmp" in f for f in _files(root))
    assert not (root / ".records").exists()


def test_input_checks(tmp_path, site):
    w = DeepSenseWriter(tmp_path / "s", "s", site)
    ue = (33.0, -111.0)
    with pytest.raises(ValueError, match=r"powers\): expected shape \(64,\)"):
        w.write_sample(1, 0, "", _image(0), np.ones(63), ue)
    with pytest.raises(
        ValueError, match=r"expected linear powers >= 0 or NaN, got -1\.0 at beam 0"
    ):
        w.write_sample(1, 0, "", _image(0), -np.ones(64), ue)
    with pytest.raises(ValueError, match=r"expected a 24 x 16 px image .* got 16 x 24"):
        w.write_sample(1, 0, "", np.zeros((24, 16, 3), np.uint8), np.ones(64), ue)
    with pytest.raises(ValueError, match=r"image\): expected JPEG bytes, got PNG data"):
        buf = io.BytesIO()
        Image.fromarray(_image(0)).save(buf, format="PNG")
        w.write_sample(1, 0, "", buf.getvalue(), np.ones(64), ue)
    with pytest.raises(ValueError, match=r"ue_latlon_deg\): expected 2 finite numbers"):
        w.write_sample(1, 0, "", _image(0), np.ones(64), (np.nan, 1.0))
    with pytest.raises(ValueError, match=r"sidecar name: expected a plain file name"):
        w.write_sample(1, 0, "", _image(0), np.ones(64), ue, {"../x.json": 1})
    with pytest.raises(ValueError, match=r"sidecar 'x\.bin': expected bytes"):
        w.write_sample(1, 0, "", _image(0), np.ones(64), ue, {"x.bin": "text"})
    with pytest.raises(ValueError, match=r"DeepSenseWriter\(name\)"):
        DeepSenseWriter(tmp_path / "t", "a/b", site)
    assert w.done_indices() == []


def test_empty_scenario_round_trips(tmp_path, site):
    w = DeepSenseWriter(tmp_path / "s", "s", site)
    w.finalize()
    ds = read_scenario(tmp_path / "s")
    assert len(ds) == 0 and ds.powers.shape == (0, 64) and ds.ue_latlon_deg.shape == (0, 1, 2)


def test_worker_processes_write_different_samples_at_once(tmp_path, site):
    root = tmp_path / "s"
    w = DeepSenseWriter(root, "s", site)
    ctx = multiprocessing.get_context("spawn")
    indices = list(range(1, 9))
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        jobs = [
            pool.submit(
                w.write_sample,
                i,
                i // 4,
                f"t{i}",
                _image(i % 3),
                _powers(i % 3),
                (33.0 + 1e-4 * i, -111.0),
                {"meta.json": {"i": i}},
            )
            for i in indices
        ]
        for job in jobs:
            job.result()
    w.finalize()
    ds = read_scenario(root)
    np.testing.assert_array_equal(ds.index, indices)
    np.testing.assert_array_equal(ds.powers, np.stack([_powers(i % 3) for i in indices]))
    assert ds.sidecar_paths == tuple(root / "ground_truth" / f"sample_{i}" for i in indices)


def test_stale_temporaries_of_a_killed_writer_are_removed(tmp_path, site):
    w = DeepSenseWriter(tmp_path / "s", "s", site)
    w.write_sample(1, 0, "", _image(0), _powers(0), (33.0, -111.0))
    stale = tmp_path / "s" / "unit1" / "camera_data" / ".image_2.jpg.k3j9x.tmp"
    stale.write_bytes(b"half a JPEG")
    kept = sorted(p for p in (tmp_path / "s").rglob("*") if p.is_file() and p != stale)
    assert w.remove_stale_temporaries() == 1
    assert not stale.exists()
    assert sorted(p for p in (tmp_path / "s").rglob("*") if p.is_file()) == kept
