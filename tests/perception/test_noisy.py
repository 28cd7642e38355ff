"""The ``noisy`` perception backend: each effect in isolation, the presets, determinism, the
renumbering of its instances, errors.

The backend renumbers its instances ``1..n`` in a random order, as a segmenter does, so the
effects are checked on its output matched back to the clean instances by mask overlap
(:func:`_matched_to`), never by id."""

from __future__ import annotations

import dataclasses
import itertools
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from meshtwin.classes import CLASS_IDS, CLASSES
from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult, boxes_from_masks
from meshtwin.perception.noisy import (
    CONFUSABLE,
    PRESETS,
    NoiseConfig,
    degrade,
    noisy_perception,
    preset,
)
from meshtwin.perception.oracle import oracle_perception

H, W = 120, 200
BUILDING, CAR, POLE, PERSON = 1, 2, 3, 4
BUILDING_DEPTH, CAR_DEPTH, POLE_DEPTH, PERSON_DEPTH = 40.0, 12.0, 15.0, 14.0
# Regions (rows, cols) as slices.
SKY_ROWS = slice(0, 30)
BUILDING_RC = (slice(10, 60), slice(120, 190))
CAR_RC = (slice(70, 96), slice(40, 91))
POLE_RC = (slice(20, 86), slice(100, 104))  # 4 px wide: against the sky, then the ground
PERSON_RC = (slice(80, 92), slice(150, 156))  # 72 px: a "small" instance


def _scene_arrays() -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
    depth = np.full((H, W), np.inf, dtype=np.float32)
    rows = np.arange(30, H)
    # Ground ramp: 80 m at the horizon row down to 6 m at the bottom.
    depth[30:, :] = np.interp(rows, [30, H - 1], [80.0, 6.0])[:, None]
    inst = np.zeros((H, W), dtype=np.int32)
    for k, rc, d in (
        (BUILDING, BUILDING_RC, BUILDING_DEPTH),
        (POLE, POLE_RC, POLE_DEPTH),
        (CAR, CAR_RC, CAR_DEPTH),
        (PERSON, PERSON_RC, PERSON_DEPTH),
    ):
        depth[rc] = d
        inst[rc] = k
    classes = {BUILDING: "building", CAR: "car", POLE: "pole", PERSON: "person"}
    return depth, inst, classes


def _result(depth, inst, classes, backend="oracle") -> PerceptionResult:
    boxes = boxes_from_masks(inst)
    instances = tuple(Instance(k, classes[k], 1.0, boxes[k]) for k in sorted(boxes))
    return PerceptionResult(depth, inst, instances, "range", backend)


@pytest.fixture(scope="module")
def scene() -> PerceptionResult:
    return _result(*_scene_arrays())


def _log_ratio(out: PerceptionResult, clean: PerceptionResult) -> np.ndarray:
    finite = np.isfinite(clean.depth_m)
    assert np.array_equal(np.isfinite(out.depth_m), finite)
    return np.log(out.depth_m[finite].astype(np.float64) / clean.depth_m[finite])


def _matched_to(out: PerceptionResult, clean: PerceptionResult) -> PerceptionResult:
    """``out`` with each instance renumbered to the clean instance its mask overlaps most.

    Instances on no clean instance's pixels (spurious ones) get the ids above the largest clean
    id, in the order of their output ids; instances that hold no pixel keep no id (dropped
    here). Two output instances on the same clean one fail the test.
    """
    top = max((i.instance_id for i in clean.instances), default=0)
    new_ids, spurious = {}, top
    for inst in out.instances:
        mask = out.instance_id == inst.instance_id
        if not mask.any():
            continue
        under = np.bincount(clean.instance_id[mask], minlength=top + 1)
        under[0] = 0
        if under.any():
            new_ids[inst.instance_id] = int(under.argmax())
        else:
            spurious += 1
            new_ids[inst.instance_id] = spurious
    assert len(set(new_ids.values())) == len(new_ids), new_ids
    lut = np.zeros(int(out.instance_id.max(initial=0)) + 1, dtype=np.int32)
    for k, v in new_ids.items():
        lut[k] = v
    instances = sorted(
        (
            dataclasses.replace(i, instance_id=new_ids[i.instance_id])
            for i in out.instances
            if i.instance_id in new_ids
        ),
        key=lambda i: i.instance_id,
    )
    return PerceptionResult(
        out.depth_m, lut[out.instance_id], tuple(instances), out.depth_kind, out.backend
    )


def _check_invariants(out: PerceptionResult, clean: PerceptionResult) -> None:
    assert out.depth_m.dtype == np.float32
    assert out.instance_id.dtype == np.int32
    assert out.depth_m.shape == clean.depth_m.shape
    assert not np.isnan(out.depth_m).any()
    finite = np.isfinite(out.depth_m)
    assert (out.depth_m[finite] > 0).all()
    assert (out.depth_m[~finite] == np.inf).all()
    boxes = boxes_from_masks(out.instance_id)
    ids = {i.instance_id for i in out.instances}
    assert set(boxes) == ids  # no instance left with an empty mask (none was empty here)
    assert sorted(ids) == list(range(1, len(ids) + 1))  # renumbered 1..n
    assert [i.instance_id for i in out.instances] == sorted(ids)
    for inst in out.instances:
        assert inst.box_xyxy_px == boxes[inst.instance_id]
        assert inst.class_name in CLASS_IDS and inst.class_name not in ("none", "ground")
        assert 0.0 <= inst.score <= 1.0
    assert out.backend.startswith("noisy:")


# ------------------------------------------------------------------------------------------
# Clean, determinism


def test_clean_is_identity_up_to_the_renumbering(scene):
    out = degrade(scene, "clean", seed=3)
    assert np.array_equal(out.depth_m, scene.depth_m)
    matched = _matched_to(out, scene)
    assert np.array_equal(matched.instance_id, scene.instance_id)
    assert matched.instances == scene.instances
    _check_invariants(out, scene)
    assert out.backend == "noisy:clean"
    assert out.depth_kind == "range"
    # Also for an all-zero custom-built config, which equals the clean preset.
    assert degrade(scene, NoiseConfig(), seed=0).backend == "noisy:clean"


def test_same_seed_same_output_different_seed_differs(scene):
    a = degrade(scene, "harsh", seed=11)
    b = degrade(scene, "harsh", seed=11)
    c = degrade(scene, "harsh", seed=12)
    assert np.array_equal(a.depth_m, b.depth_m)
    assert np.array_equal(a.instance_id, b.instance_id)
    assert a.instances == b.instances
    assert not np.array_equal(a.depth_m, c.depth_m)
    assert a.backend == "noisy:harsh"


def _id_map(out: PerceptionResult, clean: PerceptionResult) -> dict[int, int]:
    """Clean id -> the output id of the instance on its pixels (matched by mask overlap)."""
    matched = _matched_to(out, clean)
    return {
        int(t): int(o)
        for t, o in zip(matched.instance_id.ravel(), out.instance_id.ravel(), strict=True)
        if t > 0
    }


def test_ids_are_renumbered_in_a_random_order(scene):
    """No true id leaks: the ids are 1..n in an order drawn per seed, unrelated between seeds
    (frames), and the same seed gives the same ids."""
    true_ids = [i.instance_id for i in scene.instances]
    maps = [_id_map(degrade(scene, "clean", seed), scene) for seed in range(400)]
    for m in maps:
        assert sorted(m) == true_ids and sorted(m.values()) == [1, 2, 3, 4]
    kept_true = np.mean([m[k] == k for m in maps for k in true_ids])
    assert 0.18 < kept_true < 0.32  # chance: 1/4 (with the ground truth's ids it was 1)
    orders = [tuple(m[k] for k in true_ids) for m in maps]
    assert len(set(orders)) == 24  # every order of 4 ids occurs
    assert np.mean([a == b for a, b in itertools.pairwise(orders)]) < 0.1
    # each object gets each id about equally often: nothing ties an id to an object
    for k in true_ids:
        share = np.bincount([m[k] for m in maps], minlength=5)[1:] / len(maps)
        assert np.all((share > 0.17) & (share < 0.33)), (k, share)
    assert _id_map(degrade(scene, "mild", 7), scene) == _id_map(degrade(scene, "mild", 7), scene)


def test_renumbering_draws_from_its_own_stream(scene):
    """The order of the ids does not depend on the other effects' draws (the same seed and the
    same instances give the same ids), nor do the other effects on the renumbering."""
    for seed in range(20):
        plain = _id_map(degrade(scene, "clean", seed), scene)
        scored = degrade(scene, NoiseConfig(score_noise=0.5, depth_noise_rel=0.02), seed)
        assert _id_map(scored, scene) == plain
        ref = _matched_to(degrade(scene, NoiseConfig(score_noise=0.5), seed), scene)
        assert _matched_to(scored, scene).instances == ref.instances


def test_backend_names(scene):
    assert degrade(scene, PRESETS["mild"], 0).backend == "noisy:mild"
    assert degrade(scene, NoiseConfig(depth_noise_rel=0.01), 0).backend == "noisy:custom"


def test_effects_draw_from_independent_streams(scene):
    """Switching mask effects on does not change the depth noise of the same seed."""
    depth_only = NoiseConfig(depth_noise_rel=0.02, depth_scale_std=0.05)
    both = dataclasses.replace(depth_only, miss_prob=0.5, spurious_per_image=3, score_noise=0.5)
    assert np.array_equal(degrade(scene, depth_only, 5).depth_m, degrade(scene, both, 5).depth_m)


# ------------------------------------------------------------------------------------------
# Depth effects


def test_global_scale_spread_matches_std(scene):
    std = 0.05
    cfg = NoiseConfig(depth_scale_std=std)
    logs = []
    for seed in range(300):
        lr = _log_ratio(degrade(scene, cfg, seed), scene)
        # One factor for the whole image.
        assert np.ptp(lr) < 1e-5
        logs.append(np.median(lr))
    logs = np.array(logs)
    assert abs(logs.mean()) < 0.01
    assert 0.85 * std < logs.std() < 1.15 * std


def test_global_shift_spread_matches_std(scene):
    std = 0.5
    cfg = NoiseConfig(depth_shift_std_m=std)
    finite = np.isfinite(scene.depth_m)
    shifts = []
    for seed in range(300):
        out = degrade(scene, cfg, seed)
        diff = out.depth_m[finite].astype(np.float64) - scene.depth_m[finite]
        assert np.ptp(diff) < 1e-4  # one shift for the whole image
        shifts.append(np.median(diff))
    assert 0.85 * std < np.std(shifts) < 1.15 * std


@pytest.mark.parametrize("rel", [0.005, 0.02])
def test_iid_noise_std(scene, rel):
    out = degrade(scene, NoiseConfig(depth_noise_rel=rel), seed=1)
    lr = _log_ratio(out, scene)
    assert 0.95 * rel < lr.std() < 1.05 * rel
    assert abs(lr.mean()) < 0.1 * rel
    # Independent between neighbours: horizontal differences have std sqrt(2) * rel.
    diff = np.diff(np.log(out.depth_m[40:, :] / scene.depth_m[40:, :]), axis=1)
    assert 0.9 * np.sqrt(2) * rel < diff.std() < 1.1 * np.sqrt(2) * rel
    _check_invariants(out, scene)


def test_lowfreq_field_is_smooth_with_configured_std(scene):
    rel = 0.03
    finite = np.isfinite(scene.depth_m)
    for seed in range(5):
        out = degrade(scene, NoiseConfig(lowfreq_rel=rel, lowfreq_scale_px=40.0), seed)
        assert np.array_equal(np.isfinite(out.depth_m), finite)  # sky stays sky
        field = np.zeros((H, W))
        field[finite] = np.log(out.depth_m[finite].astype(np.float64) / scene.depth_m[finite])
        assert 0.7 * rel < field[finite].std() < 1.3 * rel  # unit std over the image
        # Smooth: neighbouring pixels differ by a small fraction of the field's spread.
        step = np.abs(np.diff(field[40:, :], axis=1))
        assert step.max() < 0.2 * rel
        assert step.mean() < 0.05 * field[finite].std()


def test_edge_blur_makes_flying_pixels_only_at_edges(scene):
    out = degrade(scene, NoiseConfig(edge_blur_px=1.5), seed=0)
    d = out.depth_m
    _check_invariants(out, scene)
    # Building's left edge against the sky (rows 10..29, column 120): intermediate depths.
    edge = d[12:28, 117:123]
    between = np.isfinite(edge) & (edge > 1.2 * BUILDING_DEPTH) & (edge < 250.0)
    assert between.any(axis=1).all()
    # Car's left edge against the ground: depths between the car's and the ground's.
    row = 80
    ground = scene.depth_m[row, 10]
    assert ground > 1.5 * CAR_DEPTH
    car_edge = d[row, 37:44]
    assert ((car_edge > 1.05 * CAR_DEPTH) & (car_edge < 0.95 * ground)).any()
    # Far inside regions nothing changes (beyond ~4 sigma of any edge).
    np.testing.assert_allclose(d[30:40, 145:165], BUILDING_DEPTH, rtol=1e-4)
    np.testing.assert_allclose(d[78:88, 55:75], CAR_DEPTH, rtol=1e-4)
    assert np.isinf(d[0:5, 0:90]).all()  # sky far from any object stays sky
    # The thin pole's depth is ruined near the sky: it is pulled well beyond its depth.
    assert (d[25, 100:104] > 1.3 * POLE_DEPTH).all()


def test_unknown_input_depth_becomes_inf_never_nan(scene):
    depth = scene.depth_m.copy()
    depth[100, 5] = np.nan
    depth[101, 5] = -1.0
    depth[102, 5] = 0.0
    bad = dataclasses.replace(scene, depth_m=depth)
    for name in ("clean", "mild", "harsh"):
        out = degrade(bad, name, seed=0)
        assert not np.isnan(out.depth_m).any()
    clean = degrade(bad, "clean", seed=0).depth_m
    assert np.isinf(clean[100:103, 5]).all()


# ------------------------------------------------------------------------------------------
# Mask effects


@pytest.mark.parametrize("radius", [1, 2, 3])
def test_bleed_grows_mask_by_radius(scene, radius):
    raw = degrade(scene, NoiseConfig(mask_bleed_px=radius), seed=0)
    out = _matched_to(raw, scene)
    car_old = scene.instance_id == CAR
    car_new = out.instance_id == CAR
    # Surrounded by ground (id 0): the mask becomes every pixel within `radius` of it.
    expected = ndimage.distance_transform_edt(~car_old) <= radius
    assert np.array_equal(car_new, expected)
    u0, v0, u1, v1 = scene.instance(CAR).box_xyxy_px
    assert out.instance(CAR).box_xyxy_px == (u0 - radius, v0 - radius, u1 + radius, v1 + radius)
    assert np.array_equal(out.depth_m, scene.depth_m)  # depth untouched
    _check_invariants(raw, scene)


def test_bleed_respects_occlusion_priority():
    """The nearer object bleeds over the farther one, never the other way round."""
    depth = np.full((40, 60), 50.0, dtype=np.float32)
    inst = np.zeros((40, 60), dtype=np.int32)
    inst[5:35, 10:50] = 1  # far building
    depth[5:35, 10:50] = 30.0
    inst[15:25, 25:35] = 2  # near car in front of it
    depth[15:25, 25:35] = 8.0
    clean = _result(depth, inst, {1: "building", 2: "car"})
    out = _matched_to(degrade(clean, NoiseConfig(mask_bleed_px=2), seed=0), clean)
    car_old = inst == 2
    expected_car = ndimage.distance_transform_edt(~car_old) <= 2
    assert np.array_equal(out.instance_id == 2, expected_car)
    # The building grows into the background only.
    building_new = out.instance_id == 1
    expected_building = (ndimage.distance_transform_edt(inst != 1) <= 2) & ~expected_car
    assert np.array_equal(building_new, expected_building)


@pytest.mark.parametrize("radius", [1, 2])
def test_erosion_shrinks_mask(scene, radius):
    raw = degrade(scene, NoiseConfig(mask_erosion_px=radius), seed=0)
    out = _matched_to(raw, scene)
    u0, v0, u1, v1 = scene.instance(CAR).box_xyxy_px
    assert out.instance(CAR).box_xyxy_px == (u0 + radius, v0 + radius, u1 - radius, v1 - radius)
    car_new = out.instance_id == CAR
    assert car_new.sum() == (26 - 2 * radius) * (51 - 2 * radius)
    assert not (car_new & (scene.instance_id != CAR)).any()
    # The 4-px pole is 2 px wide after 1 px of erosion and gone after 2 px.
    pole_new = out.instance_id == POLE
    if radius == 1:
        assert pole_new.sum(axis=1).max() == 2
    else:
        assert not pole_new.any()
        assert POLE not in {i.instance_id for i in out.instances}
        assert len(raw.instances) == len(scene.instances) - 1
    _check_invariants(raw, scene)


def test_erosion_ignores_image_border():
    inst = np.zeros((20, 30), dtype=np.int32)
    inst[:, :10] = 1  # touches the top, bottom and left borders
    clean = _result(np.full((20, 30), 10.0, np.float32), inst, {1: "building"})
    out = degrade(clean, NoiseConfig(mask_erosion_px=2), seed=0)
    assert out.instance(1).box_xyxy_px == (0.0, 0.0, 8.0, 20.0)


def test_miss_prob_one_drops_everything(scene):
    out = degrade(scene, NoiseConfig(miss_prob=1.0), seed=0)
    assert out.instances == ()
    assert not out.instance_id.any()
    assert np.array_equal(out.depth_m, scene.depth_m)


def test_miss_prob_small_drops_only_small(scene):
    out = _matched_to(degrade(scene, NoiseConfig(miss_prob_small=1.0, small_px=200), 0), scene)
    assert {i.instance_id for i in out.instances} == {BUILDING, CAR, POLE}
    assert not (out.instance_id == PERSON).any()


def test_miss_rate(scene):
    cfg = NoiseConfig(miss_prob=0.3)
    kept = [len(degrade(scene, cfg, seed).instances) for seed in range(200)]
    rate = 1 - np.mean(kept) / len(scene.instances)
    assert 0.24 < rate < 0.36


def test_spurious_instances(scene):
    cfg = NoiseConfig(spurious_per_image=4.0)
    counts = []
    old_ids = {i.instance_id for i in scene.instances}
    for seed in range(150):
        raw = degrade(scene, cfg, seed)
        _check_invariants(raw, scene)
        out = _matched_to(raw, scene)
        new = [i for i in out.instances if i.instance_id not in old_ids]
        counts.append(len(new))
        assert [i.instance_id for i in new] == list(range(5, 5 + len(new)))
        for inst in new:
            mask = out.instance_id == inst.instance_id
            assert mask.any()
            assert (scene.instance_id[mask] == 0).all()  # only on unsegmented pixels
            assert inst.class_name in CLASSES[2:]
        # Existing instances and depth are untouched.
        for inst in scene.instances:
            assert np.array_equal(
                out.instance_id == inst.instance_id, scene.instance_id == inst.instance_id
            )
        assert np.array_equal(out.depth_m, scene.depth_m)
    assert 3.5 < np.mean(counts) < 4.5


def test_confusion_table_is_symmetric_and_valid():
    for cls, options in CONFUSABLE.items():
        assert cls in CLASS_IDS
        assert 0 < sum(w for _, w in options) <= 1.0
        for other, _ in options:
            assert cls in {o for o, _ in CONFUSABLE[other]}
    assert {frozenset((a, b)) for a, opts in CONFUSABLE.items() for b, _ in opts} == {
        frozenset(p)
        for p in [
            ("car", "van"),
            ("van", "truck"),
            ("truck", "bus"),
            ("pole", "sign"),
            ("tree", "building"),
            ("person", "pole"),
        ]
    }


def test_confusion_maps_only_within_table():
    classes = ["car", "van", "truck", "bus", "pole", "sign", "person", "tree", "building"]
    inst = np.zeros((30, 10 * len(classes)), dtype=np.int32)
    for n in range(len(classes)):
        inst[5:25, 10 * n + 2 : 10 * n + 8] = n + 1
    clean = _result(
        np.full(inst.shape, 20.0, np.float32), inst, {n + 1: c for n, c in enumerate(classes)}
    )
    seen: dict[str, set[str]] = {c: set() for c in classes}
    swaps = dict.fromkeys(classes, 0)
    runs = 300
    for seed in range(runs):
        out = _matched_to(degrade(clean, NoiseConfig(class_confusion=1.0), seed), clean)
        assert np.array_equal(out.instance_id, clean.instance_id)
        for before, after in zip(clean.instances, out.instances, strict=True):
            if after.class_name != before.class_name:
                assert after.class_name in {o for o, _ in CONFUSABLE[before.class_name]}
                swaps[before.class_name] += 1
            seen[before.class_name].add(after.class_name)
    assert swaps["car"] == runs  # weight 1: always swapped at confusion 1
    assert seen["van"] == {"car", "truck"}
    assert 0.1 < swaps["tree"] / runs < 0.3  # rare pair, weight 0.2
    # Never touched at confusion 0; ground classes are not in the table.
    assert "ground" not in CONFUSABLE and "none" not in CONFUSABLE


def test_score_noise(scene):
    scores = []
    for seed in range(20):
        out = _matched_to(degrade(scene, NoiseConfig(score_noise=0.3), seed), scene)
        scores += [i.score for i in out.instances]
        assert np.array_equal(out.instance_id, scene.instance_id)
    scores = np.array(scores)
    assert (scores >= 0.7).all() and (scores <= 1.0).all()
    assert scores.std() > 0.05


def test_instances_empty_in_input_are_kept(scene):
    extra = Instance(9, "sign", 1.0, (0.0, 0.0, 1.0, 1.0))  # no pixel holds id 9
    clean = dataclasses.replace(scene, instances=(*scene.instances, extra))
    out = degrade(clean, NoiseConfig(mask_bleed_px=1.0, spurious_per_image=2.0), seed=1)
    held = set(np.unique(out.instance_id).tolist())
    empty = [i for i in out.instances if i.instance_id not in held]
    assert len(empty) == 1 and dataclasses.replace(empty[0], instance_id=9) == extra
    assert sorted(i.instance_id for i in out.instances) == list(range(1, len(out.instances) + 1))


# ------------------------------------------------------------------------------------------
# Presets


def _error_proxy(out: PerceptionResult, clean: PerceptionResult) -> float:
    """Mean |relative depth error| over clean instance pixels + (1 - mean mask IoU)."""
    masks = clean.instance_id > 0
    d0 = clean.depth_m[masks].astype(np.float64)
    d1 = out.depth_m[masks].astype(np.float64)
    rel = np.where(np.isfinite(d1), np.abs(d1 / d0 - 1.0), 1.0)
    ious = []
    for inst in clean.instances:
        a = clean.instance_id == inst.instance_id
        b = out.instance_id == inst.instance_id
        ious.append((a & b).sum() / (a | b).sum())
    return float(np.minimum(rel, 1.0).mean() + 1.0 - np.mean(ious))


def test_presets_degrade_in_order(scene):
    errors = {
        name: np.mean(
            [
                _error_proxy(_matched_to(degrade(scene, name, seed), scene), scene)
                for seed in range(6)
            ]
        )
        for name in ("clean", "mild", "harsh")
    }
    assert errors["clean"] == 0.0
    assert errors["clean"] < errors["mild"] < errors["harsh"]


def test_preset_values_match_the_notes():
    mild, harsh = PRESETS["mild"], PRESETS["harsh"]
    assert (mild.depth_noise_rel, mild.edge_blur_px, mild.mask_bleed_px) == (0.005, 1.0, 1.0)
    assert (mild.depth_scale_std, mild.miss_prob) == (0.03, 0.05)
    assert harsh.depth_noise_rel == 0.015 and 1.5 <= harsh.edge_blur_px <= 2.0
    assert (harsh.mask_bleed_px, harsh.lowfreq_rel, harsh.depth_scale_std) == (2.0, 0.03, 0.10)
    assert (harsh.depth_shift_std_m, harsh.miss_prob) == (0.5, 0.15)
    assert (harsh.spurious_per_image, harsh.class_confusion) == (1.0, 0.10)
    assert PRESETS["clean"] == NoiseConfig()
    assert not PRESETS["clean"].depth_effects
    assert preset("mild") is mild


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    name=st.sampled_from(["mild", "harsh"]),
    seed=st.integers(0, 2**32 - 1),
    erosion=st.sampled_from([0.0, 1.0, 2.5]),
)
def test_output_invariants(scene, name, seed, erosion):
    cfg = dataclasses.replace(preset(name), mask_erosion_px=erosion)
    _check_invariants(degrade(scene, cfg, seed), scene)


# ------------------------------------------------------------------------------------------
# Errors


def test_bad_preset_name_lists_names(scene):
    with pytest.raises(PerceptionError, match=r"'nope'.*clean, mild, harsh"):
        preset("nope")
    with pytest.raises(PerceptionError, match="nope"):
        degrade(scene, "nope", seed=0)
    with pytest.raises(PerceptionError, match="nope"):
        noisy_perception("/does/not/exist", "nope", seed=0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("depth_scale_std", -0.1),
        ("depth_noise_rel", float("nan")),
        ("edge_blur_px", float("inf")),
        ("miss_prob", 1.5),
        ("miss_prob_small", 2.0),
        ("class_confusion", 1.01),
        ("score_noise", 1.2),
        ("lowfreq_scale_px", 0.0),
        ("sky_cutoff_m", 400.0),
        ("small_px", 2.5),
        ("spurious_min_axis_px", 0.5),
        ("spurious_max_axis_px", 1.0),
        ("mask_bleed_px", "2"),
        ("spurious_per_image", True),
    ],
)
def test_invalid_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"NoiseConfig.{field}"):
        NoiseConfig(**{field: value})


def test_bad_seed_and_arguments(scene):
    with pytest.raises(PerceptionError, match="seed"):
        degrade(scene, "mild", seed=-1)
    with pytest.raises(PerceptionError, match="seed"):
        degrade(scene, "mild", seed=1.5)
    with pytest.raises(PerceptionError, match="config"):
        degrade(scene, {"miss_prob": 0.1}, seed=0)
    with pytest.raises(PerceptionError, match="result"):
        degrade(scene.depth_m, "mild", seed=0)


# ------------------------------------------------------------------------------------------
# The backend on sidecars


def test_noisy_perception_is_oracle_then_degrade(tmp_path):
    depth, inst, classes = _scene_arrays()
    class_id = np.where(inst > 0, 0, CLASS_IDS["ground"]).astype(np.int32)
    class_id[np.isinf(depth)] = CLASS_IDS["none"]
    for k, c in classes.items():
        class_id[inst == k] = CLASS_IDS[c]
    np.savez(tmp_path / "images.npz", range_m=depth, instance_id=inst, class_id=class_id)
    objects = [{"instance_id": k, "class": c} for k, c in classes.items()]
    (tmp_path / "sample.json").write_text(json.dumps({"objects": objects}), encoding="utf-8")

    out = noisy_perception(tmp_path, "harsh", seed=4, image_shape=(H, W))
    ref = degrade(oracle_perception(tmp_path), "harsh", seed=4)
    assert out.backend == "noisy:harsh"
    assert np.array_equal(out.depth_m, ref.depth_m)
    assert np.array_equal(out.instance_id, ref.instance_id)
    assert out.instances == ref.instances
    custom = NoiseConfig(depth_noise_rel=0.01)
    assert noisy_perception(tmp_path, custom, seed=0).backend == "noisy:custom"
    with pytest.raises(PerceptionError, match="px"):
        noisy_perception(tmp_path, "mild", seed=0, image_shape=(10, 10))
