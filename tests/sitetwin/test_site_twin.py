"""Site twins on the tiny synthetic dataset: frames without look-ahead, save and load, site checks,
and the combined twin of a later frame in both simulators."""

import dataclasses
import json
import warnings

import numpy as np
import pytest

from meshtwin.gps import enu_to_latlon
from meshtwin.reconstruct.meshing import MeshingConfig
from meshtwin.sitetwin import (
    LookAheadError,
    SiteMismatchError,
    SiteTwin,
    perceive_rows,
    rows_before,
    site_twin_for_dataset,
    twin_for_sample_with_site,
    twin_with_site,
)
from meshtwin.twin import DigitalTwin, TwinWarning


@pytest.fixture(scope="module")
def site_twin(tiny_ds):
    """The site twin of the tiny dataset's first two frames (for its third)."""
    return site_twin_for_dataset(tiny_ds, rows_before(tiny_ds.index, int(tiny_ds.index[2])))


def test_frames_for_a_sample_never_include_it_or_later_ones():
    index = np.array([12, 3, 7, 30, 5, 21])
    for i in index[index > 3]:
        rows = rows_before(index, before=int(i))
        assert np.all(index[rows] < i) and len(rows) == np.sum(index < i)
        assert np.all(np.diff(index[rows]) > 0)
        for n in (1, 2):
            for latest in (False, True):
                got = rows_before(index, int(i), n, latest)
                assert np.all(index[got] < i) and len(got) == min(n, np.sum(index < i))
    assert rows_before(index, 13, 2, latest=True).tolist() == [2, 0]  # samples 7, 12
    with pytest.raises(ValueError, match="no frames with a sample index below 3"):
        rows_before(index, before=3)
    with pytest.raises(ValueError, match="must be >= 1"):
        rows_before(index, num_frames=0)


def test_site_twin_holds_only_static_objects_and_round_trips(site_twin, tiny_ds, tmp_path):
    assert site_twin.frame_indices == [int(i) for i in tiny_ds.index[:2]]
    classes = {o.class_name for o in site_twin.twin.objects}
    assert classes and not classes & {"car", "van", "bus", "truck", "person"}
    assert not site_twin.twin.ue_seen and np.isnan(site_twin.twin.ue_position_m).all()
    folder = site_twin.save(tmp_path / "site")
    for name in ("site_twin.json", "static.npz", "twin.json", "twin.glb", "sionna/scene.xml"):
        assert (folder / name).is_file(), name
    assert DigitalTwin.load(folder).summary()["objects"] == len(site_twin.twin.objects)
    back = SiteTwin.load(folder)
    assert back.site == site_twin.site and back.provenance == json.loads(
        json.dumps(site_twin.provenance)
    )
    for k, a in site_twin.static.arrays().items():
        np.testing.assert_array_equal(back.static.arrays()[k], a, err_msg=k)
    assert [o.name for o in back.twin.objects] == [o.name for o in site_twin.twin.objects]
    for a, b in zip(back.twin.objects, site_twin.twin.objects, strict=True):
        np.testing.assert_allclose(a.mesh.vertices_m, b.mesh.vertices_m, atol=1e-5)
    site_twin.save(folder)  # replaced as a whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]


def test_a_single_frame_builds_a_site_twin(tiny_ds):
    st = site_twin_for_dataset(tiny_ds, [0])
    assert st.static.num_frames == 1 and st.twin.objects


def test_another_site_or_a_later_frame_is_refused(site_twin, tiny_ds):
    (per,) = perceive_rows(tiny_ds, [2])
    other = dataclasses.replace(tiny_ds.site, bs_heading_deg=tiny_ds.site.bs_heading_deg + 10)
    with pytest.raises(SiteMismatchError, match="BS heading") as info:
        twin_with_site(site_twin, per, other, tiny_ds.ue_latlon_deg[2, -1])
    assert "\n" not in str(info.value)
    with pytest.raises(LookAheadError, match="no look-ahead") as info:
        twin_for_sample_with_site(tiny_ds, 1, site_twin)
    assert "\n" not in str(info.value)


def test_the_combined_twin_simulates(site_twin, tiny_ds):
    from meshtwin.propagation.point_reflector import simulate_point

    twin = twin_for_sample_with_site(tiny_ds, 2, site_twin)
    static_names = {o.name for o in site_twin.twin.objects}
    names = [o.name for o in twin.objects]
    assert len(set(names)) == len(names)
    assert static_names - set(names) <= set(twin.info["site_twin"]["parked_gone_left_out"])
    assert all(
        o.class_name in {"car", "person"} for o in twin.objects if o.name not in static_names
    )
    site = tiny_ds.site
    res = simulate_point(twin, site.l2.patterns, site.l1.patterns)
    assert res.l2_powers.shape == (64,) and np.all(np.isfinite(res.l2_powers))


def test_the_combined_twin_runs_in_mesh_mode(site_twin, tiny_ds):
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator

    twin = twin_for_sample_with_site(tiny_ds, 2, site_twin)
    cfg = MeshSimConfig.of(max_depth=1, samples_per_src=2000, diffuse=False)
    res = MeshSimulator(twin, tiny_ds.site.l2, tiny_ds.site.l1, cfg).simulate()
    assert res.l2_powers.shape == (64,) and np.all(np.isfinite(res.l2_powers))
    assert res.l2_powers.max() > 0


def test_an_object_enclosing_the_ue_antenna_is_dropped(tiny_ds):
    boxes = MeshingConfig(method="box")
    st = site_twin_for_dataset(tiny_ds, [0, 1], meshing=boxes)
    building = next(o for o in st.twin.objects if o.class_name == "building")
    lo, hi = building.mesh.vertices_m.min(axis=0), building.mesh.vertices_m.max(axis=0)
    centre = (lo + hi) / 2
    site = dataclasses.replace(tiny_ds.site, ue_antenna_height_m=0.5)
    lat, lon, _ = enu_to_latlon(centre[:2], *site.bs_latlon_deg)
    (per,) = perceive_rows(tiny_ds, [2])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TwinWarning)
        twin = twin_with_site(st, per, site, (float(lat), float(lon)), meshing=boxes)
    assert building.name in twin.info["site_twin"]["dropped_enclosing_ue"]
    assert building.name not in {o.name for o in twin.objects}
    assert any("encloses the UE antenna" in w for w in twin.info["warnings"])
    assert any("encloses the UE antenna" in str(w.message) for w in caught)


def test_completion_and_the_ue_body_on_a_site_twin(tiny_ds):
    # the static part never carries a UE body; the frame's twin adds exactly one
    meshing = MeshingConfig(completion="amodal", ue_body=True)
    rows = rows_before(tiny_ds.index, int(tiny_ds.index[2]))
    site = site_twin_for_dataset(tiny_ds, rows, meshing=meshing)
    assert not any(getattr(o, "ue_body", False) for o in site.twin.objects)
    twin = twin_for_sample_with_site(tiny_ds, 2, site, meshing=meshing)
    names = [o.name for o in twin.objects]
    assert len(names) == len(set(names))
    assert twin.ue_seen  # the oracle sees the tiny scenario's UE in row 2
    assert sum(bool(getattr(o, "ue_body", False)) for o in twin.objects) == 1


def test_the_ue_and_its_car_on_a_site_twin_are_the_per_frame_twins(tiny_ds):
    # the frame's dynamic part is built like the per-frame twin, from the UE's GPS track too:
    # same UE antenna, same UE body (oriented along the track), whatever the static part holds
    from meshtwin.gps import latlon_to_enu
    from meshtwin.reconstruct.build import build_twin

    meshing = MeshingConfig(completion="amodal", ue_body=True, ue_from_image=True)
    rows = rows_before(tiny_ds.index, int(tiny_ds.index[2]))
    site = site_twin_for_dataset(tiny_ds, rows, meshing=meshing)
    per = perceive_rows(tiny_ds, [2])[0]
    ref = tiny_ds.site.bs_latlon_deg
    fix = np.asarray(tiny_ds.ue_latlon_deg[2]).reshape(-1, 2)[-1]
    e, n, _ = latlon_to_enu(fix[0], fix[1], ref[0], ref[1])
    lat, lon, _ = enu_to_latlon([e - 4.0, n - 3.0], ref[0], ref[1])  # 5 m back: heading NE
    earlier = [float(lat), float(lon)]
    track = np.array([earlier, fix])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TwinWarning)
        got = twin_with_site(
            site, per, tiny_ds.site, fix, meshing=meshing, ue_track_latlon_deg=track
        )
        want = build_twin(per, tiny_ds.site, fix, meshing=meshing, ue_track_latlon_deg=track)
    np.testing.assert_array_equal(got.ue_position_m, want.ue_position_m)
    (body,) = [o for o in got.objects if o.ue_body]
    (same,) = [o for o in want.objects if o.ue_body]
    np.testing.assert_array_equal(body.mesh.vertices_m, same.mesh.vertices_m)
    assert got.info["completion"]["ue_body"]["axis_rule"] == "gps"


#: Classes of the static objects whose recovery the noisy site twin is scored on.
_STATIC_CLASSES = ("building", "tree", "pole", "sign")


def _true_static_objects(ds, rows):
    """The true static objects over the view: (H, W) true id (0: none) and id -> class, from the
    oracle frames (a static object covers the same pixels in every frame it is not hidden in)."""
    truth, classes = None, {}
    for per in perceive_rows(ds, rows, "oracle"):
        truth = np.zeros(per.shape, np.int64) if truth is None else truth
        for inst in per.instances:
            if inst.class_name in _STATIC_CLASSES:
                truth[per.instance_id == inst.instance_id] = inst.instance_id
                classes[inst.instance_id] = inst.class_name
    return truth, classes


def _covered_share(static, truth, classes) -> float:
    """Share of the true static objects' pixels covered by the fused instance that matches the
    object (mask IoU >= 0.5: the PASCAL VOC criterion; never by id) with the object's class."""
    from meshtwin.classes import CLASS_IDS

    covered = 0
    for k, cls in classes.items():
        mask = truth == k
        ids = np.unique(static.instance_id[mask])
        ious = {
            int(i): (mask & (static.instance_id == i)).sum()
            / (mask | (static.instance_id == i)).sum()
            for i in ids
            if i > 0
        }
        best = max(ious, key=ious.get, default=None)
        if best is not None and ious[best] >= 0.5:
            hit = mask & (static.instance_id == best) & (static.class_id == CLASS_IDS[cls])
            covered += int(hit.sum())
    return covered / max(int(np.isin(truth, list(classes)).sum()), 1)


def test_a_site_twin_from_noisy_frames_is_closer_to_the_true_static_scene(tiny_ds):
    """The noisy backend renumbers its instances in every frame, so the site twin associates them
    by mask overlap and range: fused over the tiny dataset's frames, it covers more of the true
    static objects with a correctly classed instance than the site twin of any one frame does
    on average (misses, confusions and occluding vehicles differ from frame to frame)."""
    from meshtwin.sitetwin import fuse_frames

    rows = [int(r) for r in np.argsort(tiny_ds.index)]
    truth, classes = _true_static_objects(tiny_ds, rows)
    assert len(classes) >= 3
    single, fused = [], []
    for seed in range(6):
        st = site_twin_for_dataset(tiny_ds, rows, "noisy", "harsh", seed)
        assert st.provenance["fusion"]["instances"] == "associate"
        fused.append(_covered_share(st.static, truth, classes))
        for per in perceive_rows(tiny_ds, rows, "noisy", "harsh", seed):
            single.append(_covered_share(fuse_frames([per], tiny_ds.site.camera), truth, classes))
    assert np.mean(fused) > np.mean(single) + 0.02, (fused, single)
    assert np.mean(fused) > 0.8
