"""Twin creation on synthetic samples (oracle perception) and on hand-made cases."""

import dataclasses
import json
import warnings

import numpy as np
import pytest

from meshtwin.camera import in_image
from meshtwin.constants import REFLECTANCE_BY_CLASS, VEHICLE_SIZE_M
from meshtwin.data.site import Site
from meshtwin.gps import enu_to_latlon
from meshtwin.perception.base import Instance, PerceptionResult
from meshtwin.reconstruct import completion
from meshtwin.reconstruct.build import build_twin, point_reflector
from meshtwin.reconstruct.meshing import MeshingConfig
from meshtwin.reconstruct.ue_direction import azimuth_extent, centre_azimuth, hidden_azimuth_ends
from meshtwin.reconstruct.ue_identify import identify_ue, ue_ray_gate_m
from meshtwin.twin import TwinWarning


def _build_with_warnings(make_twin, **overrides):
    """make_twin(**overrides) with its TwinWarnings recorded: (twin, the messages joined)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TwinWarning)
        twin = make_twin(quiet=False, **overrides)
    assert all(issubclass(w.category, TwinWarning) for w in caught)
    return twin, " | ".join(str(w.message) for w in caught)


def _truth(ds, row):
    meta = json.loads((ds.sidecar_paths[row] / "sample.json").read_text())
    return {o["instance_id"]: o for o in meta["objects"]}, meta


def test_object_centroids_lie_on_the_true_objects(tiny_ds, make_twin):
    for row in range(len(tiny_ds)):
        twin = make_twin(sample=row)
        truth, _ = _truth(tiny_ds, row)
        assert twin.objects
        for o in twin.objects:
            t = truth[o.object_id]
            assert o.class_name == t["class"]
            lo = np.min([p["bounds_m"][0] for p in t["parts"]], axis=0) - 0.05
            hi = np.max([p["bounds_m"][1] for p in t["parts"]], axis=0) + 0.05
            centroid = o.points_m.mean(axis=0)
            assert np.all(centroid >= lo) and np.all(centroid <= hi), o.name
            if o.mesh is not None and o.mesh.method.startswith("grid"):
                v = o.mesh.vertices_m
                inside = np.all((v >= lo - 0.3) & (v <= hi + 0.3), axis=1)
                assert inside.mean() > 0.98, o.name


def test_building_facade_normals_match_the_box(make_twin):
    twin = make_twin(sample=0)
    bs = twin.bs
    toward_bs = -bs.rotation[:, 0]  # facades face the BS: normal along -boresight (ENU)
    checked = 0
    for o in twin.objects:
        if o.class_name != "building" or o.mesh is None:
            continue
        v, f = o.mesh.vertices_m, o.mesh.faces
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        area = np.linalg.norm(n, axis=1)
        n = n / area[:, None]
        front = n @ toward_bs > np.cos(np.radians(30))
        if area[front].sum() < 0.5 * area.sum():
            continue
        mean = (n[front] * area[front, None]).sum(axis=0)
        angle = np.degrees(np.arccos(np.clip(mean @ toward_bs / np.linalg.norm(mean), -1, 1)))
        assert angle < 3.0, (o.name, angle)
        within5 = np.degrees(np.arccos(np.clip(n @ toward_bs, -1, 1))) < 5.0
        assert area[within5].sum() > 0.8 * area[front].sum(), o.name
        checked += 1
    assert checked >= 1


def test_ue_is_flagged_and_not_a_reflector(tiny_ds, make_twin):
    for row in range(len(tiny_ds)):
        twin = make_twin(sample=row)
        truth, _ = _truth(tiny_ds, row)
        true_ue = next(k for k, o in truth.items() if o["is_ue"])
        assert truth[true_ue]["pixels"] > 50  # the tiny scenario keeps the UE in view
        assert twin.ue_seen and twin.ue_object_id == true_ue
        ue = next(o for o in twin.objects if o.is_ue)
        assert ue.reflector is None
        assert all(not m.is_ue for m in twin.radio_objects())


def _hand_made():
    """A 40x20 camera looking north at two flat patches: a car and a tree at known depths.

    Returns (perception, camera, BS, site): the site holds that camera and BS, its GPS fix at
    (33.4, -111.9) deg and the UE antenna 1.6 m above the ground."""
    site = Site(
        "hand-made",
        33.4,
        -111.9,
        bs_height_m=3.0,
        bs_heading_deg=0.0,
        image_width_px=40,
        image_height_px=20,
        hfov_deg=90.0,
        ue_antenna_height_m=1.6,
    )
    cam, bs = site.camera, site.bs
    depth = np.full((20, 40), np.inf, dtype=np.float32)
    inst = np.zeros((20, 40), dtype=np.int32)
    depth[8:14, 5:12], inst[8:14, 5:12] = 10.0, 1
    depth[4:12, 25:33], inst[4:12, 25:33] = 20.0, 2
    depth[15:, :] = 30.0  # unsegmented (ground) pixels: no instance
    per = PerceptionResult(
        depth,
        inst,
        (Instance(1, "car", 0.9, (5, 8, 12, 14)), Instance(2, "tree", 0.8, (25, 4, 33, 12))),
    )
    return per, cam, bs, site


def test_point_reflectors_follow_the_paper():
    per, cam, bs, _ = _hand_made()
    pts = cam.depth_to_world(per.depth_m)
    for k, cls in ((1, "car"), (2, "tree")):
        p = pts[per.instance_id == k]
        r = point_reflector(p, cls, bs)
        np.testing.assert_allclose(r.position_m, p.mean(axis=0))
        assert r.reflectance == REFLECTANCE_BY_CLASS[cls]
        x, y = bs.world_to_bs(r.position_m[None])[0, :2]
        assert r.azimuth_deg == pytest.approx(np.degrees(np.arctan2(y, x)))
    assert point_reflector(pts[per.instance_id == 1], "building", bs) is None
    assert point_reflector(pts[per.instance_id == 1], "van", bs).reflectance == 1.0
    # the left patch (u < cx) has positive azimuth
    assert point_reflector(pts[per.instance_id == 1], "car", bs).azimuth_deg > 0


def test_ue_identification_and_gps_outside_the_view(make_twin):
    per, cam, _, site = _hand_made()
    pts = {1: cam.depth_to_world(per.depth_m)[per.instance_id == 1]}
    car_xy = pts[1][:, :2].mean(axis=0)
    assert identify_ue(pts, car_xy)[0] == 1
    assert identify_ue(pts, car_xy + [10.0, 0.0])[0] is None
    # a fix 2 m behind the patch (seen from the camera) is still the car; 6 m behind, the patch
    # is an occluder in front of a hidden UE
    eye = cam.pose.position_m
    ahead = np.append(car_xy, 1.6) - eye
    ahead[2] = 0.0
    ahead /= np.linalg.norm(ahead)
    fix = np.append(car_xy, 1.6)
    assert identify_ue(pts, fix + 2.0 * ahead, eye)[0] == 1
    assert identify_ue(pts, fix + 2.9 * ahead, None)[0] == 1
    pts_far = {1: pts[1] - 4.0 * ahead}  # move the patch 4 m towards the camera
    assert identify_ue(pts_far, fix - 1.0 * ahead, eye)[0] is None
    # the ray gate: a fix 2.9 m beside the patch across the camera ray is within the match
    # radius but the patch's middle ray misses it by 2.9 m (> the 1.6 m gate of a 0.5 m receiver):
    # not the UE; the same offset along the ray passes (the ray meets the fix's range there)
    across = np.array([-ahead[1], ahead[0], 0.0])
    assert identify_ue(pts, fix + 2.9 * across, eye)[0] == 1
    gate = ue_ray_gate_m(0.5)
    assert gate == pytest.approx(np.hypot(0.5, 1.5))
    assert identify_ue(pts, fix + 2.9 * across, eye, ray_gate_m=gate)[0] is None
    assert identify_ue(pts, fix + 2.0 * ahead, eye, ray_gate_m=gate)[0] == 1
    # build_twin takes the gate from the site's GPS accuracy: a 1.2 m receiver's 3.6 m gate
    # accepts a fix 2.9 m across the ray (towards the image's middle, within the view) that a
    # 0.5 m receiver's rejects
    off = enu_to_latlon((fix - 2.9 * across)[:2], *site.bs_latlon_deg)
    for sigma, expect in ((0.5, None), (1.2, 1)):
        noisy_site = dataclasses.replace(site, ue_gps_sigma_m=sigma)
        twin, msg = _build_with_warnings(
            make_twin, perception=per, site=noisy_site, ue_latlon_deg=[off[0], off[1]]
        )
        assert twin.ue_object_id == expect, msg
    # (passing over a nearer candidate that fails the gate for the next one: the doctest)
    behind = enu_to_latlon(np.array([0.0, -15.0]), *site.bs_latlon_deg)  # south of the camera
    twin, msg = _build_with_warnings(
        make_twin, perception=per, site=site, ue_latlon_deg=[behind[0], behind[1]]
    )
    assert "outside the camera's view" in msg
    assert not twin.ue_seen and twin.ue_object_id is None
    assert len(twin.objects) == 2 and all(not o.is_ue for o in twin.objects)


def test_a_ue_at_the_image_border_is_seen_when_its_fix_falls_outside_the_view(make_twin):
    per, cam, _, site = _hand_made()
    depth = np.full_like(per.depth_m, np.inf)
    inst = np.zeros_like(per.instance_id)
    depth[8:14, 0:6], inst[8:14, 0:6] = 10.0, 1  # a car cut by the image's left border
    border = PerceptionResult(depth, inst, (Instance(1, "car", 0.9, (0, 8, 6, 14)),))
    car = cam.depth_to_world(depth)[inst == 1].mean(axis=0)
    left = np.array([-1.0, 0.0, 0.0])  # the camera looks north: west is the image's left
    fix = np.array([car[0], car[1], 1.6]) + 1.5 * left
    uv, front = cam.project(fix[None])
    assert front[0] and not in_image(uv, cam.intrinsics)[0]  # the fix is outside the view
    ll = enu_to_latlon(fix[:2], *site.bs_latlon_deg)
    twin, msg = _build_with_warnings(
        make_twin, perception=border, site=site, ue_latlon_deg=[ll[0], ll[1]]
    )
    assert twin.ue_seen and twin.ue_object_id == 1
    assert "outside the camera's view, but a vehicle seen at the image's border" in msg
    # far outside (8 m west, beyond the match radius): not seen, as before
    ll = enu_to_latlon((fix + 8.0 * left)[:2], *site.bs_latlon_deg)
    twin, msg = _build_with_warnings(
        make_twin, perception=border, site=site, ue_latlon_deg=[ll[0], ll[1]]
    )
    assert not twin.ue_seen and "outside the camera's view: UE not seen" in msg


def test_no_instances_gives_a_ground_only_twin(make_twin):
    per, _, _, site = _hand_made()
    empty = PerceptionResult(per.depth_m, np.zeros_like(per.instance_id), ())
    twin, msg = _build_with_warnings(make_twin, perception=empty, site=site)
    assert "only the ground" in msg
    assert twin.objects == () and len(twin.radio_objects()) == 1
    assert twin.radio_objects()[0].name == "ground"


def test_masks_too_small_to_mesh_are_skipped_and_counted(make_twin):
    per, _, _, site = _hand_made()
    inst = per.instance_id.copy()
    inst[inst == 1] = 0
    inst[8, 5] = 1  # a single pixel left of the car
    tiny = PerceptionResult(per.depth_m, inst, per.instances)
    twin, msg = _build_with_warnings(make_twin, perception=tiny, site=site)
    assert "1 object(s) too small to mesh: car_1" in msg
    assert twin.summary()["skipped_meshes"] == 1
    assert next(o for o in twin.objects if o.object_id == 1).mesh is None
    assert next(o for o in twin.objects if o.object_id == 2).mesh is not None


def test_wrongly_sized_perception_is_rejected():
    per, _, _, site = _hand_made()
    small = dataclasses.replace(site, image_width_px=20, image_height_px=10)
    with pytest.raises(ValueError, match="40x20 px but the camera is 20x10 px"):
        build_twin(per, small, (33.4001, -111.9))


@pytest.mark.parametrize("config", [MeshingConfig(solid=True), MeshingConfig(method="box")])
def test_solids_and_boxes_are_closed(make_twin, config):
    import trimesh

    twin = make_twin(sample=1, meshing=config)
    methods = {o.mesh.method for o in twin.objects if o.mesh is not None}
    assert methods <= {"grid+solid", "cylinder", "box", "grid"}
    closed = 0
    for o in twin.objects:
        if o.mesh is None:
            continue
        m = trimesh.Trimesh(o.mesh.vertices_m, o.mesh.faces, process=False)
        assert m.is_winding_consistent, o.name
        if o.mesh.method in ("grid+solid", "box", "cylinder"):
            closed += m.is_watertight
    assert closed >= 0.8 * sum(o.mesh is not None for o in twin.objects)


def test_no_meshes_keeps_every_reflector(make_twin):
    """``method="none"`` (the point mode's twin): no mesh, no "too small" note, the same
    reflectors and UE as the meshed twin."""
    meshed = make_twin(sample=1)
    bare = make_twin(sample=1, meshing=MeshingConfig(method="none"))
    assert all(o.mesh is None for o in bare.objects) and bare.summary()["skipped_meshes"] == 0
    a, ga = meshed.reflectors()
    b, gb = bare.reflectors()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ga, gb)
    np.testing.assert_array_equal(meshed.ue_position_m, bare.ue_position_m)
    with pytest.raises(ValueError, match="'none' builds no meshes to complete"):
        MeshingConfig(method="none", completion="amodal")


def test_the_ue_antenna_moves_onto_the_camera_ray_of_its_car(make_twin, tiny_ds):
    plain = make_twin(sample=2)
    moved = make_twin(sample=2, meshing=MeshingConfig(ue_from_image=True))
    assert plain.ue_seen and moved.ue_seen
    eye = moved.camera.pose.position_m
    car = next(o for o in moved.objects if o.object_id == moved.ue_object_id)
    d = car.points_m[:, :2].astype(np.float64) - eye[:2]
    az = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    fix = plain.ue_position_m
    # the car's middle from its image extent, its class size, the street's axis (no track) and
    # the image sides its mask shows cut
    from meshtwin.perception.oracle import oracle_perception
    from meshtwin.reconstruct.build import range_image

    cam = moved.camera
    per = oracle_perception(
        tiny_ds.sidecar_paths[2], (cam.intrinsics.height_px, cam.intrinsics.width_px)
    )
    mask = per.instance_id == car.object_id
    sides = completion.occluded_sides(mask, per.instance_id, range_image(per, cam), car.object_id)
    street = completion.motion_axis(None, moved.bs)[0]
    length, width, _ = VEHICLE_SIZE_M[car.class_name]
    rng = np.linalg.norm(fix[:2] - eye[:2])
    hidden = hidden_azimuth_ends(cam, fix, *sides)
    ends = azimuth_extent(az, 1.0 / cam.intrinsics.fx_px)
    middle = centre_azimuth(ends, rng, street, length, width, hidden)
    lo, hi = np.percentile(az, [1, 99])
    assert abs(middle - (lo + hi) / 2) < np.radians(3.0)
    ray = np.array([np.cos(middle), np.sin(middle)])
    to_ue = moved.ue_position_m[:2] - eye[:2]
    # on the ray through the car's middle, at the GPS fix's range and height
    sin = (ray[0] * to_ue[1] - ray[1] * to_ue[0]) / (np.linalg.norm(ray) * np.linalg.norm(to_ue))
    assert abs(sin) < 1e-6 and ray @ to_ue > 0  # float64 GPS round trips: ~1e-9
    assert np.linalg.norm(to_ue) == pytest.approx(np.linalg.norm(plain.ue_position_m[:2] - eye[:2]))
    assert moved.ue_position_m[2] == plain.ue_position_m[2]
