"""The streaming predictor: the twin of ``meshtwin build --site-twin``, the simulators' beams,
frames in time order only, and its state (the UE's track) across frames."""

import numpy as np
import pytest

from meshtwin.predict import STAGES, BeamPredictor, PredictError, dataset_frames
from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator
from meshtwin.recipe import TwinRecipe
from meshtwin.reconstruct.meshing import MeshingConfig

#: A small trace: one interaction, few rays (the tiny scene's paths all the same).
_CFG = MeshSimConfig.of(max_depth=1, samples_per_src=2000, diffuse=False, combining="incoherent")
_RECIPE = TwinRecipe(
    perception="noisy",
    seed=2,
    meshing=MeshingConfig(completion="amodal", ue_body=True),
    gps_track_fixes=15,
)


@pytest.fixture(scope="module")
def site_twin(tiny_ds):
    from meshtwin.sitetwin import site_twin_for_dataset

    return site_twin_for_dataset(tiny_ds, [0], "noisy", "mild", seed=2)


def _frames(ds):
    return list(dataset_frames(ds, int(ds.index[1])))


def test_the_predictor_builds_the_twin_of_build_with_a_site_twin(
    tiny_ds, tiny_dataset, site_twin, tmp_path
):
    from meshtwin.sitetwin.combine import build_and_save_with_site
    from meshtwin.workflows import perceive

    site_dir = site_twin.save(tmp_path / "site")
    predictor = BeamPredictor(site_twin, _RECIPE, mode="mesh", sim_cfg=_CFG)
    predictor.observe(next(dataset_frames(tiny_ds)))  # the site twin's frame: its fix only
    for frame in _frames(tiny_ds):
        pred = predictor.predict(frame)
        inputs = perceive(
            dataset=tiny_dataset,
            index=frame.sample_index,
            perception="noisy",
            seed=2,
            gps_track_fixes=15,
        )
        cli = build_and_save_with_site(inputs, site_dir, tmp_path / "twin", _RECIPE.meshing).twin
        got = predictor.last_twin
        assert [o.name for o in got.objects] == [o.name for o in cli.objects]
        for a, b in zip(got.objects, cli.objects, strict=True):
            if a.mesh is not None:
                np.testing.assert_allclose(a.mesh.vertices_m, b.mesh.vertices_m, atol=1e-9)
        np.testing.assert_array_equal(got.ue_position_m, cli.ue_position_m)
        np.testing.assert_array_equal(pred.ue_position_m, cli.ue_position_m)
        np.testing.assert_array_equal(pred.ue_latlon_deg, inputs.ue_latlon_deg)


def test_point_and_mesh_beams_are_their_simulators(tiny_ds, site_twin):
    from meshtwin.propagation.point_reflector import simulate_point
    from meshtwin.sitetwin.combine import twin_with_site
    from meshtwin.ue_track import track_for_row

    site = tiny_ds.site
    point = BeamPredictor(site_twin, _RECIPE, mode="point", top_k=5)
    point.observe(next(dataset_frames(tiny_ds)))
    mesh = BeamPredictor(site_twin, _RECIPE, mode="mesh", sim_cfg=_CFG, top_k=64)
    static = {o.name for o in site_twin.twin.objects}
    for frame in _frames(tiny_ds):
        p = point.predict(frame)
        assert all(o.mesh is None for o in point.last_twin.objects if o.name not in static)
        # the reflectors of the meshed per-frame twin: not meshing changes no beam
        fix, track, _ = track_for_row(tiny_ds, frame.row, _RECIPE.gps_track_fixes)
        meshed = twin_with_site(
            site_twin,
            _RECIPE.perceive(tiny_ds, frame.row),
            site,
            fix,
            sample_index=frame.sample_index,
            ue_track_latlon_deg=track,
        )
        assert any(o.mesh is not None for o in meshed.objects if o.name not in static)
        ref = simulate_point(meshed, site.l2.patterns, site.l1.patterns)
        np.testing.assert_array_equal(p.l2_beams, np.argsort(-ref.l2_powers, kind="stable")[:5])
        np.testing.assert_array_equal(p.l2_power, ref.l2_powers[p.l2_beams])
        m = mesh.predict(frame)
        assert m.mode == "mesh" and m.fallback is None
        rebuilt = MeshSimulator(mesh.last_twin, site.l2, site.l1, _CFG).simulate()
        np.testing.assert_allclose(
            m.l2_power, rebuilt.l2_powers[m.l2_beams], rtol=1e-3, atol=1e-6 * m.l2_power.max()
        )
        assert np.all(np.diff(m.l2_power) <= 0) and len(m.l2_beams) == 64
        assert sorted(m.latency_s) == sorted([*STAGES, "total"])
        assert m.latency_s["total"] >= m.latency_s["trace"] > 0
        assert m.confidence_margin_db == pytest.approx(10 * np.log10(m.l2_power[0] / m.l2_power[1]))


def test_frames_must_come_in_time_order(tiny_ds, site_twin):
    predictor = BeamPredictor(site_twin, _RECIPE, mode="point")
    frames = _frames(tiny_ds)
    predictor.predict(frames[1])
    with pytest.raises(PredictError, match="sample-index order"):
        predictor.predict(frames[0])
    with pytest.raises(PredictError, match="sample-index order"):
        predictor.observe(frames[1])


def test_the_track_is_kept_across_frames(tiny_ds, site_twin):
    """With the earlier fixes of the pass, the UE sits on the fitted track; without them (a
    fresh predictor), at the frame's own fix."""
    from meshtwin.ue_track import track_for_row

    last = _frames(tiny_ds)[-1]
    fresh = BeamPredictor(site_twin, _RECIPE, mode="point")
    own = fresh.predict(last).ue_latlon_deg
    np.testing.assert_array_equal(own, last.ue_latlon_deg[-1])
    streamed = BeamPredictor(site_twin, _RECIPE, mode="point")
    for frame in dataset_frames(tiny_ds):
        pred = streamed.predict(frame) if frame.row != 0 else streamed.observe(frame)
    want = track_for_row(tiny_ds, last.row, _RECIPE.gps_track_fixes)[0]
    np.testing.assert_array_equal(pred.ue_latlon_deg, want)


def test_bad_settings_are_refused(site_twin):
    with pytest.raises(PredictError, match="mode: expected one of mesh, point"):
        BeamPredictor(site_twin, mode="fast")
    with pytest.raises(PredictError, match="top_k: expected an integer >= 1"):
        BeamPredictor(site_twin, top_k=0, mode="point")


def test_a_frame_of_another_site_is_refused(tiny_ds, site_twin):
    import dataclasses

    from meshtwin.predict import Frame

    turned = dataclasses.replace(tiny_ds.site, bs_heading_deg=tiny_ds.site.bs_heading_deg + 10)
    other = dataclasses.replace(tiny_ds, site=turned)
    predictor = BeamPredictor(site_twin, _RECIPE, mode="point")
    with pytest.raises(PredictError, match=r"frame .*BS heading"):
        predictor.predict(Frame(other, 1))
