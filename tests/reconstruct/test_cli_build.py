"""``meshtwin build``: a dataset sample end to end, the noisy ladder, and bad input."""

import json
import warnings

import numpy as np
import pytest
from PIL import Image

from meshtwin.cli import main
from meshtwin.perception.noisy import noisy_perception
from meshtwin.perception.oracle import oracle_perception
from meshtwin.reconstruct.build import build_twin
from meshtwin.twin import TwinWarning


def test_build_a_sample(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "twin"
    assert main(["build", str(tiny_dataset), "--index", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "objects (" in text and "triangles" in text and "time per stage" in text
    d = json.loads((out / "twin.json").read_text())
    assert d["info"]["source"]["index"] == 2 and d["info"]["perception"] == "oracle"
    # missed static objects recalled from the 2 latest earlier samples (the oracle misses none)
    assert d["info"]["source"]["recall"] == {"frames": 2, "recalled": []}
    assert "recall" in text
    # the UE at a fit through the pass's fixes up to this sample (index 2: the first two rows)
    track = d["info"]["source"]["gps_track"]
    assert track["fixes"] == 2 and track["times"] == "time_stamp"
    assert track["shift_m"] == 0.0  # two fixes are too few for a fit: the sample's own fix
    for f in ("twin.glb", "points.npz", "sionna/scene.xml", "meshes/ground.ply"):
        assert (out / f).is_file()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--index", "99"], "no sample with index 99"),
        ([], "needs --index"),
        (["--perception", "noisy", "--noise", "extreme", "--index", "1"], "extreme"),
        (["--index", "1", "--recall-frames", "-1"], "--recall-frames must be >= 0"),
        (["--index", "1", "--recall-frames", "2", "--site-twin", "s"], "a site twin's static"),
        (["--index", "1", "--gps-track", "0"], "--gps-track must be >= 1"),
        # options that do not apply are refused, not ignored
        (["--index", "1", "--ue-gps", "40.0,-100.0"], "--ue-gps is the fix of an --image"),
        (["--index", "1", "--noise", "harsh"], "--noise applies to --perception noisy"),
        (["--index", "1", "--seed", "3"], "--perception oracle has no noise to seed"),
        (["--index", "1", "--depth-model", "m.onnx"], "--depth-model is a model of"),
        (["--index", "1", "--perception", "noisy", "--detector", "d.onnx"], "--detector is a"),
    ],
)
def test_bad_dataset_arguments(tiny_dataset, tmp_path, capsys, argv, message):
    assert main(["build", str(tiny_dataset), *argv, "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bad_photo_arguments(tiny_dataset, tmp_path, capsys):
    site = str(tiny_dataset / "site.json")
    wrong = tmp_path / "small.png"
    Image.fromarray(np.zeros((10, 20, 3), np.uint8)).save(wrong)
    junk = tmp_path / "junk.jpg"
    junk.write_bytes(b"not an image")
    photo = ["--image", str(wrong), "--ue-gps", "33.4,-111.9", "--site", site]
    cases = [
        (photo, "is 20x10 px"),
        (["--image", str(junk), "--ue-gps", "33.4,-111.9", "--site", site], "cannot be read"),
        (["--image", str(wrong), "--site", site], "--ue-gps"),
        ([*photo, "--perception", "oracle"], "needs the ground-truth sidecars"),
        ([*photo, "--recall-frames", "2"], "--image has none to recall from"),
        ([*photo, "--gps-track", "5"], "--image has one fix"),
        ([*photo, "--index", "2"], "--index picks a sample of DATASET_DIR"),
        ([*photo, "--noise", "mild"], "--noise applies to --perception noisy, not to onnx"),
    ]
    for argv, message in cases:
        assert main(["build", *argv, "--out", str(tmp_path / "o")]) == 2, argv
        assert message in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["build", "--image", str(wrong), "--ue-gps", "north", "--out", "x"])
    assert "expected LAT,LON" in capsys.readouterr().err


#: Least mask IoU for a perceived instance to be a true object (the PASCAL VOC criterion): the
#: noisy backend renumbers its instances, so they are matched to the truth by mask overlap.
MATCH_IOU = 0.5


def _truth_of(per, truth_ids) -> dict[int, int]:
    """Perceived instance id -> the true object id its mask overlaps by IoU >= MATCH_IOU."""
    out = {}
    for inst in per.instances:
        mask = per.instance_id == inst.instance_id
        ids, inter = np.unique(truth_ids[mask], return_counts=True)
        for t, n in zip(ids.tolist(), inter.tolist(), strict=True):
            if t > 0 and n / np.count_nonzero(mask | (truth_ids == t)) >= MATCH_IOU:
                out[inst.instance_id] = t
    return out


def _centroid_error(ds, row, preset, seed):
    truth = json.loads((ds.sidecar_paths[row] / "sample.json").read_text())
    by_id = {o["instance_id"]: o for o in truth["objects"]}
    per = noisy_perception(ds.sidecar_paths[row], preset, seed, (135, 240))
    truth_of = _truth_of(per, oracle_perception(ds.sidecar_paths[row], (135, 240)).instance_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TwinWarning)
        twin = build_twin(per, ds.site, ds.ue_latlon_deg[row, 0])
    errors = []
    for o in twin.objects:
        t = by_id.get(truth_of.get(o.object_id))
        if t is None or len(o.points_m) == 0:
            errors.append(5.0)  # spurious: counts as a large miss
            continue
        lo = np.min([p["bounds_m"][0] for p in t["parts"]], axis=0)
        hi = np.max([p["bounds_m"][1] for p in t["parts"]], axis=0)
        c = o.points_m.mean(axis=0)
        errors.append(float(np.linalg.norm(np.maximum(lo - c, 0) + np.maximum(c - hi, 0))))
    found = {truth_of.get(o.object_id) for o in twin.objects}
    missed = sum(
        1 for k, t in by_id.items() if t["pixels"] > 0 and t["class"] != "ground" and k not in found
    )
    return float(np.mean(errors + [5.0] * missed))


def test_noise_presets_degrade_centroids_in_order(tiny_ds):
    err = {
        p: np.mean([_centroid_error(tiny_ds, r, p, s) for r in range(3) for s in range(3)])
        for p in ("clean", "mild", "harsh")
    }
    assert err["clean"] < 1e-6
    assert err["clean"] < err["mild"] < err["harsh"], err


def _benchmark_meshing():
    from meshtwin.benchmark.protocol import BenchmarkConfig
    from meshtwin.benchmark.twins import meshing_config

    return meshing_config(BenchmarkConfig(scenarios=()))


@pytest.mark.parametrize(
    ("flags", "fields"),
    [
        ([], None),  # the default is the benchmark's dt_mesh twin
        (["--completion", "visible", "--no-ue-body", "--ue-at-gps"], {}),
        (["--no-ue-body"], {"completion": "amodal", "ue_from_image": True}),
    ],
)
def test_build_makes_the_twin_the_library_makes(tiny_dataset, tiny_ds, tmp_path, flags, fields):
    # the command's twin equals twin_for_sample's with the same meshing, UE track included
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.twin import DigitalTwin
    from meshtwin.workflows import twin_for_sample

    out = tmp_path / "twin"
    assert main(["build", str(tiny_dataset), "--index", "2", "--out", str(out), *flags]) == 0
    got = DigitalTwin.load(out)
    row = int(np.nonzero(tiny_ds.index == 2)[0][0])
    meshing = _benchmark_meshing() if fields is None else MeshingConfig(**fields)
    want = twin_for_sample(tiny_ds, row, meshing=meshing)
    np.testing.assert_allclose(got.ue_position_m, want.ue_position_m, atol=1e-9)
    assert [o.name for o in got.objects] == [o.name for o in want.objects]
    assert [o.ue_body for o in got.objects] == [o.ue_body for o in want.objects]
    assert any(o.ue_body for o in got.objects) == meshing.ue_body
    for a, b in zip(got.objects, want.objects, strict=True):
        assert (a.mesh is None) == (b.mesh is None)
        if a.mesh is not None:
            assert a.mesh.method == b.mesh.method
            np.testing.assert_allclose(a.mesh.vertices_m, b.mesh.vertices_m, atol=1e-4)


def test_a_glitched_gps_fix_is_rejected_and_said(tiny_dataset, tmp_path, capsys):
    import shutil

    ds = tmp_path / "ds"
    shutil.copytree(tiny_dataset, ds)
    gps = ds / "unit2" / "GPS_data" / "GPS_location_2.txt"
    lat, lon = (float(v) for v in gps.read_text().split())
    gps.write_text(f"{lat + 0.01}\n{lon}\n")  # a 1.1 km jump of the middle fix
    good, bad = tmp_path / "good", tmp_path / "bad"
    assert main(["build", str(tiny_dataset), "--index", "3", "--out", str(good)]) == 0
    capsys.readouterr()
    assert main(["build", str(ds), "--index", "3", "--out", str(bad)]) == 0
    err = capsys.readouterr().err
    assert "1 fix(es) rejected as outliers (sample index 2)" in err
    d = json.loads((bad / "twin.json").read_text())
    assert d["info"]["source"]["gps_track"]["rejected"] == [2]
    ue_good = json.loads((good / "twin.json").read_text())["ue"]["position_m"]
    # the glitch moves the UE by the fit's own noise, not by a share of 1.1 km
    assert np.linalg.norm(np.subtract(d["ue"]["position_m"], ue_good)) < 3.0


def test_the_cli_and_the_benchmark_build_a_sample_alike(tiny_dataset, tiny_ds, tmp_path):
    """One seeding of a frame's perception (meshtwin.sample_twin.frame_seed): the sample, the
    frames it recalls from, and so the twin, are the same from `meshtwin build --seed S` and
    from the benchmark's seed S."""
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.workflows import build_and_save, perceive, sample_perception, twin_for_sample

    for seed in (0, 3):
        cli = perceive(dataset=tiny_dataset, index=3, perception="noisy", seed=seed).perception
        bench = sample_perception(tiny_ds, 2, "noisy", "mild", seed)
        np.testing.assert_array_equal(cli.depth_m, bench.depth_m)
        np.testing.assert_array_equal(cli.instance_id, bench.instance_id)
    other = sample_perception(tiny_ds, 2, "noisy", "mild", 1)
    assert not np.array_equal(other.depth_m, bench.depth_m)  # another seed, another draw
    meshing = MeshingConfig(completion="amodal", ue_body=True, ue_from_image=True)
    inputs = perceive(
        dataset=tiny_dataset,
        index=3,
        perception="noisy",
        seed=3,
        recall_frames=2,
        gps_track_fixes=15,
    )
    cli_twin = build_and_save(inputs, tmp_path / "twin", meshing).twin
    bench_twin = twin_for_sample(
        tiny_ds, 2, "noisy", "mild", 3, meshing, recall_frames=2, gps_track_fixes=15
    )
    assert [o.name for o in cli_twin.objects] == [o.name for o in bench_twin.objects]
    np.testing.assert_allclose(cli_twin.ue_position_m, bench_twin.ue_position_m, atol=1e-9)
