"""World variety: vehicle sizes drawn per vehicle, streets at an angle, the UE antenna's mount."""

import itertools
import json

import numpy as np
import pytest

from meshtwin.camera import BSPose, rotation_bs_to_world
from meshtwin.gps import latlon_to_enu
from meshtwin.synth import fingerprint as fp
from meshtwin.synth import generate as gen
from meshtwin.synth.scenario import ScenarioError, scenario_from_dict
from meshtwin.synth.traffic import dynamic_pool, pass_plans, placements, ue_antennas
from meshtwin.synth.vehicles import (
    FIXED_SIZE_M,
    SIZE_RANGES_M,
    drawn_shape,
    fixed_shape,
    vehicle_shape,
)
from meshtwin.synth.world import build_static_world, site_to_world

from .conftest import EMPTY, TINY

ALL_KINDS = {"car": 1.0, "van": 1.0, "bus": 1.0, "truck": 1.0}


def _scenario(world=None, traffic=None, ue=None, **top):
    d = json.loads(json.dumps(TINY))
    d["world"].update(world or {})
    d["traffic"].update(traffic or {})
    d["ue"].update(ue or {})
    d.update(top)
    return scenario_from_dict(d)


def _drawn(traffic=None, ue=None, **changes):
    """TINY with drawn sizes, every kind, up to 6 vehicles, the antenna 0.1 m above the roof."""
    traffic = {
        "vehicle_sizes": "drawn",
        "vehicles_per_pass": [1, 6],
        "kind_weights": ALL_KINDS,
        **(traffic or {}),
    }
    return _scenario(traffic=traffic, ue={"antenna_above_roof_m": 0.1, **(ue or {})}, **changes)


def _in_range(size, kind):
    return all(lo <= v <= hi for v, (lo, hi) in zip(size, SIZE_RANGES_M[kind], strict=True))


def test_drawn_dimensions_differ_between_vehicles_and_stay_in_their_ranges():
    s = _drawn(world={"num_parked_cars": 6})
    pool = [p for p in dynamic_pool(s) if p.shape is not None]
    for kind in ALL_KINDS:
        sizes = [p.shape.size_m for p in pool if p.class_name == kind]
        assert len(sizes) >= 6 and len(set(sizes)) == len(sizes), kind  # every one its own
        assert all(_in_range(size, kind) for size in sizes), (kind, sizes)
    for p in pool:  # the mesh is the size it claims: length along y, width across, height up
        hi = p.vertices_site_m.max(axis=0)
        lo = p.vertices_site_m.min(axis=0)
        np.testing.assert_allclose(
            [hi[1] - lo[1], hi[0] - lo[0], hi[2]], p.shape.size_m, rtol=0, atol=1e-9
        )
    parked = build_static_world(s).vehicle_sizes_m
    assert len(parked) == 6 and len(set(parked.values())) == 6
    assert all(_in_range(size, "car") for size in parked.values())
    # many draws: the ranges hold everywhere, and the spread covers most of them
    rng = np.random.default_rng(0)
    for kind, ranges in SIZE_RANGES_M.items():
        sizes = np.array([drawn_shape(kind, rng).size_m for _ in range(300)])
        assert all(_in_range(size, kind) for size in sizes), kind
        span = np.array([hi - lo for lo, hi in ranges])
        assert np.all(np.ptp(sizes, axis=0) > 0.8 * span), kind


def test_the_same_seed_gives_the_same_pool_and_another_seed_another():
    a, b = dynamic_pool(_drawn()), dynamic_pool(_drawn())
    for p, q in zip(a, b, strict=True):
        assert p.name == q.name and p.shape == q.shape
        np.testing.assert_array_equal(p.vertices_site_m, q.vertices_site_m)
    c = dynamic_pool(_drawn(seed=8))
    assert [p.shape.size_m for p in a if p.shape] != [p.shape.size_m for p in c if p.shape]
    # a vehicle's shape depends on its own name only, not on the pool around it
    small = dynamic_pool(_drawn(traffic={"vehicles_per_pass": [1, 2]}))
    assert {p.name: p.shape for p in small} == {
        p.name: p.shape for p in a if p.name in {q.name for q in small}
    }
    assert vehicle_shape("car", "drawn", 7, "car_0") == next(
        p.shape for p in a if p.name == "car_0"
    )


def test_a_car_cabin_is_narrower_and_shorter_than_its_body_and_a_truck_cab_than_its_box():
    rng = np.random.default_rng(1)
    for _ in range(200):
        car = drawn_shape("car", rng)
        (body_ext, _), (cabin_ext, cabin_c) = car.parts
        assert cabin_ext[0] < body_ext[0] and cabin_ext[1] < body_ext[1]
        # the cabin lies inside the body's footprint, its top is the car's height
        assert abs(cabin_c[1]) + cabin_ext[1] / 2 < body_ext[1] / 2
        assert cabin_c[2] + cabin_ext[2] == pytest.approx(car.height_m)
        assert car.roof_centre_m == (0.0, cabin_c[1], car.height_m)
        truck = drawn_shape("truck", rng)
        (cab_ext, cab_c), (box_ext, box_c) = truck.parts
        assert cab_ext[0] < box_ext[0]
        assert cab_c[2] + cab_ext[2] < box_c[2] + box_ext[2]
        assert cab_c[1] - cab_ext[1] / 2 > box_c[1] + box_ext[1] / 2  # a gap between them
    # cabins vary in length and position
    cabins = [drawn_shape("car", rng).parts[1] for _ in range(50)]
    assert np.ptp([c[0][1] for c in cabins]) > 0.5 and np.ptp([c[1][1] for c in cabins]) > 0.2


def test_fixed_sizes_are_the_first_releases_boxes():
    pool = dynamic_pool(_scenario(traffic={"vehicles_per_pass": [1, 3], "kind_weights": ALL_KINDS}))
    for p in pool:
        if p.shape is not None:
            assert p.shape == fixed_shape(p.class_name)
            w, length, h = FIXED_SIZE_M[p.class_name]
            assert p.shape.size_m == (length, w, h)


def test_parked_cars_of_drawn_sizes_keep_their_gaps():
    s = _drawn(world={"num_parked_cars": 8, "street_length_m": 80.0})
    w = build_static_world(s)
    cars = [o for o in w.objects if o.name.startswith("parked_car_")]
    frame = rotation_bs_to_world(w.street_heading_deg)
    spans = sorted(
        ((o.vertices_m @ frame)[:, 1].min(), (o.vertices_m @ frame)[:, 1].max()) for o in cars
    )
    assert all(b[0] - a[1] > 0.5 for a, b in itertools.pairwise(spans))
    with pytest.raises(ScenarioError, match=r"world\.num_parked_cars"):
        build_static_world(_drawn(world={"num_parked_cars": 40, "street_length_m": 80.0}))


@pytest.mark.parametrize("angle", [70.0, 90.0, 112.0])
def test_the_street_angle_turns_lanes_and_objects(angle):
    s = _scenario(
        world={"street_angle_deg": angle}, ue={"azimuth_range_deg": [-40.0, 30.0]}, num_samples=400
    )
    w = build_static_world(s)
    pool = dynamic_pool(s)
    plans = pass_plans(s, w, pool)
    to_site = rotation_bs_to_world(s.bs.heading_deg)  # columns: site axes in ENU
    plan = plans[0]
    ue = np.array(
        [
            next(p.base_centre_m for p in placements(s, w, pool, plans, i)[0] if p.name == "ue")
            for i in range(plan.start, plan.start + plan.count)
        ]
    )
    site = ue @ to_site  # ENU -> site frame (x boresight, y left)
    direction = site[-1, :2] - site[0, :2]
    direction /= np.linalg.norm(direction)
    sign = w.lane_directions[plan.ue_lane]
    street_axis = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    np.testing.assert_allclose(direction, sign * street_axis, atol=1e-9)
    # the angle the lane's direction makes with the boresight (the UE drives to the left)
    assert np.degrees(np.arccos(sign * direction[0])) == pytest.approx(angle, abs=1e-6)
    # the lane lies at its distance from the BS, measured across the street
    normal = np.array([np.sin(np.radians(angle)), -np.cos(np.radians(angle))])
    np.testing.assert_allclose(site[:, :2] @ normal, w.lanes_m[plan.ue_lane], atol=1e-9)
    # its pass still spans the azimuth range, in the camera's view
    az = BSPose([0.0, 0.0, s.bs.height_m], s.bs.heading_deg).azimuth_deg(ue)
    step_deg = np.degrees(s.ue.speed_mps[0] / s.ue.sample_rate_hz / w.lanes_m[plan.ue_lane])
    assert -40.0 - 1e-9 <= min(az) and max(az) <= 30.0 + 1e-9
    assert np.ptp(az) > 70.0 - step_deg  # one end exactly, the other within a step
    # static objects turn alike: the far sidewalk's long side runs along the street axis
    walk = next(o for o in w.objects if o.name == "sidewalk_far").vertices_m @ to_site
    axis = np.linalg.svd(walk[:, :2] - walk[:, :2].mean(axis=0))[2][0]
    assert abs(axis @ street_axis) == pytest.approx(1.0, abs=1e-9)
    # and the objects' frame is the street frame: the lanes' direction in ENU
    expected = site_to_world(np.array([0.0, 1.0, 0.0]), w.street_heading_deg)
    np.testing.assert_allclose(to_site.T @ expected, [*street_axis, 0.0], atol=1e-12)


def test_a_street_at_90_deg_is_the_first_releases_layout():
    a = build_static_world(scenario_from_dict(TINY))
    b = build_static_world(_scenario(world={"street_angle_deg": 90.0}))
    for p, q in zip(a.objects, b.objects, strict=True):
        np.testing.assert_array_equal(p.vertices_m, q.vertices_m)
    assert a.street_heading_deg == a.heading_deg


def test_the_antenna_offset_moves_the_antenna_but_not_the_gps_antenna():
    kw = {"num_samples": 150, "world": {"street_angle_deg": 80.0}}
    still = _drawn(**kw)
    moved = _drawn(ue={"antenna_offset_m": [0.6, 0.4]}, **kw)
    offsets = []
    for s in (still, moved):
        w = build_static_world(s)
        pool = dynamic_pool(s)
        plans = pass_plans(s, w, pool)
        out = []
        for plan in plans:
            place, _ = placements(s, w, pool, plans, plan.start)
            out.append(ue_antennas(s, w, pool, plan, place))
        offsets.append((plans, w, pool, out))
    (plans0, _, pool, still_out), (plans1, w, _, moved_out) = offsets
    ue = next(p for p in pool if p.name == "ue")
    axis = site_to_world(np.array([0.0, 1.0, 0.0]), w.street_heading_deg)
    across = site_to_world(np.array([1.0, 0.0, 0.0]), w.street_heading_deg)
    seen = []
    for plan, (a0, g0), (a1, g1) in zip(plans1, still_out, moved_out, strict=True):
        np.testing.assert_array_equal(g0, g1)  # the GPS antenna (the fix's mean) stays
        np.testing.assert_array_equal(a0, g0)  # without a spread: the antenna at the roof centre
        along, side = plan.ue_antenna_offset_m
        assert abs(along) <= 0.6 and abs(side) <= 0.4
        np.testing.assert_allclose(a1 - g1, along * axis + side * across, atol=1e-12)
        seen.append((along, side))
        # the antenna stands 0.1 m above the drawn car's roof
        assert a1[2] == pytest.approx(ue.shape.height_m + 0.1)
    assert len(set(seen)) == len(seen) > 3  # drawn per pass
    assert [p.movers for p in plans0] == [p.movers for p in plans1]  # the traffic is unchanged


def test_the_antenna_follows_the_drawn_car_height():
    heights = set()
    for seed in range(4):
        s = _drawn(seed=seed)
        w, pool = build_static_world(s), dynamic_pool(s)
        plans = pass_plans(s, w, pool)
        antenna, _ = ue_antennas(s, w, pool, plans[0], placements(s, w, pool, plans, 0)[0])
        car = next(p for p in pool if p.name == "ue").shape
        assert antenna[2] == pytest.approx(car.height_m + 0.1)
        heights.add(round(antenna[2], 6))
    assert len(heights) == 4


def test_a_sample_is_traced_from_the_true_antenna_and_fixed_at_the_gps_antenna():
    d = json.loads(json.dumps(EMPTY))
    d["num_samples"] = 2
    d["image"] = {"width_px": 64, "height_px": 36}
    d["world"]["street_angle_deg"] = 75.0
    d["traffic"]["vehicle_sizes"] = "drawn"
    d["ue"].update(antenna_above_roof_m=0.1, antenna_offset_m=[0.8, 0.6], gps_noise_m=0.0)
    s = scenario_from_dict(d)
    r = gen.simulate_sample(s, 1)
    ctx = gen._context(s)
    place, _ = placements(s, ctx.world, ctx.pool, ctx.plans, 1)
    antenna, gps = ue_antennas(s, ctx.world, ctx.pool, ctx.plans[0], place)
    np.testing.assert_array_equal(r.ue_position_m, antenna)
    np.testing.assert_array_equal(r.ue_gps_antenna_m, gps)
    assert np.linalg.norm(antenna[:2] - gps[:2]) > 0.05
    fix = latlon_to_enu(*r.ue_latlon_deg, s.bs.latitude_deg, s.bs.longitude_deg)
    np.testing.assert_allclose(np.asarray(fix)[:2], gps[:2], atol=1e-6)  # no noise: the fix
    bs = BSPose([0.0, 0.0, s.bs.height_m], s.bs.heading_deg)
    los = r.paths.is_los
    assert r.paths.azimuth_deg[los][0] == pytest.approx(bs.azimuth_deg(antenna[None])[0], abs=0.01)
    # the object list records the UE car's true size and the street's yaw
    entry = next(o for o in r.objects if o["is_ue"])
    assert entry["size_m"] == list(ctx.pool[0].shape.size_m)
    assert entry["yaw_deg"] == pytest.approx(90.0 - ctx.world.street_heading_deg)


def test_the_tiny_dataset_records_sizes_and_the_gps_antenna(tiny_dataset):
    meta = json.loads((tiny_dataset / "ground_truth" / "sample_1" / "sample.json").read_text())
    assert meta["ue_gps_antenna_m"][:2] == meta["ue_position_m"][:2]  # no offset: one point
    cars = [o for o in meta["objects"] if o["class"] == "car"]
    assert cars and all(o["size_m"] == [4.4, 1.8, 1.5] for o in cars)  # fixed boxes


@pytest.mark.parametrize(
    ("section", "change", "match"),
    [
        ("world", {"street_angle_deg": 30.0}, r"world\.street_angle_deg: expected a value in"),
        ("world", {"street_angle_deg": "oblique"}, r"world\.street_angle_deg: expected a number"),
        ("traffic", {"vehicle_sizes": "huge"}, r"traffic\.vehicle_sizes: expected one of"),
        ("ue", {"antenna_offset_m": [2.0, 0.0]}, r"ue\.antenna_offset_m\[0\] \(along, m\)"),
        ("ue", {"antenna_offset_m": [0.1, -0.1]}, r"ue\.antenna_offset_m\[1\] \(across, m\)"),
        ("ue", {"antenna_offset_m": 0.3}, r"ue\.antenna_offset_m: expected a list"),
        ("ue", {"antenna_above_roof_m": 3.0}, r"ue\.antenna_above_roof_m: expected a value in"),
        # a drawn car may be taller than the fixed antenna height
        ("traffic", {"vehicle_sizes": "drawn"}, r"ue\.antenna_height_m: 1\.6 m is inside"),
    ],
)
def test_bad_variety_keys_name_the_key(section, change, match):
    d = json.loads(json.dumps(TINY))
    d[section].update(change)
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(d, source="bad.json")


def test_a_street_angle_that_turns_the_pass_out_of_range_names_the_key():
    with pytest.raises(ScenarioError, match=r"world\.street_angle_deg: 50\.0 deg turns"):
        _scenario(world={"street_angle_deg": 50.0}, ue={"max_azimuth_deg": 60.0})
    with pytest.raises(ScenarioError, match=r"world\.street_length_m: the UE's pass"):
        s = _scenario(world={"street_angle_deg": 55.0, "street_length_m": 30.0})
        pass_plans(s, build_static_world(s), dynamic_pool(s))


def test_the_fingerprint_records_the_new_keys_only_off_their_old_values(tmp_path):
    old = fp.fingerprint(scenario_from_dict(TINY))
    assert "vehicle_sizes" not in old["traffic"] and "street_angle_deg" not in old["world"]
    assert "antenna_offset_m" not in old["ue"] and "antenna_above_roof_m" not in old["ue"]
    assert fp.fingerprint(_scenario(world={"street_angle_deg": 90.0})) == old
    new = fp.fingerprint(_drawn(world={"street_angle_deg": 80.0}))
    assert new["traffic"]["vehicle_sizes"] == "drawn" and new["world"]["street_angle_deg"] == 80.0
    # a folder generated under the old settings is refused for the new ones, naming them
    fp.record(tmp_path, scenario_from_dict(TINY))
    fp.check_folder(tmp_path, _scenario(world={"street_angle_deg": 90.0}))  # same samples: resumes
    with pytest.raises(ValueError, match=r"traffic\.vehicle_sizes None \(now 'drawn'\)"):
        fp.check_folder(tmp_path, _drawn())
