"""``meshtwin simulate`` and ``meshtwin adapt`` end to end on the tiny dataset."""

import json

import numpy as np

from meshtwin.cli import main
from meshtwin.parallel import ClusterConfig
from tests.figures import assert_figure


def test_simulate_both_modes(tiny_dataset, tmp_path, capsys):
    twin = tmp_path / "twin"
    assert main(["build", str(tiny_dataset), "--index", "1", "--out", str(twin)]) == 0
    for mode in ("point", "mesh"):
        out = tmp_path / mode
        argv = ["simulate", str(twin), "--mode", mode, "--out", str(out)]
        assert main(argv + (["--max-depth", "1"] if mode == "mesh" else [])) == 0
        d = json.loads((out / "result.json").read_text())
        assert d["mode"] == mode and len(d["profile"]) == 180 and len(d["l2_powers"]) == 64
        assert len(d["l1_powers"]) == 6 and d["paths"] and d["flags"] == []
        z = np.load(out / "result.npz")
        assert int(np.argmax(z["l2_powers"])) == d["best_l2_beam"]
        assert_figure(out / "profile.png")
    capsys.readouterr()
    assert main(["simulate", str(tmp_path / "none"), "--out", str(tmp_path / "x")]) == 2
    assert "not a saved twin" in capsys.readouterr().err


def test_simulate_combining(tiny_dataset, tmp_path):
    # mesh mode adds the paths up per path by default, or coherently with --combining coherent;
    # each equals the Python API's MeshSimulator in that mode, on the same traced paths
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator
    from meshtwin.twin import DigitalTwin
    from meshtwin.workflows import codebooks_of_twin

    twin_dir = tmp_path / "twin"
    assert main(["build", str(tiny_dataset), "--index", "1", "--out", str(twin_dir)]) == 0
    twin = DigitalTwin.load(twin_dir)
    l2, l1 = codebooks_of_twin(twin, None)
    for combining, extra in (("incoherent", []), ("coherent", ["--combining", "coherent"])):
        out = tmp_path / combining
        argv = ["simulate", str(twin_dir), "--mode", "mesh", "--max-depth", "1", "--out", str(out)]
        assert main(argv + extra) == 0
        d = json.loads((out / "result.json").read_text())
        cfg = MeshSimConfig.of(max_depth=1, combining=combining)
        want = MeshSimulator(twin, l2, l1, cfg).simulate()
        assert len(d["paths"]) == want.num_paths >= 2
        np.testing.assert_allclose(d["l2_powers"], want.l2_powers, rtol=1e-9)
        np.testing.assert_allclose(d["l1_powers"], want.l1_powers, rtol=1e-9)
    inc = json.loads((tmp_path / "incoherent" / "result.json").read_text())["l2_powers"]
    coh = json.loads((tmp_path / "coherent" / "result.json").read_text())["l2_powers"]
    assert not np.allclose(inc, coh, rtol=0.01, atol=0.0)


def test_adapt_linear_and_bad_requests(tiny_dataset, tmp_path, capsys):
    # 3 samples are too few for M: the error says so
    out = tmp_path / "ad"
    assert main(["adapt", str(tiny_dataset), "--calibration", "3", "--out", str(out)]) == 2
    assert "usable calibration samples" in capsys.readouterr().err
    assert main(["adapt", str(tiny_dataset), "--calibration", "9", "--out", str(out)]) == 2
    assert "more samples than the dataset's 3" in capsys.readouterr().err
    argv = [
        "adapt",
        str(tiny_dataset),
        "--calibration",
        "3",
        "--method",
        "materials",
        "--out",
        str(out),
    ]
    assert main(argv) == 2
    assert "use --mode mesh" in capsys.readouterr().err


def test_adapt_materials_runs_and_reports(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "mat"
    argv = [
        "adapt",
        str(tiny_dataset),
        "--calibration",
        "2",
        "--mode",
        "mesh",
        "--method",
        "materials",
        "--iterations",
        "2",
        "--samples-per-src",
        "5000",
        "--max-depth",
        "1",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert "materials on 2 samples" in capsys.readouterr().out
    report = json.loads((out / "materials.json").read_text())
    assert len(report["loss_curve_db2"]) == 2 and "building" in report["fitted"]
    assert (out / "loss_curve.png").is_file()
    # mesh mode fits on the benchmark's DT-mesh twins unless told otherwise
    meshing = json.loads((out / "adapt_run.json").read_text())["meshing"]
    assert meshing["completion"] == "amodal" and meshing["ue_body"] and meshing["ue_from_image"]


def test_adapt_linear_on_enough_samples(tmp_path, capsys):
    from meshtwin.adapt.linear import LinearAdaptation
    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import scenario_from_dict
    from tests.conftest import TINY

    s = scenario_from_dict(
        {
            **TINY,
            "name": "twelve",
            "num_samples": 12,
            "image": {"width_px": 96, "height_px": 54},
            "radio": {"max_depth": 1, "samples_per_src": 5000},
        }
    )
    generate_scenario(s, tmp_path / "d", cluster=ClusterConfig(workers=1))
    out = tmp_path / "ad"
    argv = [
        "adapt",
        str(tmp_path / "d"),
        "--calibration",
        "12",
        "--solver",
        "ridge",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    assert "linear map (ridge) on 12 samples" in capsys.readouterr().out
    summary = json.loads((out / "adapt_run.json").read_text())
    assert summary["fit"]["loss_final"] < summary["fit"]["loss_identity"]
    assert summary["meshing"] is None  # point mode: the paper's twin
    assert (out / "adaptation.npz").is_file() and (out / "example_profiles.png").is_file()
    beams = tmp_path / "ad_beams"
    argv[argv.index("ridge")] = "beams"
    argv[-1] = str(beams)
    assert main(argv) == 0
    assert "linear map (beams) on 12 samples: beam-power MSE" in capsys.readouterr().out
    summary = json.loads((beams / "adapt_run.json").read_text())
    assert summary["fit"]["ridge"] in summary["fit"]["ridge_grid"]
    assert LinearAdaptation.load(beams / "adaptation").method == "beam_ridge"
    # into the dataset's own folder: refused, and with --force the dataset's files (its
    # summary.json among them) are kept
    ds = tmp_path / "d"
    before = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file()}
    argv[-1] = str(ds)
    assert main(argv) == 2
    assert "not the output of 'meshtwin adapt'" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0
    after = {p.relative_to(ds): p.read_bytes() for p in ds.rglob("*") if p.is_file()}
    assert {k: after[k] for k in before} == before
    assert (ds / "adapt_run.json").is_file()
