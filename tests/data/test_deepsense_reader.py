"""DeepSense 6G reader on hand-made fixtures laid out like real scenario 31 and challenge data."""

import csv
import io
import json

import numpy as np
import pytest
from PIL import Image

from meshtwin.data import (
    Dataset,
    Sample,
    Site,
    read_challenge_csv,
    read_dataset,
    read_scenario,
    save_site,
)
from meshtwin.metrics import MISSING_BEAM

#: The real 20-column header of scenario31_dev.csv.
HEADER_31 = (
    "index,unit1_rgb,unit1_pwr_60ghz,unit1_lidar,unit1_radar,unit1_loc,unit2_loc,unit1_beam,"
    "unit1_max_pwr,time_stamp,seq_index,unit2_spd_over_grnd_kmph,unit2_num_sats,unit2_altitude,"
    "unit2_geo_sep,unit2_mode_fix_type,unit2_pdop,unit2_hdop,unit2_vdop,"
    "unit2_interpolated_position"
).split(",")

CHALLENGE_HEADER = (
    [f"unit1_rgb_{k}" for k in range(1, 6)]
    + [f"unit1_lidar_{k}" for k in range(1, 6)]
    + [f"unit1_radar_{k}" for k in range(1, 6)]
    + ["unit2_loc_1", "unit2_loc_2", "unit1_loc", "unit1_beam", "unit1_pwr_60ghz", "index"]
)

BS_LATLON = (33.42031, -111.92911)


def _jpeg(path, colour):
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    Image.new("RGB", (8, 6), colour).save(buf, format="JPEG")
    path.write_bytes(buf.getvalue())


def _powers(best, nan_at=()):
    p = 0.1 + 0.001 * np.arange(64)
    p[best] = 0.7
    p[list(nan_at)] = np.nan
    return p


def _write_powers(path, p):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(("nan" if np.isnan(v) else f"{v:.6f}") + "\n" for v in p))


def _write_csv(path, header, rows):
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


#: (index, best beam 0-based, NaN positions, CSV label 1-based, seq_index, time stamp, UE fix)
ROWS_31 = [
    (173, 10, (), "11", 2, "11-46-18.585075", (33.42051, -111.92901)),
    (174, 30, (5, 20), "6", 2, "11-46-18.685075", (33.42052, -111.92902)),  # label at first NaN
    (180, 63, (), "64", 5, "11-47-02.100000", (33.42061, -111.92931)),
]


def make_scenario31(base):
    """A scenario folder laid out exactly like the real DeepSense scenario 31 download."""
    root = base / "scenario31"
    gps = root / "unit1" / "GPS_data" / "gps_location.txt"
    gps.parent.mkdir(parents=True)
    gps.write_text(f"{BS_LATLON[0]}\n{BS_LATLON[1]}\n")
    rows = []
    for i, best, nan_at, label, seq, ts, ue in ROWS_31:
        _jpeg(root / "unit1" / "camera_data" / f"image_{i}.jpg", (i % 256, 0, 0))
        p = _powers(best, nan_at)
        _write_powers(root / "unit1" / "mmWave_data" / f"mmWave_power_{i}.txt", p)
        ue_file = root / "unit2" / "GPS_data" / f"GPS_location_{i}.txt"
        ue_file.parent.mkdir(parents=True, exist_ok=True)
        sep = " " if i == 173 else "\n"  # one line or two lines
        ue_file.write_text(f"{ue[0]}{sep}{ue[1]}\n")
        rows.append(
            [
                i,
                f"./unit1/camera_data/image_{i}.jpg",
                f"./unit1/mmWave_data/mmWave_power_{i}.txt",
                f"./unit1/lidar_data/lidar_data_{i}.ply",
                f"./unit1/radar_data/radar_data_{i}.npy",
                "./unit1/GPS_data/gps_location.txt",
                f"./unit2/GPS_data/GPS_location_{i}.txt",
                label,
                f"{np.nanmax(p):.6f}",
                ts,
                seq,
                "12.5",
                "9",
                "nan",
                "-26.0",
                "3",
                "1.2",
                "0.8",
                "0.9",
                "0",
            ]
        )
    _write_csv(root / "scenario31_dev.csv", HEADER_31, rows)
    return root


@pytest.fixture
def s31(tmp_path):
    return make_scenario31(tmp_path)


# --- scenario folders ---------------------------------------------------------------------------


def test_scenario31_is_read(s31):
    ds = read_scenario(s31)
    assert isinstance(ds, Dataset) and len(ds) == 3
    assert ds.name == "scenario31" and ds.root == s31
    np.testing.assert_array_equal(ds.index, [173, 174, 180])
    np.testing.assert_array_equal(ds.seq_index, [2, 2, 5])
    assert ds.time_stamp == ("11-46-18.585075", "11-46-18.685075", "11-47-02.100000")
    assert ds.image_paths == tuple(
        (s31 / "unit1" / "camera_data" / f"image_{i}.jpg",) for i in (173, 174, 180)
    )
    assert all(p[0].is_absolute() and p[0].is_file() for p in ds.image_paths)
    assert ds.powers.shape == (3, 64) and ds.num_beams == 64
    np.testing.assert_allclose(ds.powers[0], np.round(_powers(10), 6))
    assert np.isnan(ds.powers[1, [5, 20]]).all() and np.isfinite(ds.powers[1]).sum() == 62
    assert ds.scenario == ("scenario31",) * 3
    assert ds.sidecar_paths == (None, None, None)
    assert ds.site is None


def test_labels_are_0_based_and_the_nan_bug_is_fixed(s31):
    ds = read_scenario(s31)
    # 173: CSV 11 -> 10; 174: CSV 6 points at the first NaN (beam 5) -> nanargmax 30; 180: 64 -> 63
    np.testing.assert_array_equal(ds.beam, [10, 30, 63])
    np.testing.assert_array_equal(ds.label_fixed, [False, True, False])
    assert ds.label_fixes == 1


def test_gps_fixes(s31):
    ds = read_scenario(s31)
    assert ds.ue_latlon_deg.shape == (3, 1, 2) and ds.num_fixes == 1
    np.testing.assert_array_equal(ds.ue_latlon_deg[:, 0], [r[6] for r in ROWS_31])
    np.testing.assert_array_equal(ds.bs_latlon_deg, [BS_LATLON] * 3)


def test_all_nan_row_gets_the_missing_label(s31):
    _write_powers(s31 / "unit1" / "mmWave_data" / "mmWave_power_180.txt", np.full(64, np.nan))
    ds = read_scenario(s31)
    assert ds.beam[2] == MISSING_BEAM
    assert ds.label_fixes == 2
    assert np.isnan(ds.powers[2]).all()


def test_sample_access_and_subset(s31):
    ds = read_scenario(s31)
    s = ds[1]
    assert isinstance(s, Sample)
    assert (s.index, s.seq_index, s.beam, s.scenario, s.label_fixed) == (
        174,
        2,
        30,
        "scenario31",
        True,
    )
    assert s.image_path == s31 / "unit1" / "camera_data" / "image_174.jpg"
    np.testing.assert_array_equal(s.ue_latlon_deg, [ROWS_31[1][6]])
    assert ds[-1].index == 180
    assert [x.index for x in ds] == [173, 174, 180]
    with pytest.raises(IndexError):
        ds[3]
    with pytest.raises(TypeError, match="subset"):
        ds[0:2]
    sub = ds.subset(ds.beam > 20)
    np.testing.assert_array_equal(sub.index, [174, 180])
    assert sub.label_fixes == 1 and sub.image_paths == ds.image_paths[1:]
    picked = ds.subset([2, 0])
    np.testing.assert_array_equal(picked.index, [180, 173])
    np.testing.assert_array_equal(picked.powers, ds.powers[[2, 0]])
    assert picked.time_stamp == (ds.time_stamp[2], ds.time_stamp[0])
    with pytest.raises(ValueError, match=r"mask of shape \(3,\)"):
        ds.subset(np.ones(2, dtype=bool))
    assert not ds.powers.flags.writeable


def test_site_is_given_as_object_or_path(s31, tmp_path):
    site = Site("scenario31", *BS_LATLON, bs_height_m=4.0, bs_heading_deg=200.0)
    assert read_scenario(s31, site=site).site is site
    path = save_site(site, tmp_path / "calib.json")
    assert read_scenario(s31, site=path).site == site
    save_site(site, s31 / "site.json")  # picked up automatically
    assert read_scenario(s31).site == site


def test_read_dataset_dispatches(s31):
    assert read_dataset(s31).name == "scenario31"
    with pytest.raises(ValueError, match=r"expected a scenario folder or a \.csv file"):
        read_dataset(s31 / "unit1" / "GPS_data" / "gps_location.txt")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_dataset(s31 / "nothing.csv")


# --- scenario errors ----------------------------------------------------------------------------


def test_no_csv_or_two_csvs(s31, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match=r"expected exactly one \*\.csv .* found 0: \[\]"):
        read_scenario(empty)
    (s31 / "scenario31.csv").write_text("index\n")
    with pytest.raises(ValueError, match=r"found 2: \['scenario31.csv', 'scenario31_dev.csv'\]"):
        read_scenario(s31)
    with pytest.raises(FileNotFoundError, match="scenario folder"):
        read_scenario(tmp_path / "missing")


def _rewrite_csv(s31, edit):
    path = s31 / "scenario31_dev.csv"
    with path.open(newline="") as f:
        table = list(csv.reader(f))
    edit(table)
    _write_csv(path, table[0], table[1:])


def test_missing_required_column_is_named(s31):
    def drop(table):
        col = table[0].index("unit2_loc")
        for row in table:
            del row[col]

    _rewrite_csv(s31, drop)
    with pytest.raises(
        ValueError, match=r"scenario31_dev\.csv: missing required column\(s\) \['unit2_loc'\]"
    ):
        read_scenario(s31)


def test_missing_power_file_names_row_and_path(s31):
    (s31 / "unit1" / "mmWave_data" / "mmWave_power_174.txt").unlink()
    with pytest.raises(FileNotFoundError, match=r"index 174: power file .*mmWave_power_174\.txt"):
        read_scenario(s31)


def test_malformed_power_file_names_path_and_count(s31):
    path = s31 / "unit1" / "mmWave_data" / "mmWave_power_180.txt"
    path.write_text("0.5\n" * 63)
    with pytest.raises(
        ValueError, match=r"mmWave_power_180\.txt: power file: expected 64 values .* got 63"
    ):
        read_scenario(s31)
    path.write_text("0.5\n" * 63 + "abc\n")
    with pytest.raises(
        ValueError, match=r"mmWave_power_180\.txt: power file: expected numbers, got 'abc'"
    ):
        read_scenario(s31)
    path.write_text("0.5\n" * 63 + "-1\n")
    with pytest.raises(
        ValueError, match=r"expected linear powers >= 0 or nan, got -1\.0 \(line 64\)"
    ):
        read_scenario(s31)


def test_bad_label_and_missing_gps_file(s31):
    _rewrite_csv(s31, lambda t: t[1].__setitem__(t[0].index("unit1_beam"), "0"))
    with pytest.raises(
        ValueError,
        match=r"index 173: column 'unit1_beam': expected a 1-based beam in \[1, 64\], got 0",
    ):
        read_scenario(s31)
    _rewrite_csv(s31, lambda t: t[1].__setitem__(t[0].index("unit1_beam"), "x"))
    with pytest.raises(ValueError, match=r"column 'unit1_beam': expected an integer, got 'x'"):
        read_scenario(s31)
    _rewrite_csv(s31, lambda t: t[1].__setitem__(t[0].index("unit1_beam"), "11"))
    (s31 / "unit2" / "GPS_data" / "GPS_location_180.txt").unlink()
    with pytest.raises(
        FileNotFoundError, match=r"index 180: UE GPS \(unit2_loc\) file .*GPS_location_180"
    ):
        read_scenario(s31)


# --- challenge CSVs -----------------------------------------------------------------------------


def make_challenge(base, with_labels=True):
    """Root with scenario31/ and scenario32/ data and a challenge CSV at its top."""
    rows = []
    for scen, t, best, nan_at, label in (
        ("scenario31", 200, 12, (), 13),
        ("scenario32", 500, 40, (3,), 4),  # label at the first NaN
    ):
        d = base / scen
        gps = d / "unit1" / "GPS_data" / "gps_location.txt"
        gps.parent.mkdir(parents=True, exist_ok=True)
        gps.write_text(f"{BS_LATLON[0] + (scen == 'scenario32')}\n{BS_LATLON[1]}\n")
        frames = [t - 8 + 2 * k for k in range(5)]
        for f in frames:
            _jpeg(d / "unit1" / "camera_data" / f"image_{f}.jpg", (0, f % 256, 0))
        for k, f in enumerate(frames[:2]):
            ue = d / "unit2" / "GPS_data" / f"GPS_location_{f}.txt"
            ue.parent.mkdir(parents=True, exist_ok=True)
            ue.write_text(f"{33.4 + 0.001 * k}\n{-111.9 - 0.001 * k}\n")
        _write_powers(d / "unit1" / "mmWave_data" / f"mmWave_power_{t}.txt", _powers(best, nan_at))
        row = (
            [f"./{scen}/unit1/camera_data/image_{f}.jpg" for f in frames]
            + [f"./{scen}/unit1/lidar_data/lidar_data_{f}.ply" for f in frames]
            + [f"./{scen}/unit1/radar_data/radar_data_{f}.npy" for f in frames]
            + [f"./{scen}/unit2/GPS_data/GPS_location_{f}.txt" for f in frames[:2]]
            + [f"./{scen}/unit1/GPS_data/gps_location.txt"]
        )
        if with_labels:
            row += [label, f"./{scen}/unit1/mmWave_data/mmWave_power_{t}.txt", t]
        rows.append(row)
    header = CHALLENGE_HEADER if with_labels else CHALLENGE_HEADER[:18]
    name = (
        "ml_challenge_dev_multi_modal.csv" if with_labels else "ml_challenge_test_multi_modal.csv"
    )
    path = base / name
    _write_csv(path, header, rows)
    return path


def test_challenge_dev_csv(tmp_path):
    path = make_challenge(tmp_path)
    ds = read_challenge_csv(path)
    assert ds.name == "ml_challenge_dev_multi_modal" and ds.root == tmp_path
    assert ds.scenario == ("scenario31", "scenario32")
    np.testing.assert_array_equal(ds.index, [200, 500])
    assert [len(p) for p in ds.image_paths] == [5, 5]
    assert (
        ds.image_paths[0][-1] == tmp_path / "scenario31" / "unit1" / "camera_data" / "image_200.jpg"
    )
    assert (
        ds.image_paths[1][0] == tmp_path / "scenario32" / "unit1" / "camera_data" / "image_492.jpg"
    )
    assert ds[0].image_path.name == "image_200.jpg"
    assert ds.ue_latlon_deg.shape == (2, 2, 2) and ds.num_fixes == 2
    np.testing.assert_allclose(ds.ue_latlon_deg[1], [[33.4, -111.9], [33.401, -111.901]])
    np.testing.assert_allclose(ds.bs_latlon_deg, [BS_LATLON, (BS_LATLON[0] + 1, BS_LATLON[1])])
    np.testing.assert_array_equal(ds.beam, [12, 40])  # 13 -> 12; 4 (first NaN) -> nanargmax 40
    assert ds.label_fixes == 1
    np.testing.assert_array_equal(ds.seq_index, [-1, -1])
    assert read_dataset(path).scenario == ds.scenario


def test_challenge_test_csv_without_labels(tmp_path):
    path = make_challenge(tmp_path, with_labels=False)
    elsewhere = tmp_path / "Multi_Modal_Test"
    elsewhere.mkdir()
    moved = path.rename(elsewhere / path.name)
    with pytest.raises(FileNotFoundError, match=r"row with index 0: image \(unit1_rgb_1\)"):
        read_challenge_csv(moved)  # paths are not relative to the CSV's own folder here
    ds = read_challenge_csv(moved, root=tmp_path)
    np.testing.assert_array_equal(ds.beam, [MISSING_BEAM, MISSING_BEAM])
    np.testing.assert_array_equal(ds.index, [0, 1])  # no index column: row numbers
    assert np.isnan(ds.powers).all() and ds.powers.shape == (2, 64)
    assert ds.label_fixes == 0
    assert ds.scenario == ("scenario31", "scenario32")


def test_challenge_missing_columns(tmp_path):
    path = tmp_path / "c.csv"
    _write_csv(path, ["unit1_rgb_1", "unit1_loc"], [["./a.jpg", "./b.txt"]])
    with pytest.raises(ValueError, match=r"c\.csv: missing required column\(s\) \['unit2_loc_1'\]"):
        read_challenge_csv(path)


def test_dataset_checks_shapes():
    with pytest.raises(ValueError, match=r"Dataset\.powers: expected shape \(1, num_beams\)"):
        Dataset(
            name="x",
            root=".",
            index=[1],
            seq_index=[0],
            time_stamp=("",),
            image_paths=(("a.jpg",),),
            powers=np.zeros(64),
            beam=[0],
            ue_latlon_deg=np.zeros((1, 1, 2)),
            bs_latlon_deg=np.zeros((1, 2)),
            sidecar_paths=(None,),
            scenario=("x",),
        )


def test_site_json_in_folder_must_be_valid(s31):
    (s31 / "site.json").write_text(json.dumps({"name": "x"}))
    with pytest.raises(ValueError, match=r"site\.json: missing required key 'bs\.latitude_deg'"):
        read_scenario(s31)
