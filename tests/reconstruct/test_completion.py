"""Amodal completion from class priors and the UE body (meshtwin.reconstruct.completion)."""

import dataclasses
import json

import numpy as np
import pytest
import trimesh

from meshtwin.camera import BSPose
from meshtwin.constants import VEHICLE_SIZE_M
from meshtwin.data.site import Site
from meshtwin.geometry import point_in_mesh
from meshtwin.perception.base import Instance, PerceptionResult, boxes_from_masks
from meshtwin.reconstruct import completion as cmp
from meshtwin.reconstruct.meshing import MeshingConfig
from meshtwin.twin import DigitalTwin

AMODAL = MeshingConfig(completion="amodal")
BODY = MeshingConfig(completion="amodal", ue_body=True)

#: A 160 x 90 px camera 5 m above the origin, facing north (+y).
SITE = Site(
    "completion",
    33.4,
    -111.9,
    bs_height_m=5.0,
    bs_heading_deg=0.0,
    image_width_px=160,
    image_height_px=90,
    hfov_deg=110.0,
    ue_antenna_height_m=1.6,
)


def _raycast(camera, boxes):
    """Range image and instance image of axis-aligned boxes on the ground z = 0.

    ``boxes``: list of (instance id, class, lo (3,), hi (3,)); the ground has instance 0.
    """
    from meshtwin.camera import pixel_centres

    k = camera.intrinsics
    rays = camera.pixel_to_world_ray(pixel_centres(k)).reshape(-1, 3)
    eye = camera.pose.position_m
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(rays[:, 2] < 0, -eye[2] / rays[:, 2], np.inf)
        best, inst = t_ground, np.zeros(len(rays), np.int32)
        for k_id, _, lo, hi in boxes:
            t1 = (np.asarray(lo, float) - eye) / rays
            t2 = (np.asarray(hi, float) - eye) / rays
            t_near = np.nanmax(np.minimum(t1, t2), axis=1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (t_near <= t_far) & (t_near > 0) & (t_near < best)
            best = np.where(hit, t_near, best)
            inst = np.where(hit, k_id, inst)
    shape = (k.height_px, k.width_px)
    instances = tuple(
        Instance(k_id, cls, 1.0, boxes_from_masks(inst.reshape(shape))[k_id])
        for k_id, cls, _, _ in boxes
        if np.any(inst == k_id)
    )
    depth = np.where(np.isfinite(best), best, np.nan).reshape(shape)
    return PerceptionResult(depth, inst.reshape(shape), instances, "range", "oracle")


def _by_class(twin, cls):
    return next(o for o in twin.objects if o.class_name == cls)


def _ray_hits(mesh, origin, target):
    """Distance [m] along the ray origin -> target to its first hit on the mesh (inf: none)."""
    from meshtwin.geometry import _ray_hits as crossings

    d = np.asarray(target, float) - origin
    t = crossings(np.asarray(origin, float), d / np.linalg.norm(d), mesh.vertices_m, mesh.faces)
    return float(np.nanmin(t)) if np.any(np.isfinite(t)) else np.inf


# --- buildings ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wall_and_pole():
    """A 30 m wide, 10 m high wall 20 m north of the BS with a 1 m wide pole 15 m north in front
    of it (it hides the wall's columns x = 2.0 .. 3.3 m)."""
    per = _raycast(
        SITE.camera,
        [
            (1, "building", (-15.0, 20.0, 0.0), (15.0, 32.0, 10.0)),
            (2, "pole", (1.5, 15.0, 0.0), (2.5, 15.3, 8.0)),
        ],
    )
    return per


def test_completed_facade_covers_the_strip_hidden_by_a_pole(make_twin, wall_and_pole):
    visible = make_twin(perception=wall_and_pole, site=SITE)
    amodal = make_twin(perception=wall_and_pole, site=SITE, meshing=AMODAL)
    eye = SITE.camera.pose.position_m
    hidden = np.array([2.7, 20.0, 3.0])  # on the wall, behind the pole
    wall_v, wall_a = _by_class(visible, "building"), _by_class(amodal, "building")
    assert wall_a.mesh.method == "amodal_facade"
    assert wall_v.mesh.method == "grid"
    # the visible surface has a hole there (no vertex, no surface along the camera's ray)
    v = wall_v.mesh.vertices_m
    strip = (v[:, 0] > 2.2) & (v[:, 0] < 3.1) & (np.abs(v[:, 1] - 20.0) < 0.3)
    assert not np.any(strip)
    # the completed facade is there, at the wall's distance, and the box is behind it
    behind = np.array([2.7, 20.1, 3.0])
    assert point_in_mesh(behind, wall_a.mesh.vertices_m, wall_a.mesh.faces)
    lo, hi = wall_a.mesh.vertices_m.min(axis=0), wall_a.mesh.vertices_m.max(axis=0)
    assert lo[1] == pytest.approx(20.0, abs=0.05) and hi[1] >= 30.0 - 1e-3  # 10 m deep at least
    assert lo[2] == 0.0 and hi[2] == pytest.approx(10.0, abs=0.3)  # ground to roofline
    assert lo[0] < -13.0 and hi[0] > 13.0
    assert np.isinf(_ray_hits(wall_v.mesh, eye, hidden))
    dist = np.linalg.norm(hidden - eye)
    assert _ray_hits(wall_a.mesh, eye, hidden) == pytest.approx(dist, abs=0.1)
    side = np.array([-5.0, 20.0, 3.0])  # where the wall is visible, both meet it
    for o in (wall_v, wall_a):
        assert _ray_hits(o.mesh, eye, side) == pytest.approx(np.linalg.norm(side - eye), abs=0.1)
    # the visible mesh is kept for comparison, identical to the visible twin's; poles unchanged
    np.testing.assert_array_equal(wall_a.visible_mesh.vertices_m, wall_v.mesh.vertices_m)
    pole_v, pole_a = _by_class(visible, "pole"), _by_class(amodal, "pole")
    assert pole_a.visible_mesh is None and pole_a.mesh.method == "cylinder"
    np.testing.assert_array_equal(pole_a.mesh.vertices_m, pole_v.mesh.vertices_m)
    assert amodal.info["completion"]["completed"] == [wall_a.name]


def _with_flying_pixels(per, own_id, factor):
    """``per`` with the top edge of instance ``own_id`` turned into flying pixels: the pixels
    whose upper neighbour is not the instance get ``factor`` times their range (their depth
    blended with a background far behind, as estimated depth has it at object borders)."""
    mask = per.instance_id == own_id
    edge = mask & ~np.vstack([np.zeros((1, mask.shape[1]), bool), mask[:-1]])
    depth = np.where(edge, per.depth_m * factor, per.depth_m).astype(per.depth_m.dtype)
    return dataclasses.replace(per, depth_m=depth)


def test_completed_facade_ignores_flying_pixels(make_twin, wall_and_pole):
    per = _with_flying_pixels(wall_and_pole, 1, 4.0)
    edge_points = per.depth_m != wall_and_pole.depth_m
    assert edge_points.sum() >= 100  # the whole roofline (and the pole's shadow) flies
    wall = _by_class(make_twin(perception=per, site=SITE, meshing=AMODAL), "building")
    assert wall.mesh.method == "amodal_facade"
    # the raw points reach 4x the range: more than 20 m high and 70 m back
    assert wall.points_m[:, 2].max() > 20.0 and wall.points_m[:, 1].max() > 70.0
    lo, hi = wall.mesh.vertices_m.min(axis=0), wall.mesh.vertices_m.max(axis=0)
    # the roofline, not the flying pixels (a pixel row, 0.36 m here, below: the top row flies)
    assert hi[2] == pytest.approx(10.0 - 0.36, abs=0.2)
    assert lo[1] == pytest.approx(20.0, abs=0.05) and hi[1] < 40.0
    assert lo[0] < -13.0 and hi[0] > 13.0


def test_pole_stays_where_it_stands_when_its_depth_smears_into_the_wall(make_twin, wall_and_pole):
    """The pole (x 1.5 .. 2.5 m, front at y = 15 m) with more than half of its pixels at the
    wall's depth behind it, as estimated depth smears a thin mask towards the background."""
    per = wall_and_pole
    mask = per.instance_id == 2
    cols = np.nonzero(mask.any(axis=0))[0]
    smear = mask & (np.arange(mask.shape[1]) >= cols[len(cols) // 2])[None, :]
    wall_range = per.depth_m * 20.0 / 15.0  # the same rays, 20 m north: the wall's range
    per = dataclasses.replace(per, depth_m=np.where(smear, wall_range, per.depth_m))
    assert np.median(per.depth_m[mask]) > np.median(wall_and_pole.depth_m[mask]) + 2.0
    pole = _by_class(make_twin(perception=per, site=SITE, meshing=AMODAL), "pole")
    assert pole.mesh.method == "cylinder"
    lo, hi = pole.mesh.vertices_m.min(axis=0), pole.mesh.vertices_m.max(axis=0)
    centre = (lo + hi) / 2
    assert lo[1] == pytest.approx(15.0, abs=0.3)  # its front, not the wall's
    assert centre[0] == pytest.approx(2.0, abs=0.3)
    assert hi[2] == pytest.approx(8.0, abs=0.4)  # not raised by the smeared points


# --- vehicles -------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", sorted(VEHICLE_SIZE_M))
def test_vehicle_box_has_the_class_size_and_full_height_from_upper_half(cls):
    length, width, height = VEHICLE_SIZE_M[cls]
    # the camera-facing side (y = 12) of a vehicle along x, only its upper half visible
    x, z = np.meshgrid(np.linspace(-length / 2, length / 2, 40), np.linspace(height / 2, height, 8))
    pts = np.stack([x.ravel() + 3.0, np.full(x.size, 12.0), z.ravel()], axis=1)
    v, f, details = cmp.vehicle_box(pts, cls, SITE.camera, np.array([1.0, 0.0]))
    assert details["axis_rule"] == "pca"
    np.testing.assert_allclose(details["size_m"], (length, width, height), atol=1e-9)
    lo, hi = v.min(axis=0), v.max(axis=0)
    assert lo[2] == 0.0 and hi[2] == pytest.approx(height)
    # it extends away from the camera (at y = 0): its near side is the visible face
    assert lo[1] == pytest.approx(12.0) and hi[1] == pytest.approx(12.0 + width)
    assert (lo[0] + hi[0]) / 2 == pytest.approx(3.0, abs=1e-6)
    assert not point_in_mesh([3.0, 11.9, height / 2], v, f)
    assert point_in_mesh([3.0, 12.0 + width / 2, 0.2], v, f)


def test_vehicle_box_is_as_tall_as_seen_when_its_top_is_seen():
    # a 1.5 m car taken for a van: with its top edge seen, the box has the seen height, not the
    # van's 2.4 m (a false blocker of lines of sight passing over the car); with the top hidden,
    # the class height
    x, z = np.meshgrid(np.linspace(-2.2, 2.2, 40), np.linspace(0.3, 1.5, 13))
    pts = np.stack([x.ravel(), np.full(x.size, 12.0), z.ravel()], axis=1)
    axis = np.array([1.0, 0.0])
    _, _, seen = cmp.vehicle_box(pts, "van", SITE.camera, axis, top_seen=True)
    _, _, hidden = cmp.vehicle_box(pts, "van", SITE.camera, axis)
    assert seen["size_m"][2] == pytest.approx(np.percentile(pts[:, 2], cmp.VEHICLE_TOP_PERCENTILE))
    assert seen["size_m"][2] <= 1.5 and hidden["size_m"][2] == VEHICLE_SIZE_M["van"][2]
    # the completion reads the top from the image: seen whole, the car keeps its own height
    per = _raycast(SITE.camera, [(1, "van", (-2.2, 12.0, 0.0), (2.2, 13.8, 1.5))])
    mask = per.instance_id == 1
    points = SITE.camera.depth_to_world(per.depth_m)[mask]
    v, _, method = cmp.amodal_mesh(
        "van", points, mask, per.instance_id, 1, per.depth_m, SITE.camera, SITE.bs
    )
    assert method == "amodal_box" and v[:, 2].max() <= 1.5 + 1e-6


def test_vehicle_box_trims_depth_noise_to_the_class_scale():
    length, width, _ = VEHICLE_SIZE_M["car"]
    rng = np.random.default_rng(0)
    x = rng.uniform(-length / 2, length / 2, 300)
    pts = np.stack([x, 12.0 + rng.uniform(0.0, 8.0, 300), rng.uniform(0.7, 1.5, 300)], axis=1)
    _, _, details = cmp.vehicle_box(pts, "car", SITE.camera, np.array([1.0, 0.0]))
    size = details["size_m"]
    assert size[0] <= cmp.VEHICLE_MAX_SCALE * length + 1e-9
    assert size[1] <= cmp.VEHICLE_MAX_SCALE * width + 1e-9


def test_vehicle_axis_falls_back_to_perpendicular_to_boresight():
    pts = np.array([[0.0, 12.0, 1.0], [0.3, 12.1, 1.2], [0.1, 12.0, 1.4]])
    axis, rule = cmp.length_axis(pts[:, :2], 1.8, np.array([1.0, 0.0]))
    assert rule == "boresight" and np.allclose(axis, [1.0, 0.0])
    bs = BSPose([0.0, 0.0, 5.0], heading_deg=0.0)
    assert np.allclose(np.abs(cmp._street_axis(bs)), [1.0, 0.0])


def test_bus_behind_a_van_is_completed_to_full_height_away_from_the_camera(make_twin):
    per = _raycast(
        SITE.camera,
        [
            (1, "bus", (-6.0, 15.0, 0.0), (6.0, 17.55, 3.2)),
            (2, "van", (-8.0, 12.0, 0.0), (8.0, 14.0, 2.4)),
        ],
    )
    bus_px = per.instance_id == 1
    pts = SITE.camera.depth_to_world(per.depth_m)[bus_px]
    assert pts[:, 2].min() > 1.5  # only the bus's upper half is visible
    twin = make_twin(perception=per, site=SITE, meshing=AMODAL)
    bus = _by_class(twin, "bus")
    assert bus.mesh.method == "amodal_box"
    lo, hi = bus.mesh.vertices_m.min(axis=0), bus.mesh.vertices_m.max(axis=0)
    assert lo[2] == 0.0 and hi[2] == pytest.approx(3.2, abs=0.01)
    assert lo[1] == pytest.approx(15.0, abs=0.05)  # its near side is its visible face
    assert hi[1] == pytest.approx(15.0 + VEHICLE_SIZE_M["bus"][1], abs=0.05)
    assert hi[0] - lo[0] == pytest.approx(12.0, abs=0.3)
    # the visible mesh of the bus stops well above the ground; the box blocks a low ray
    assert bus.visible_mesh.vertices_m[:, 2].min() > 1.5
    ue = np.array([0.0, 25.0, 1.6])
    target = np.array([0.0, 16.0, 0.8])
    assert _ray_hits(bus.mesh, ue, target) < np.inf


def test_occluded_side_receives_the_missing_length():
    mask = np.zeros((10, 20), bool)
    mask[2:8, 5:9] = True
    inst = np.where(mask, 1, 0)
    inst[:, 9:12] = 2  # a nearer object on the right
    rng = np.full((10, 20), 30.0)
    rng[:, 9:12] = 10.0
    assert cmp.occluded_sides(mask, inst, rng, 1) == (False, True)
    rng[:, 9:12] = 40.0  # farther: not an occluder
    assert cmp.occluded_sides(mask, inst, rng, 1) == (False, False)
    mask[:, 0] = True  # cut by the image border on the left
    assert cmp.occluded_sides(mask, np.where(mask, 1, inst), rng, 1)[0]


def test_completion_never_encloses_the_ue_antenna(make_twin):
    # a van standing where the UE's GPS fix is: its box would hold the antenna
    per = _raycast(SITE.camera, [(1, "van", (-3.0, 11.0, 0.0), (3.0, 11.3, 2.4))])
    twin = make_twin(perception=per, site=SITE, meshing=AMODAL, ue_latlon_deg=(33.4001, -111.9))
    van = _by_class(twin, "van")
    assert van.visible_mesh is None and van.mesh.method == "grid"  # kept visible
    assert any("van_1 would enclose" in n for n in twin.info["warnings"])
    for o in twin.radio_objects(include_ue=True):
        assert not point_in_mesh(twin.ue_position_m, o.vertices_m, o.faces)


def test_completion_never_hides_a_ue_the_image_shows(make_twin):
    # a thin van slab in a nearer lane, the UE's van seen over it: the slab's completed box (its
    # seen height, the class width away from the camera) would cut the camera's ray to the UE's
    # antenna, which the image shows clear, so the slab keeps its visible mesh; without the UE
    # behind it, it is completed
    from meshtwin.geometry import segment_hits_mesh
    from meshtwin.gps import enu_to_latlon

    boxes = [
        (1, "van", (-3.0, 17.0, 0.0), (3.0, 17.3, 2.2)),
        (2, "van", (-2.0, 21.0, 0.0), (2.0, 22.8, 2.4)),
    ]
    per = _raycast(SITE.camera, boxes)
    assert np.any(per.instance_id == 2)  # the UE's van is seen
    fix = enu_to_latlon(np.array([0.0, 21.9]), *SITE.bs_latlon_deg)
    twin = make_twin(perception=per, site=SITE, meshing=AMODAL, ue_latlon_deg=tuple(fix[:2]))
    assert twin.ue_object_id == 2
    van = next(o for o in twin.objects if o.object_id == 1)
    assert van.visible_mesh is None and van.mesh.method == "grid"  # kept visible
    assert any("van_1 would hide the UE" in n for n in twin.info["warnings"])
    eye = SITE.camera.pose.position_m
    assert not segment_hits_mesh(eye, twin.ue_position_m, van.mesh.vertices_m, van.mesh.faces)
    alone = _raycast(SITE.camera, boxes[:1])
    twin = make_twin(perception=alone, site=SITE, meshing=AMODAL, ue_latlon_deg=tuple(fix[:2]))
    van = _by_class(twin, "van")
    assert van.mesh.method == "amodal_box"
    assert segment_hits_mesh(eye, twin.ue_position_m, van.mesh.vertices_m, van.mesh.faces)


# --- trees ----------------------------------------------------------------------------------


def test_tree_gets_a_trunk_from_the_ground_and_a_crown(make_twin):
    per = _raycast(
        SITE.camera,
        [
            (1, "tree", (-0.2, 20.0, 0.0), (0.2, 20.4, 3.0)),
            (2, "tree", (-2.5, 18.0, 3.0), (2.5, 23.0, 7.0)),
        ],
    )
    # one instance: trunk and crown
    inst = np.where(per.instance_id > 0, 1, 0)
    box = boxes_from_masks(inst)[1]
    per = PerceptionResult(per.depth_m, inst, (Instance(1, "tree", 1.0, box),), "range", "oracle")
    twin = make_twin(perception=per, site=SITE, meshing=AMODAL)
    tree = _by_class(twin, "tree")
    assert tree.mesh.method == "amodal_tree"
    v = tree.mesh.vertices_m
    assert v[:, 2].min() == 0.0 and v[:, 2].max() == pytest.approx(7.0, abs=0.4)
    assert np.ptp(v[:, 0]) == pytest.approx(5.0, abs=0.6)
    # the crown's centre lies behind its visible front (y = 18)
    top = v[v[:, 2] > 6.5]
    assert top[:, 1].mean() > 19.5


# --- the UE body ----------------------------------------------------------------------------


def test_ue_body_is_below_the_antenna_and_in_the_radio_scene(tiny_ds, make_twin):
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator

    twin = make_twin(sample=0, meshing=BODY)
    body = [o for o in twin.objects if o.ue_body]
    assert len(body) == 1
    body = body[0]
    ue = twin.ue_position_m
    v, f = body.mesh.vertices_m, body.mesh.faces
    assert body.class_name == "car" and not body.is_ue and body.reflector is None
    assert v[:, 2].min() == 0.0
    top = min(VEHICLE_SIZE_M["car"][2], ue[2] - cmp.UE_BODY_CLEARANCE_M)
    assert v[:, 2].max() == pytest.approx(top) and top < ue[2]
    np.testing.assert_allclose(v[:, :2].mean(axis=0), ue[:2], atol=1e-9)  # centred below it
    assert not point_in_mesh(ue, v, f)
    assert point_in_mesh([ue[0], ue[1], 0.5], v, f)
    assert body.name in {o.name for o in twin.radio_objects()}
    ids = [o.object_id for o in twin.objects]
    assert len(set(ids)) == len(ids)
    info = twin.info["completion"]["ue_body"]
    assert info["axis_rule"] == "boresight" and info["size_m"][:2] == VEHICLE_SIZE_M["car"][:2]
    sim = MeshSimulator(
        twin, tiny_ds.site.l2, tiny_ds.site.l1, MeshSimConfig.of(max_depth=1, samples_per_src=5000)
    )
    res = sim.simulate()
    assert np.all(np.isfinite(res.l2_powers)) and res.l2_powers.max() > 0


@pytest.mark.parametrize("height", [1.2, 0.4])
def test_ue_body_shrinks_or_is_skipped_for_a_low_antenna(make_twin, height):
    twin = make_twin(sample=0, meshing=MeshingConfig(ue_body=True), ue_antenna_height_m=height)
    body = [o for o in twin.objects if o.ue_body]
    notes = " | ".join(twin.info["warnings"])
    if height < cmp.UE_BODY_MIN_HEIGHT_M + cmp.UE_BODY_CLEARANCE_M:
        assert body == [] and "too low" in notes
        assert twin.info["completion"]["ue_body"] is None
    else:
        top = body[0].mesh.vertices_m[:, 2].max()
        assert top == pytest.approx(height - cmp.UE_BODY_CLEARANCE_M) and "lowered" in notes
        assert not point_in_mesh(twin.ue_position_m, body[0].mesh.vertices_m, body[0].mesh.faces)


def test_ue_body_follows_the_gps_track():
    bs = BSPose([0.0, 0.0, 5.0], heading_deg=0.0)
    track = np.array([[0.0, 20.0, 0.0], [3.0, 23.0, 0.0]])  # moving north-east
    obj, notes, details = cmp.ue_body_object(np.array([3.0, 23.0, 1.6]), 9, bs, track)
    assert details["axis_rule"] == "gps" and notes == []
    v = obj.mesh.vertices_m
    top = v[v[:, 2] == 0.0][:, :2] - [3.0, 23.0]
    along = top @ (np.array([1.0, 1.0]) / np.sqrt(2))
    assert np.ptp(along) == pytest.approx(VEHICLE_SIZE_M["car"][0])  # its length along the track
    _, _, details = cmp.ue_body_object(np.array([3.0, 23.0, 1.6]), 9, bs, track[:1])
    assert details["axis_rule"] == "boresight"


# --- defaults and exports -------------------------------------------------------------------


def test_visible_is_todays_twin(make_twin):
    default = make_twin(sample=1)
    explicit = make_twin(sample=1, meshing=MeshingConfig(completion="visible", ue_body=False))
    amodal = make_twin(sample=1, meshing=BODY)
    assert "completion" not in default.info
    assert [o.name for o in default.objects] == [o.name for o in explicit.objects]
    for a, b in zip(default.objects, explicit.objects, strict=True):
        assert a.visible_mesh is None and not a.ue_body
        assert a.mesh.method in ("grid", "cylinder", "box", "grid+solid")
        np.testing.assert_array_equal(a.mesh.vertices_m, b.mesh.vertices_m)
        np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    # the amodal twin keeps exactly the visible meshes alongside
    by_name = {o.name: o for o in amodal.objects}
    for a in default.objects:
        c = by_name[a.name]
        kept = c.visible_mesh if c.visible_mesh is not None else c.mesh
        np.testing.assert_array_equal(kept.vertices_m, a.mesh.vertices_m)
    with pytest.raises(ValueError, match="completion"):
        MeshingConfig(completion="full")


def test_save_load_round_trip_keeps_completed_objects_and_the_ue_body(make_twin, tmp_path):
    from meshtwin._sionna import import_sionna_rt

    twin = make_twin(sample=1, meshing=BODY)
    saved = twin.save(tmp_path / "twin")
    back = DigitalTwin.load(saved)
    assert [o.name for o in back.objects] == [o.name for o in twin.objects]
    for a, b in zip(twin.objects, back.objects, strict=True):
        assert (a.ue_body, a.is_ue, a.class_name, a.object_id) == (
            b.ue_body,
            b.is_ue,
            b.class_name,
            b.object_id,
        )
        assert a.points_m.shape == b.points_m.shape
        for ma, mb in ((a.mesh, b.mesh), (a.visible_mesh, b.visible_mesh)):
            assert (ma is None) == (mb is None)
            if ma is not None:
                assert ma.method == mb.method
                np.testing.assert_allclose(ma.vertices_m, mb.vertices_m, atol=1e-5)
                np.testing.assert_array_equal(ma.faces, mb.faces)
    assert back.info["completion"]["ue_body"]["name"] == cmp.UE_BODY_NAME
    d = json.loads((saved / "twin.json").read_text())
    entry = next(o for o in d["objects"] if o["ue_body"])
    assert entry["mesh"]["method"] == "ue_body" and entry["num_points"] == 0
    assert any(o["visible_mesh"] for o in d["objects"])
    assert cmp.UE_BODY_NAME in trimesh.load(saved / "twin.glb").graph.nodes_geometry
    scene = import_sionna_rt().load_scene(str(saved / "sionna" / "scene.xml"), merge_shapes=False)
    assert cmp.UE_BODY_NAME in scene.objects
    assert {o.name for o in back.radio_objects()} == {o.name for o in twin.radio_objects()}
    assert dataclasses.asdict(MeshingConfig(**d["info"]["mesh_config"])) == d["info"]["mesh_config"]


def test_the_ue_direction_is_the_middle_of_its_image_extent():
    """Depth noise moves points along their pixel rays: the direction must not move with them,
    and a car seen obliquely (more points on its near end) must not pull it to that end."""
    from meshtwin.reconstruct.ue_identify import ue_on_camera_ray

    eye = np.zeros(3)
    rng = np.random.default_rng(0)
    # a car whose ends are at azimuths -4 and +4 deg, 20 m away; most points near the +4 end
    az = np.radians(np.concatenate([np.linspace(-4, 4, 200), np.linspace(2, 4, 400)]))
    for scale in (1.0, 1.3):  # the same pixels at other depths
        r = 20.0 * scale * (1 + 0.05 * rng.standard_normal(az.size))
        pts = np.stack([r * np.cos(az), r * np.sin(az), np.ones_like(az)], axis=1)
        ue = ue_on_camera_ray(pts, np.array([20.0, 3.0, 1.6]), eye)
        assert abs(np.degrees(np.arctan2(ue[1], ue[0]))) < 0.2
        assert np.hypot(ue[0], ue[1]) == pytest.approx(np.hypot(20.0, 3.0))
        assert ue[2] == 1.6
