"""The fidelity ladder: its scores against independent computations, the condition split, the
true-world re-trace against the generator's own ground truth, the JSON and the input errors."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from meshtwin.benchmark.fidelity import (
    CONDITIONS,
    FidelityError,
    FidelitySettings,
    choose_rows,
    fidelity_markdown,
    ladder_context,
    register_row,
    row_names,
    run_ladder,
    score_ranking,
    true_world_powers,
)
from tests.conftest import TINY, write_json

REPO = Path(__file__).resolve().parents[2]

#: The tiny scenario's own ray-tracing settings (tests/conftest.py: TINY["radio"]).
TINY_DEPTH, TINY_RAYS = 2, 20_000

#: Largest |true_world - sidecar| of a noise-free beam power, relative to the sample's strongest
#: beam. A re-trace with the generator's own settings and seeds is not bit-exact: Dr.Jit's parallel
#: ray tracing and the moved dynamic meshes (float32) let a diffuse path or two come and go
#: (224 vs 225 paths). Measured over 40 re-traces of the tiny samples in fresh and warm processes
#: and five sample orders: at most 6.3e-4 of the strongest beam (0.27 dB on the weakest beams,
#: under 0.003 dB on the top 3); the bound leaves an 8x margin.
TRUE_WORLD_RTOL = 5e-3


def _script():
    spec = importlib.util.spec_from_file_location("fidelity", REPO / "compare" / "fidelity.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _sidecars(rows, ds):
    return [
        json.loads((ds.sidecar_paths[r] / "sample.json").read_text(encoding="utf-8")) for r in rows
    ]


@pytest.fixture(scope="module")
def ladder(tiny_dataset, tiny_file, tmp_path_factory):
    """The whole ladder on the tiny dataset through the script (2 samples, the generator's own
    depth and rays, so that true_world is the ground truth re-traced)."""
    out = tmp_path_factory.mktemp("fidelity") / "out"
    argv = [str(tiny_dataset), "--samples", "2", "--out", str(out), "--scenario", str(tiny_file)]
    argv += ["--rays", str(TINY_RAYS), "--max-depth", str(TINY_DEPTH)]
    assert _script().main(argv) == 0
    return out


def test_the_json_has_the_documented_shape(ladder, capsys):
    record = json.loads((ladder / "fidelity.json").read_text())
    assert set(record) >= {"rows", "samples", "settings"}
    names = [r["name"] for r in record["rows"]]
    assert names == [n for n in row_names() if n in names]  # ladder order
    expected = ["ceiling", "true_world", "true_world_incoherent", "oracle", "oracle+site"]
    expected += ["oracle+amodal", "oracle+amodal+ue_body", "oracle+site+amodal+ue_body"]
    expected += ["oracle+ue_image", "oracle+amodal+ue_body+ue_image"]
    expected += ["oracle+site+amodal+ue_body+ue_image", "noisy_mild", "noisy_mild+all+no_recall"]
    expected += ["noisy_mild+all+no_track", "noisy_mild+all"]
    expected += ["noisy_mild+site+all", "noisy_mild+all+coherent", "noisy_mild+all+hedged"]
    expected += ["noisy_mild+all+exact_gps", "noisy_mild+all+no_road_users"]
    expected += ["gps_los", "gps_los_track", "gps_los_exact"]
    expected += ["noisy_mild+all+los_only"]
    assert names == expected
    keys = {"name", "n", "dba", "top1", "p50_top1_db", "p95_top1_db", "dba_by_condition"}
    for r in record["rows"]:
        assert set(r) == keys
        assert r["n"] == 2
        assert 0.0 <= r["dba"] <= 1.0 and 0.0 <= r["top1"] <= 1.0
        assert r["p50_top1_db"] >= 0.0 and r["p95_top1_db"] >= r["p50_top1_db"]
        assert set(r["dba_by_condition"]) == set(CONDITIONS)
        for v in r["dba_by_condition"].values():
            assert v is None or 0.0 <= v <= 1.0
    assert len(record["samples"]) == 2
    assert {"row", "index", "los_blocked", "in_view", "beyond_coverage", "top3"} <= set(
        record["samples"][0]
    )
    s = record["settings"]
    assert s["samples"] == 2 and s["mesh"]["max_depth"] == TINY_DEPTH
    assert s["mesh"]["samples_per_src"] == TINY_RAYS and s["scenario"] == "tiny"
    md = (ladder / "fidelity.md").read_text()
    assert md == fidelity_markdown(record)
    assert md.count("\n") == 2 + len(record["rows"]) and "| true_world |" in md


def test_the_ceiling_row_matches_an_independent_computation(ladder, tiny_ds):
    record = json.loads((ladder / "fidelity.json").read_text())
    rows = [s["row"] for s in record["samples"]]
    clean = np.array([s["noiseless_powers_mw"] for s in _sidecars(rows, tiny_ds)])
    measured = tiny_ds.powers[rows]
    rank = np.argsort(-clean, axis=1, kind="stable")
    true = np.argmax(measured, axis=1)
    # DBA: mean over K = 1..3 of 1 - mean_n min_{k <= K} min(|pred - true| / 5, 1)
    dist = np.minimum(np.abs(rank[:, :3] - true[:, None]) / 5.0, 1.0)
    dba = np.mean([1.0 - np.mean(np.min(dist[:, :k], axis=1)) for k in (1, 2, 3)])
    loss = 10 * np.log10(measured.max(axis=1) / measured[np.arange(len(rows)), rank[:, 0]])
    ceiling = record["rows"][0]
    assert ceiling["name"] == "ceiling"
    assert ceiling["dba"] == pytest.approx(dba, abs=1e-12)
    assert ceiling["top1"] == pytest.approx(np.mean(rank[:, 0] == true), abs=1e-12)
    assert ceiling["p50_top1_db"] == pytest.approx(np.percentile(loss, 50), abs=1e-9)
    assert ceiling["p95_top1_db"] == pytest.approx(np.percentile(loss, 95), abs=1e-9)
    assert [s["top3"]["ceiling"] for s in record["samples"]] == rank[:, :3].tolist()


def test_true_world_with_the_generators_settings_reproduces_the_ground_truth(
    ladder, tiny_dataset, tiny_file, tiny_ds
):
    settings = FidelitySettings(samples=3, max_depth=TINY_DEPTH, samples_per_src=TINY_RAYS)
    ctx = ladder_context(tiny_dataset, settings, tiny_file, log=lambda _: None)
    powers = true_world_powers(ctx, ctx.rows)
    truth = np.array([s["noiseless_powers_mw"] for s in _sidecars(ctx.rows, tiny_ds)])
    err = np.abs(powers - truth).max(axis=1) / truth.max(axis=1)
    assert np.all(err <= TRUE_WORLD_RTOL), err
    assert np.array_equal(np.argmax(powers, axis=1), np.argmax(truth, axis=1))
    # the incoherent true world: the same re-traced paths (traced once), each path's own beam
    # power |w_k^H c_p|^2 summed, recomputed here from the codebook weights
    incoherent = true_world_powers(ctx, ctx.rows, combining="incoherent")
    assert sorted(ctx.cache["true_world"]) == sorted(int(r) for r in ctx.rows)
    w = tiny_ds.site.l2.weights
    for i, r in enumerate(ctx.rows):
        c = ctx.cache["true_world"][int(r)].paths.coefficients
        want = (np.abs(w.conj() @ c) ** 2).sum(axis=1)
        np.testing.assert_allclose(incoherent[i], want, rtol=1e-9)
    # and the ladder row (another re-trace) ranks the beams like the ceiling row
    record = json.loads((ladder / "fidelity.json").read_text())
    by = {r["name"]: r for r in record["rows"]}
    assert by["true_world"]["top1"] == by["ceiling"]["top1"]
    assert [s["top3"]["true_world"][0] for s in record["samples"]] == [
        s["top3"]["ceiling"][0] for s in record["samples"]
    ]


def test_the_exact_gps_and_los_only_rows_steer_at_their_ue_position(
    ladder, tiny_dataset, tiny_file, tiny_ds
):
    from meshtwin.beams.codebook import pattern_at
    from meshtwin.benchmark.fidelity_twins import exact_fix_latlon_deg
    from meshtwin.gps import latlon_to_enu
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.workflows import twin_for_sample

    settings = FidelitySettings(samples=2, max_depth=TINY_DEPTH, samples_per_src=TINY_RAYS)
    ctx = ladder_context(tiny_dataset, settings, tiny_file, log=lambda _: None)
    site = tiny_ds.site
    record = json.loads((ladder / "fidelity.json").read_text())
    for sample, side in zip(record["samples"], _sidecars(ctx.rows, tiny_ds), strict=True):
        true = np.asarray(side["ue_position_m"])
        fix = exact_fix_latlon_deg(ctx, sample["row"])
        enu = latlon_to_enu(fix[0], fix[1], *site.bs_latlon_deg)
        np.testing.assert_allclose(enu[:2], true[:2], atol=1e-6)
        # GPS-LoS from the true position: the beam whose pattern peaks nearest the true azimuth
        azimuth = site.bs.azimuth_deg(true[None])[0]
        gains = pattern_at(site.l2, np.array([azimuth]))[0]
        assert sample["top3"]["gps_los_exact"][0] == int(np.argmax(gains))
        # the twin built from it puts the antenna at the true position (GPS placement)
        gps_only = MeshingConfig(ue_from_image=False)
        twin = twin_for_sample(
            tiny_ds, sample["row"], "oracle", meshing=gps_only, ue_fix_latlon_deg=fix
        )
        np.testing.assert_allclose(twin.ue_position_m[:2], true[:2], atol=1e-6)
        # the twin-LoS row steers at the dt_mesh twin's own UE position
        every = MeshingConfig(completion="amodal", ue_body=True, ue_from_image=True)
        twin = twin_for_sample(tiny_ds, sample["row"], "noisy", "mild", 0, every)
        azimuth = site.bs.azimuth_deg(np.asarray(twin.ue_position_m)[None])[0]
        gains = pattern_at(site.l2, np.array([azimuth]))[0]
        assert sample["top3"]["noisy_mild+all+los_only"][0] == int(np.argmax(gains))


def test_the_condition_split_partitions_the_samples():
    rng = np.random.default_rng(3)
    n = 40
    powers = rng.exponential(size=(n, 64))
    rank = np.argsort(-(powers + rng.normal(0, 0.5, size=(n, 64))), axis=1)
    blocked = rng.random(n) < 0.4
    in_view = rng.random(n) < 0.7
    cond = {
        "los": ~blocked,
        "blocked": blocked,
        "in_view": in_view,
        "out_of_view": ~in_view,
        "beyond_coverage": np.zeros(n, bool),
    }
    cell = score_ranking(powers, rank, cond)
    by = cell["dba_by_condition"]
    # the DBA is a mean over samples: the two halves of a partition average back to the whole
    for a, b in (("los", "blocked"), ("in_view", "out_of_view")):
        na, nb = int(cond[a].sum()), int(cond[b].sum())
        assert na + nb == cell["n"] == n
        assert (na * by[a] + nb * by[b]) / n == pytest.approx(cell["dba"], abs=1e-12)
    assert by["beyond_coverage"] is None  # a condition without a sample


def test_the_ladder_split_counts_add_up(ladder):
    record = json.loads((ladder / "fidelity.json").read_text())
    samples = record["samples"]
    n_los = sum(not s["los_blocked"] for s in samples)
    n_view = sum(s["in_view"] for s in samples)
    for r in record["rows"]:
        assert n_los + (len(samples) - n_los) == r["n"]
        c = r["dba_by_condition"]
        assert (c["los"] is None) == (n_los == 0) and (c["blocked"] is None) == (n_los == r["n"])
        assert (c["in_view"] is None) == (n_view == 0)
        if c["blocked"] is None:
            assert c["los"] == pytest.approx(r["dba"])


def test_the_sample_choice_is_seeded_and_evenly_spread():
    a = choose_rows(80, 20, 0)
    assert np.array_equal(a, choose_rows(80, 20, 0))
    assert not np.array_equal(a, choose_rows(80, 20, 1))
    assert np.all(a // 4 == np.arange(20))  # one row in each block of 4
    assert choose_rows(3, 3, 5).tolist() == [0, 1, 2]


@pytest.mark.parametrize(
    ("change", "text"),
    [
        ({"name": "other"}, "is scenario 'other', but"),
        ({"radio": {**TINY["radio"], "codebook": "3gpp"}}, "codebook.l2.model = '3gpp'"),
        ({"bs": {**TINY["bs"], "heading_deg": 100.0}}, "bs.heading_deg = 100.0"),
    ],
)
def test_a_scenario_file_that_does_not_match_gives_a_one_line_error(
    tiny_dataset, tmp_path, capsys, change, text
):
    wrong = write_json(tmp_path / "wrong.json", {**TINY, **change})
    argv = [str(tiny_dataset), "--samples", "2", "--out", str(tmp_path / "o")]
    assert _script().main([*argv, "--scenario", str(wrong)]) == 2
    err = capsys.readouterr().err.strip()
    assert text in err and "\n" not in err, err
    assert not (tmp_path / "o").exists()


def test_a_scenario_with_another_world_is_caught_by_the_re_trace(tiny_dataset, tmp_path):
    wrong = write_json(tmp_path / "wrong.json", {**TINY, "seed": 8})
    settings = FidelitySettings(samples=1, samples_per_src=5000, rows=("true_world",))
    with pytest.raises(FidelityError, match="does not reproduce"):
        run_ladder(tiny_dataset, settings, wrong, log=lambda _: None)


def test_input_errors_are_one_line(tiny_dataset, tmp_path, capsys):
    script = _script()
    cases = [
        ([str(tmp_path / "missing")], "does not exist"),
        ([str(tmp_path)], "not a synthetic dataset"),
        ([str(tiny_dataset), "--samples", "4"], "has only 3 samples"),
        ([str(tiny_dataset), "--rows", "ceiling,nope"], "unknown ladder row 'nope'"),
    ]
    for argv, text in cases:
        if "--samples" not in argv:
            argv = [*argv, "--samples", "2"]
        assert script.main([*argv, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert text in err and "\n" not in err, err


def test_a_row_is_one_registration(tiny_dataset):
    from meshtwin.benchmark import fidelity

    @register_row("test_reversed_ceiling", after="ceiling")
    def _rev(ctx, rows):
        return np.tile(np.arange(64)[::-1], (len(rows), 1))

    try:
        assert row_names()[:2] == ("ceiling", "test_reversed_ceiling")
        record = run_ladder(
            tiny_dataset,
            FidelitySettings(samples=2, rows=("ceiling", "test_reversed_ceiling", "gps_los")),
            log=lambda _: None,
        )
        assert [r["name"] for r in record["rows"]] == [
            "ceiling",
            "test_reversed_ceiling",
            "gps_los",
        ]
        assert record["samples"][0]["top3"]["test_reversed_ceiling"] == [63, 62, 61]
        with pytest.raises(ValueError, match="registered twice"):
            register_row("ceiling")(_rev)
        with pytest.raises(FidelityError, match="unknown ladder row"):
            register_row("x", after="nope")(_rev)
    finally:
        fidelity._LADDER[:] = [r for r in fidelity._LADDER if r.name != "test_reversed_ceiling"]


def test_given_dataset_rows_are_evaluated_exactly(tiny_dataset):
    record = run_ladder(
        tiny_dataset, FidelitySettings(dataset_rows=(2, 0), rows=("ceiling",)), log=lambda _: None
    )
    assert [s["row"] for s in record["samples"]] == [0, 2]
    assert record["settings"]["samples"] == 2
    assert record["settings"]["sample_choice"] == "given rows"
    for bad, text in (
        ({}, "--samples"),
        ({"samples": 2, "dataset_rows": (0,)}, "not both"),
        ({"dataset_rows": ()}, "at least one"),
    ):
        with pytest.raises(FidelityError, match=text):
            FidelitySettings(**bad)
    with pytest.raises(FidelityError, match=r"must lie in \[0, 2\], got -1, 3"):
        ladder_context(tiny_dataset, FidelitySettings(dataset_rows=(3, -1)), log=lambda _: None)


def _loss_vs_truth_db(record, tiny_ds, row_name):
    """Mean over the ladder's samples of the noise-free power a row's top-1 beam loses against
    the best beam of the TRUE world [dB] (a continuous score: the DBA of two samples moves in
    large steps)."""
    rows = [s["row"] for s in record["samples"]]
    clean = np.array([s["noiseless_powers_mw"] for s in _sidecars(rows, tiny_ds)])
    top1 = np.array([s["top3"][row_name][0] for s in record["samples"]])
    return float(np.mean(10 * np.log10(clean.max(axis=1) / clean[np.arange(len(rows)), top1])))


def test_the_ladder_orders_its_rows_as_their_information(ladder, tiny_ds):
    """Better information never ranks worse on the same samples: the ceiling loses nothing
    against the truth, the oracle's twins no more than the noisy perception's, per frame and on
    a site twin. (On the tiny scene every twin row finds the true best beam today, so this
    guards against an inversion -- a broken oracle or site row -- rather than measuring a gap;
    GPS-LoS from the raw fix loses 0.03 dB there.)"""
    record = json.loads((ladder / "fidelity.json").read_text())
    loss = {r["name"]: _loss_vs_truth_db(record, tiny_ds, r["name"]) for r in record["rows"]}
    assert loss["ceiling"] == 0.0
    tol = 1e-9
    assert loss["oracle+amodal+ue_body+ue_image"] <= loss["noisy_mild+all"] + tol, loss
    assert loss["oracle+site+amodal+ue_body+ue_image"] <= loss["noisy_mild+site+all"] + tol, loss
    assert loss["oracle"] <= loss["noisy_mild"] + tol, loss
    assert all(v >= 0.0 for v in loss.values())


def test_without_road_users_keeps_the_ue_car_and_the_static_classes(tiny_ds):
    from meshtwin.benchmark.fidelity_twins import without_road_users
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.sample_twin import twin_for_sample
    from meshtwin.sitetwin.fusion import DYNAMIC_CLASSES

    meshing = MeshingConfig(completion="amodal", ue_body=True)
    for row in range(len(tiny_ds)):
        twin = twin_for_sample(tiny_ds, row, meshing=meshing)
        bare = without_road_users(twin)
        kept = {o.name for o in bare.objects}
        for o in twin.objects:
            users = o.class_name in DYNAMIC_CLASSES and not (o.is_ue or o.ue_body)
            assert (o.name in kept) != users, o.name
        assert len(bare.objects) < len(twin.objects)  # the tiny street has other cars
        assert any(o.ue_body for o in bare.objects) == any(o.ue_body for o in twin.objects)
        assert bare.ue_object_id == twin.ue_object_id
        np.testing.assert_array_equal(bare.ue_position_m, twin.ue_position_m)
