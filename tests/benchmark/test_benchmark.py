"""Smoke tests of the benchmark: every method on a tiny run, the report, and the compare scripts."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from meshtwin.benchmark import BenchmarkConfig, method_names, run_benchmark, validate_results
from tests.figures import assert_figure

METHODS = method_names()

REPO = Path(__file__).resolve().parents[2]
SCENES = tuple(str(REPO / "scenes" / f"synth{n}.json") for n in (31, 32, 33, 34))


def _tiny_config(scenarios, **changes):
    kw = dict(
        scenarios=scenarios,
        samples_per_scenario=16,
        image_size=(64, 36),
        ground_truth_samples_per_src=5000,
        ground_truth_max_depth=1,
        calibration=12,
        seeds=2,
        unseen_calibration_pass_share=0.5,
        mesh_max_depth=1,
        mesh_samples_per_src=5000,
        material_samples=2,
        material_iterations=1,
        e2e_image_size=(32, 48),
        e2e_epochs=1,
        sgd_epochs=20,
        workers=1,
    )
    return BenchmarkConfig(**(kw | changes))


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Every method on the unseen scenario and one seen scenario (fast enough for CI)."""
    out = tmp_path_factory.mktemp("bench") / "run"
    lines = []
    results = run_benchmark(_tiny_config(SCENES[:2]), out, log=lines.append)
    return out, results, lines


def _script(name):
    spec = importlib.util.spec_from_file_location(name, REPO / "compare" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_all_four_scenarios(tmp_path):
    results = run_benchmark(
        _tiny_config(SCENES, calibration=16), tmp_path / "r", log=lambda _: None
    )
    validate_results(results)
    assert set(results["scenarios"]) == {"synth31", "synth32", "synth33", "synth34"}


def test_results_have_the_documented_shape_and_ranges(tiny_run):
    out, _, lines = tiny_run
    on_disk = json.loads((out / "results.json").read_text())
    validate_results(on_disk)
    assert set(on_disk["dba"]) == set(METHODS)
    assert on_disk["scenarios"]["synth31"]["seen"] is False
    assert on_disk["calibration"] == {"synth31": 6, "synth32": 6}
    assert all(v["n_test"] > 0 for v in on_disk["scenarios"].values())
    for m in METHODS:
        assert set(on_disk["l2_power_loss_db"][m]) == set(on_disk["scenarios"])
    # the stochastic methods report a spread over the seeds, the others none
    assert set(on_disk["dba_std"]) == set(METHODS)
    assert on_disk["dba_std"]["gps_los"]["overall"] == 0.0
    assert any("end_to_end: seed 1" in line for line in lines)
    # with the noisy perception each seed is a perception draw: one twin set per seed, every
    # twin row run once per seed (its spread is the perception's), the others once
    from meshtwin.benchmark import get_method

    assert any(line.startswith("twins: seed 1:") for line in lines)
    assert on_disk["config"]["split"] == "dev"
    assert all(v["split"] == "dev" and v["data_seed"] for v in on_disk["scenarios"].values())
    assert len(on_disk["fallbacks"]["per_seed"]) == 2
    twin_rows = [m for m in METHODS if get_method(m).twin]
    assert twin_rows and all(m in on_disk["dba_std"] for m in twin_rows)
    # the ceiling (true noise-free powers) and the DBA split by condition
    assert on_disk["dba"]["ceiling"]["overall"] >= on_disk["dba"]["gps_los"]["overall"]
    by = on_disk["dba_by_condition"]
    assert set(by) == set(METHODS)
    for cell in by.values():
        assert set(cell) == {"los", "blocked", "in_view", "out_of_view", "beyond_coverage"}
        assert all(v is None or 0.0 <= v <= 1.0 for v in cell.values())


def test_tables_report_and_figures_are_written(tiny_run):
    out, _, _ = tiny_run
    for name in ("table1_dba", "table2_l1_accuracy", "table3_l2_power_loss_db"):
        md = (out / f"{name}.md").read_text()
        assert "paper:" in md and "DT-mesh-Calibrated" in md
        rows = (out / f"{name}.csv").read_text().splitlines()
        assert len(rows) > 3
    report = (out / "report.md").read_text()
    assert "Table I" in report and "real DeepSense 6G data" in report
    assert "random weights" in report
    for png in ("dba.png", "explain.png", "explain_map.png", "view/top.png", "view/side.png"):
        assert_figure(out / png)
    assert (out / "view" / "paths.csv").is_file()
    assert "explain.png" in report and "view/top.png" in report


#: DBA (per scenario and overall) and L1 top-1 accuracy of the tiny run, which is bit-reproducible:
#: one test sample ranked differently moves a DBA by more than 0.004, so the tolerance of 1e-3
#: passes float noise only. The end-to-end network is left out (torch's CPU kernels are not
#: bit-stable across machines); its training-set size is checked instead. Re-pinned when the
#: shipped synth31 changed (GPS noise 0.5 -> 0.7 m moves every fix; synth32 is unchanged), and
#: the mesh rows again when the UE antenna moved onto the ray through its car's middle, and
#: when UE identification ranked candidates by position estimate and vehicles whose top is seen
#: got their seen height (the tiny run's 8 synth31 test samples at 64x36: DT-mesh 0.833 -> 0.725,
#: one sample ranked differently; measured at 960x540 the change helps, see the CHANGELOG), and
#: when buildings and trees were fitted to their grid meshes and thin objects placed by their
#: nearest points (DT-mesh-hedged and DT-mesh-Adapt: one synth32 sample each), and when the
#: mesh rows recalled missed static objects from earlier frames (DT-mesh-hedged: one sample), and
#: when the mesh rows fitted the UE position through the pass's latest GPS fixes (the tiny run's
#: synth31 fixes err by 0.7 m; DT-mesh 0.779 -> 0.867 overall; GPS-LoS-track is new), and when
#: the honest-evaluation release regenerated the scenarios (drawn vehicle sizes, turned streets,
#: antenna offsets), renumbered the noisy instances and made every twin row a mean over 2
#: perception seeds: at this tiny run's ground-truth settings (5000 rays, depth 1) six of the
#: eight synth31 test samples are now blocked so deeply that the measured best beam is noise (the
#: widest beam, amplified most, reads -76.6 dBm from noise alone), so even the ceiling scores
#: 0.25 there; the pin checks reproducibility, not quality. The default scenarios' deployment
#: errors (a 0.2-0.3 m DGPS, GPS lags, heading and camera offsets, codebook errors) moved every
#: synth32 row; the calibrated-site rows equal their nominal rows here, and must: the tiny run's
#: calibration pools (8 and 11 samples) are below the 20 a site calibration needs, so both
#: scenarios keep their nominal sites (checked below).
PINNED = {
    "ceiling": (0.25, 1.0, 0.538462, 1.0),
    "gps_los": (0.125, 0.653333, 0.328205, 0.615385),
    "gps_los_track": (0.133333, 0.893333, 0.425641, 0.769231),
    "dt_point": (0.1125, 0.62, 0.307692, 0.576923),
    "dt_point_adapt": (0.1125, 0.626667, 0.310256, 0.5),
    "dt_point_adapt_beams": (0.1125, 0.646667, 0.317949, 0.5),
    "dt_mesh": (0.15, 0.793333, 0.397436, 0.846154),
    "dt_mesh_frame": (0.116667, 0.713333, 0.346154, 0.653846),
    "dt_mesh_coherent": (0.133333, 0.793333, 0.387179, 0.884615),
    "dt_mesh_hedged": (0.145833, 0.726667, 0.369231, 0.846154),
    "dt_mesh_adapt": (0.141667, 0.806667, 0.397436, 0.846154),
    "dt_mesh_adapt_beams": (0.145833, 0.813333, 0.402564, 0.923077),
    "dt_mesh_calibrated": (0.15, 0.793333, 0.397436, 0.846154),
    "gps_los_track_calsite": (0.133333, 0.893333, 0.425641, 0.769231),
    "dt_mesh_calsite": (0.15, 0.793333, 0.397436, 0.846154),
    "gps_knn": (0.125, 0.093333, 0.112821, 0.0),
}


def test_a_tiny_fixed_run_gives_the_pinned_values(tiny_run):
    _, results, lines = tiny_run
    # the trained networks (torch) are checked for their training, not pinned
    assert set(PINNED) == set(METHODS) - {"end_to_end", "gps_mlp"}
    got = {
        m: (
            *(results["dba"][m][k] for k in ("synth31", "synth32", "overall")),
            results["l1_accuracy"][m]["top1"],
        )
        for m in PINNED
    }
    wrong = {
        m: tuple(round(v, 6) for v in got[m])
        for m in PINNED
        if not np.allclose(got[m], PINNED[m], rtol=0, atol=1e-3)
    }
    assert not wrong, repr(wrong)
    assert got["gps_los_track_calsite"] == got["gps_los_track"]
    assert got["dt_mesh_calsite"] == got["dt_mesh"]
    kept = [line for line in lines if "the nominal site kept" in line]
    assert {line.split(":")[1].strip() for line in kept} == {"synth31", "synth32"}
    # DT-mesh-Calibrated ranks like DT-mesh here, and must: the tiny run takes one Adam step
    # (material_iterations=1) on 2 samples, which moves the materials by one learning-rate step
    # (checked below) and the beam powers by far less than the gaps between the top beams
    fit = json.loads((tiny_run[0] / "materials.json").read_text())
    moved = [
        abs(fit["fitted"][c]["relative_permittivity"] - fit["initial"][c]["relative_permittivity"])
        for c in fit["classes"]
    ]
    assert max(moved) > 0 and len(fit["loss_curve_db2"]) == 1
    # the end-to-end network trains on synth32's 11 train samples and synth31's 6 calibration
    # samples (synth32's 6 are among its train samples; before: counted twice, 23 in all)
    assert [line for line in lines if "end_to_end: seed 0: trained on 17 samples" in line]
    # the position rows: one model per scenario on its own labelled samples (synth32's 11 train
    # samples, synth31's 6 calibration samples), each seed of the MLP its own fit
    for kind in ("gps_knn: synth32 seed 0", "gps_mlp: synth32 seed 1", "gps_mlp: synth31 seed 0"):
        assert [line for line in lines if line.startswith(kind)], kind
    assert [
        line for line in lines if line.startswith("gps_knn: synth32") and "on 11 samples" in line
    ]
    assert 0.0 <= results["dba"]["gps_mlp"]["overall"] <= 1.0


def test_the_report_tables_hold_the_results_numbers(tiny_run):
    from meshtwin.benchmark import get_method

    out, results, _ = tiny_run
    rows = {
        line.split("|")[1].strip(): line
        for line in (out / "table1_dba.md").read_text().splitlines()
        if line.startswith("| ")
    }
    for m in METHODS:
        row = rows[get_method(m).label]
        cells = [c.strip().split(" ")[0] for c in row.split("|")[2:-1]]
        want = [f"{results['dba'][m][k]:.3f}" for k in ("synth31", "synth32", "overall")]
        assert cells == want, (m, row)
    report = (out / "report.md").read_text()
    assert f"{results['dba']['dt_mesh']['overall']:.3f}" in report


def test_results_validation_names_the_problem():
    good = {
        "scenarios": {"s": {"seen": True, "n_test": 3}},
        "dba": {"gps_los": {"s": 0.5, "overall": 0.5}},
        "l1_accuracy": {"gps_los": {"top1": 0.5, "top2": 0.9}},
        "l2_power_loss_db": {"gps_los": {"s": {"p50": [0, 0, 0], "p95": [1, 1, 1]}}},
    }
    validate_results(good)
    bad = json.loads(json.dumps(good))
    bad["dba"]["gps_los"]["s"] = 1.5
    with pytest.raises(ValueError, match=r"dba\['gps_los'\]: values outside"):
        validate_results(bad)
    bad = json.loads(json.dumps(good))
    bad["dba"]["magic"] = bad["dba"].pop("gps_los")
    with pytest.raises(ValueError, match="unknown method 'magic'"):
        validate_results(bad)
    bad = json.loads(json.dumps(good))
    bad["l2_power_loss_db"]["gps_los"]["s"]["p50"] = [0, 0]
    with pytest.raises(ValueError, match="shape"):
        validate_results(bad)


def test_rerun_reuses_the_cached_data(tiny_run, tmp_path):
    out = tmp_path / "run"  # the tiny run's data, its kept stages left as they are
    out.mkdir()
    (out / "data").symlink_to(tiny_run[0] / "data", target_is_directory=True)
    stamp = {p: p.stat().st_mtime_ns for p in (out / "data").rglob("*.jpg")}
    cfg = _tiny_config(SCENES[:2], seeds=1, methods=("gps_los", "dt_point"))
    results = run_benchmark(cfg, out, log=lambda _: None)
    assert set(results["dba"]) == {"gps_los", "dt_point"}
    assert stamp == {p: p.stat().st_mtime_ns for p in (out / "data").rglob("*.jpg")}


def test_simulators_script(tiny_run, tmp_path):
    out, _, _ = tiny_run
    data = out / "data" / "synth32"
    argv = [
        str(data),
        "--samples",
        "3",
        "--rays",
        "3000",
        "--only",
        "point (paper)",
        "mesh, depth 1",
        "mesh, noisy harsh",
        "--out",
        str(tmp_path),
    ]
    assert _script("simulators").main(argv) == 0
    res = json.loads((tmp_path / "simulators.json").read_text())["results"]
    assert set(res) == {"point (paper)", "mesh, depth 1", "mesh, noisy harsh"}
    for r in res.values():
        assert r["samples"] == 3 and -1.0 <= r["corr"] <= 1.0 and r["peak_err"] >= 0
        assert 0.0 <= r["best"] <= r["best1"] <= 1.0 and np.isfinite(r["beam_db"])
    assert "profile corr" in (tmp_path / "simulators.md").read_text()


def test_explain_script(tiny_run, tmp_path):
    out, _, _ = tiny_run
    data = out / "data" / "synth32"
    index = json.loads((data / "summary.json").read_text())["num_samples"]
    argv = [str(data), "--index", str(index), "--max-depth", "1", "--out", str(tmp_path)]
    assert _script("explain").main(argv) == 0
    assert_figure(tmp_path / "explain.png")
    assert_figure(tmp_path / "explain_map.png")


def test_results_doc_is_generated_from_results_json(tiny_run, tmp_path):
    out, _, _ = tiny_run
    page = tmp_path / "docs" / "results.md"
    argv = [f"Tiny run={out / 'results.json'}", "--out", str(page)]
    assert _script("results_doc").main(argv) == 0
    text = page.read_text()
    assert "## Tiny run" in text and "Table I" in text and "do not edit by hand" in text
    kept = json.loads((tmp_path / "docs" / "results" / "tiny-run.json").read_text())
    assert kept == json.loads((out / "results.json").read_text())
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    assert _script("results_doc").main([f"Bad={bad}", "--out", str(page)]) == 2
    assert page.read_text() == text  # the page was not touched


def test_adding_a_method_is_one_registration(tiny_run, tmp_path):
    from meshtwin.benchmark import methods as registry

    out = tmp_path / "run"  # a run of its own on the tiny run's cached data
    out.mkdir()
    (out / "data").symlink_to(tiny_run[0] / "data", target_is_directory=True)

    @registry.register(
        "test_reversed", label="GPS-LoS reversed", trained_on="nothing", stochastic=False
    )
    def _reversed(ctx, seed):
        gps = registry.get_method("gps_los").predict(ctx, seed).rankings
        return registry.Prediction(registry.Rankings(gps.l2[:, ::-1], gps.l1[:, ::-1]))

    try:
        with pytest.raises(ValueError, match="registered twice"):
            registry.register("test_reversed", label="x", trained_on="nothing", stochastic=False)(
                _reversed
            )
        cfg = _tiny_config(SCENES[:2], seeds=1, methods=("gps_los", "test_reversed"))
        results = run_benchmark(cfg, out, log=lambda _: None)
        assert set(results["dba"]) == {"gps_los", "test_reversed"}
        assert results["dba"]["test_reversed"]["overall"] < results["dba"]["gps_los"]["overall"]
        assert "GPS-LoS reversed" in (out / "table1_dba.md").read_text()
    finally:
        registry._REGISTRY.pop("test_reversed", None)
    assert "test_reversed" not in registry.method_names()


def test_a_cluster_gives_the_same_rows(tiny_run, tmp_path):
    """The twin stage and the calibrated row's simulations on a LocalCluster of two workers:
    every deterministic row as in-process."""
    import shutil

    out, results, _ = tiny_run
    shutil.copytree(out / "data", tmp_path / "r" / "data")
    methods = ("ceiling", "gps_los", "dt_point", "dt_mesh", "dt_mesh_frame", "dt_mesh_calibrated")
    cfg = _tiny_config(SCENES[:2], workers=2, methods=methods)
    again = run_benchmark(cfg, tmp_path / "r", log=lambda _: None)
    for table in ("dba", "l1_accuracy", "l2_power_loss_db"):
        for m in methods:
            assert again[table][m] == results[table][m], (table, m)
    assert again["fallbacks"] == results["fallbacks"]


def test_a_rerun_resumes_from_the_kept_stages_with_the_same_results(tiny_run, tmp_path):
    """A rerun in the same folder loads the twin stage and every method's rankings; killed
    mid-way (a stage missing, another damaged) it recomputes just those; --fresh recomputes."""
    import shutil

    out, results, _ = tiny_run
    run = tmp_path / "r"
    shutil.copytree(out, run)
    kept = sorted(p.name.split(".")[0] for p in (run / "stages").glob("*.pkl"))
    # one twin stage per perception seed (the tiny run's 2 seeds), and one on the calibrated
    # sites per seed (here the nominal twins again: no scenario could be calibrated)
    twin_stages = [f"twins-mesh-{kind}-seed{k}" for kind in ("frame", "calsite") for k in (0, 1)]
    assert kept == sorted(twin_stages + [f"method-{m}" for m in METHODS])
    lines = []
    again = run_benchmark(_tiny_config(SCENES[:2]), run, log=lines.append)
    assert sorted(again["resumed_stages"]) == kept
    assert not any(line.startswith("twins:") for line in lines)  # no twin was built
    for table in ("dba", "l1_accuracy", "l2_power_loss_db", "fallbacks"):
        assert again[table] == results[table], table
    for stage in ("twins_and_simulation", "methods"):  # as measured when the stages ran
        assert again["timings_s"][stage] == results["timings_s"][stage]

    next(iter((run / "stages").glob("method-dt_point.*.pkl"))).unlink()
    damaged = next(iter((run / "stages").glob("method-gps_los.*.pkl")))
    damaged.write_bytes(damaged.read_bytes()[:40])
    again = run_benchmark(_tiny_config(SCENES[:2]), run, log=lambda _: None)
    resumed = set(again["resumed_stages"])
    assert resumed == set(kept) - {"method-dt_point", "method-gps_los"}
    assert again["dba"] == results["dba"]

    methods = ("gps_los", "dt_point")
    fresh = run_benchmark(
        _tiny_config(SCENES[:2], methods=methods, resume=False), run, log=lambda _: None
    )
    assert fresh["resumed_stages"] == []
    assert fresh["dba"] == {m: results["dba"][m] for m in methods}


def test_the_fidelity_ladder_scores_the_benchmarks_test_split_alike(tiny_run, tmp_path, capsys):
    """results.json records each scenario's test rows; the ladder run on them (--test-split)
    scores the same samples, so its ceiling and GPS-LoS rows equal the benchmark's cells."""
    out, _, _ = tiny_run
    on_disk = json.loads((out / "results.json").read_text())
    script = _script("fidelity")
    for name, entry in on_disk["scenarios"].items():
        assert len(entry["test_rows"]) == entry["n_test"]
        assert entry["test_rows"] == sorted(set(entry["test_rows"]))
        argv = [str(out / "data" / name), "--test-split", str(out / "results.json")]
        argv += ["--rows", "ceiling,gps_los", "--out", str(tmp_path / name)]
        assert script.main(argv) == 0
        ladder = json.loads((tmp_path / name / "fidelity.json").read_text())
        assert [s["row"] for s in ladder["samples"]] == entry["test_rows"]
        by = {r["name"]: r["dba"] for r in ladder["rows"]}
        for method in ("ceiling", "gps_los"):
            assert by[method] == pytest.approx(on_disk["dba"][method][name], abs=1e-12), method
    capsys.readouterr()
    # a run without recorded rows, or on another scenario, is refused in one line
    old = {**on_disk, "scenarios": {"synth31": {"seen": False, "n_test": 3}}}
    (tmp_path / "old.json").write_text(json.dumps(old))
    for results, text in ((tmp_path / "old.json", "no test_rows"), (out / "nope.json", "cannot")):
        argv = [str(out / "data" / "synth31"), "--test-split", str(results)]
        assert script.main([*argv, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip()
        assert text in err and "\n" not in err, err
    on_other = {**on_disk, "scenarios": {"synth32": on_disk["scenarios"]["synth32"]}}
    (tmp_path / "other.json").write_text(json.dumps(on_other))
    argv = [str(out / "data" / "synth31"), "--test-split", str(tmp_path / "other.json")]
    assert script.main([*argv, "--out", str(tmp_path / "x")]) == 2
    assert "has no scenario 'synth31'" in capsys.readouterr().err


def test_data_efficiency_script(tiny_run, tmp_path, capsys):
    """The curve on the tiny run's data: each site-trained row at each N, trained on exactly N
    labelled samples of each seen scenario (all of them for 'all'), beside the run's twin rows
    at their own N; a folder without results.json is one line."""
    out, results, _ = tiny_run
    script = _script("data_efficiency")
    assert script.main([str(out), "--n", "3", "all", "--out", str(tmp_path / "de")]) == 0
    record = json.loads((tmp_path / "de" / "data_efficiency.json").read_text())
    assert [(r["method"], r["n"]) for r in record["learned"]] == [
        ("gps_knn", 3),
        ("gps_mlp", 3),
        ("gps_knn", None),
        ("gps_mlp", None),
    ]
    assert record["learned"][0]["samples"] == {"synth32": 3}
    assert record["learned"][2]["samples"] == {"synth32": 11}  # its train split, calibration in it
    # at 'all' the curve's kNN is the run's own gps_knn row
    assert record["learned"][2]["dba"]["synth32"] == pytest.approx(
        results["dba"]["gps_knn"]["synth32"]
    )
    twins = {t["method"]: t for t in record["twins"]}
    assert twins["dt_mesh"]["samples"] == {"synth32": 0}
    assert twins["dt_mesh"]["dba_seen"] == pytest.approx(results["dba"]["dt_mesh"]["synth32"])
    assert (tmp_path / "de" / "data_efficiency.png").stat().st_size > 0
    assert "crossover" in capsys.readouterr().out
    assert script.main([str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert "no results.json" in capsys.readouterr().err
