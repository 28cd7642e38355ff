"""One recipe for a twin: the CLI, the benchmark's twin task and the library build the same twin
of the same sample and seed."""

import numpy as np
import pytest

from meshtwin.recipe import TwinRecipe
from meshtwin.reconstruct.meshing import MeshingConfig
from meshtwin.sample_twin import BuildError

#: The benchmark's dt_mesh recipe on the tiny scenario (every step that reads earlier frames).
_MESHING = MeshingConfig(completion="amodal", ue_body=True)


def _recipe(seed=1):
    return TwinRecipe(
        perception="noisy",
        noise="mild",
        seed=seed,
        meshing=_MESHING,
        recall_frames=2,
        gps_track_fixes=20,
    )


def _same_twin(a, b):
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    for oa, ob in zip(a.objects, b.objects, strict=True):
        assert oa.material == ob.material
        np.testing.assert_array_equal(oa.points_m, ob.points_m)
        assert (oa.mesh is None) == (ob.mesh is None)
        if oa.mesh is not None:
            np.testing.assert_array_equal(oa.mesh.vertices_m, ob.mesh.vertices_m)
    np.testing.assert_array_equal(a.ue_position_m, b.ue_position_m)
    assert a.ue_object_id == b.ue_object_id


def test_cli_benchmark_and_library_build_the_same_twin(tiny_ds, tiny_dataset, tmp_path):
    from meshtwin.benchmark.twins import TwinTaskSettings, twin_task
    from meshtwin.sample_twin import twin_for_sample
    from meshtwin.workflows import build_and_save, perceive

    row = 2
    index = int(tiny_ds.index[row])
    recipe = _recipe()
    library = recipe.twin(tiny_ds, row)
    inputs = perceive(
        dataset=tiny_dataset,
        index=index,
        perception="noisy",
        noise="mild",
        seed=1,
        recall_frames=2,
        gps_track_fixes=20,
    )
    cli = build_and_save(inputs, tmp_path / "twin", _MESHING).twin
    settings = TwinTaskSettings(recipe=recipe, use_mesh=False, frame=False, sim_cfg=None)
    bench_frame = twin_task(row, tiny_ds, settings).twin  # without the mesh mode: per-frame twin
    wrapper = twin_for_sample(
        tiny_ds, row, "noisy", "mild", 1, _MESHING, recall_frames=2, gps_track_fixes=20
    )
    _same_twin(library, cli)
    _same_twin(library, wrapper)
    _same_twin(recipe.per_frame().twin(tiny_ds, row), bench_frame)
    assert library.info["source"]["perception"] == cli.info["source"]["perception"] == "noisy:mild"
    assert library.info["gps_track"] == cli.info["source"]["gps_track"]


def test_the_seed_changes_the_noisy_twin_and_not_the_oracle(tiny_ds):
    a, b = _recipe(seed=0).perceive(tiny_ds, 2), _recipe(seed=1).perceive(tiny_ds, 2)
    assert not np.array_equal(a.depth_m, b.depth_m)
    o = TwinRecipe(seed=0).perceive(tiny_ds, 2), TwinRecipe(seed=5).perceive(tiny_ds, 2)
    np.testing.assert_array_equal(o[0].depth_m, o[1].depth_m)


def test_completed_and_per_frame():
    assert not TwinRecipe().completed
    assert TwinRecipe(gps_track_fixes=2).completed and TwinRecipe(recall_frames=1).completed
    assert _recipe().completed and not _recipe().per_frame().completed
    assert _recipe().per_frame().seed == 1 and _recipe().per_frame().perception == "noisy"


def test_of_benchmark_is_the_dt_mesh_twin():
    from meshtwin.benchmark.protocol import BenchmarkConfig

    cfg = BenchmarkConfig(scenarios=())
    r = TwinRecipe.of_benchmark(cfg, seed=2)
    assert (r.perception, r.noise, r.seed) == (cfg.perception, cfg.noise, 2)
    assert (r.recall_frames, r.gps_track_fixes) == (
        cfg.mesh_recall_frames,
        cfg.mesh_gps_track_fixes,
    )
    assert r.meshing.completion == cfg.mesh_completion and r.meshing.ue_body == cfg.mesh_ue_body


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"perception": "yolo"}, "TwinRecipe.perception: expected one of oracle, noisy, onnx"),
        ({"seed": -1}, "TwinRecipe.seed: expected an integer >= 0"),
        ({"seed": 1.5}, "TwinRecipe.seed"),
        ({"recall_frames": -2}, "TwinRecipe.recall_frames"),
        ({"gps_track_fixes": 0}, "TwinRecipe.gps_track_fixes: expected an integer >= 1"),
    ],
)
def test_bad_recipes_are_refused(kwargs, match):
    with pytest.raises(BuildError, match=match):
        TwinRecipe(**kwargs)


def test_onnx_recipe_needs_its_models(tiny_ds):
    with pytest.raises(BuildError, match="perception onnx needs its models"):
        TwinRecipe(perception="onnx").perceive(tiny_ds, 0)


def test_the_pass_track_from_the_fixes_equals_the_dataset_track(tiny_ds):
    from meshtwin.ue_track import fit_pass_track, pass_fixes, track_for_row

    for row in range(len(tiny_ds)):
        want = track_for_row(tiny_ds, row, 20)
        rows, newest, _, _ = pass_fixes(tiny_ds, row, 20)
        own = np.asarray(tiny_ds.ue_latlon_deg[row]).reshape(-1, 2)
        stamps = [tiny_ds.time_stamp[r] for r in rows]
        got = fit_pass_track(tiny_ds.site, own, newest, stamps, tiny_ds.index[rows], 20)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert got[2] == want[2]
