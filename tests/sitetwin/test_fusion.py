"""Fusion of hand-made frames: passing vehicles are removed, what no frame saw stays unknown."""

import numpy as np
import pytest

from meshtwin.classes import CLASS_IDS
from meshtwin.perception.base import Instance, PerceptionResult
from meshtwin.sitetwin.fusion import FusionError, _vote, fuse_frames, fuse_images

H, W = 8, 12


def _frame(car=None, car_range_m=10.0, backend="oracle", shape=(H, W)):
    """A wall (building 1) at 20 m over rows 0-5, ground at 15 m below, optionally a car (id 2)
    at ``car_range_m`` over the pixels ``car`` (a tuple of slices)."""
    h, w = shape
    depth = np.full((h, w), 20.0, np.float32)
    depth[6:] = 15.0
    inst = np.zeros((h, w), np.int32)
    inst[:6] = 1
    instances = [Instance(1, "building", 1.0, (0, 0, w, 6))]
    if car is not None:
        depth[car] = car_range_m
        inst[car] = 2
        instances.append(Instance(2, "car", 0.9, (3, 2, 7, 6)))
    return PerceptionResult(depth, inst, tuple(instances), "range", backend)


CAR = (slice(2, 6), slice(3, 7))


def test_a_passing_car_is_removed_and_the_wall_shows_behind_it():
    frames = [_frame(), _frame(car=CAR), _frame()]
    fused = fuse_frames(frames)
    assert fused.shape == (H, W) and fused.num_frames == 3 and fused.instances == "associate"
    assert np.allclose(fused.range_m[:6], 20.0) and np.allclose(fused.range_m[6:], 15.0)
    assert np.all(fused.class_id[CAR] == CLASS_IDS["building"])
    assert np.all(fused.instance_id[:6] == 1) and np.all(fused.instance_id[6:] == 0)
    assert np.all(fused.support[CAR] == 2) and fused.support[0, 0] == 3
    per = fused.to_perception("oracle")
    assert [(i.instance_id, i.class_name) for i in per.instances] == [(1, "building")]


def test_a_pixel_never_seen_static_stays_unknown_and_sky_stays_sky():
    frames = [_frame(car=CAR), _frame(car=CAR)]  # two frames: a car there in both (not parked)
    depth = frames[0].depth_m.copy()
    depth[0, :] = np.inf  # sky in the top row
    inst = frames[0].instance_id.copy()
    inst[0, :] = 0
    frames[0] = PerceptionResult(depth, inst, frames[0].instances, "range", "oracle")
    fused = fuse_frames(frames)
    assert not fused.known[CAR].any() and np.isnan(fused.range_m[CAR]).all()
    assert np.all(fused.class_id[CAR] == 0) and np.all(fused.instance_id[CAR] == 0)
    # top row: sky in one frame, wall in the other: a tie goes to the lower class id (sky)
    assert np.all(fused.class_id[0] == 0) and np.isnan(fused.range_m[0]).all()


def test_the_range_is_a_far_quantile_of_the_fused_class():
    rng = np.array([19.0, 20.0, 20.0, 21.0, 30.0, 5.0], np.float32).reshape(6, 1, 1)
    cls = np.full((6, 1, 1), CLASS_IDS["building"])
    cls[5] = CLASS_IDS["tree"]  # a different static class, outvoted: its range is not used
    inst = np.ones((6, 1, 1), int)
    fused = fuse_images(rng, cls, inst, quantile=0.8)
    assert fused.range_m[0, 0] == pytest.approx(np.quantile([19, 20, 20, 21, 30], 0.8))
    assert fused.class_id[0, 0] == CLASS_IDS["building"]


def test_a_parked_car_is_static_only_with_enough_frames():
    parked = fuse_frames([_frame(car=CAR)] * 4)
    assert parked.parked[CAR].all() and np.all(parked.class_id[CAR] == CLASS_IDS["car"])
    assert np.allclose(parked.range_m[CAR], 10.0)
    assert {i.class_name for i in parked.to_perception().instances} == {"building", "car"}
    cold = fuse_frames([_frame(car=CAR)])  # one frame cannot tell parked from passing
    assert not cold.parked.any() and not cold.known[CAR].any()
    # a car at a different range in each frame passes by
    moving = fuse_frames([_frame(car=CAR, car_range_m=r) for r in (6.0, 9.0, 12.0, 15.0)])
    assert not moving.parked.any()


def test_components_number_each_connected_object():
    f = _frame()
    inst = f.instance_id.copy()
    inst[:6, 6] = 0  # a gap splits the wall in two
    depth = f.depth_m.copy()
    depth[:6, 6] = np.inf
    frame = PerceptionResult(depth, inst, f.instances, "range", "onnx")
    fused = fuse_frames([frame, frame], instances="components")
    assert fused.instances == "components"
    assert sorted(np.unique(fused.instance_id).tolist()) == [0, 1, 2]


def test_bad_frame_sets_raise_one_line_errors():
    with pytest.raises(FusionError, match="no frames to fuse"):
        fuse_frames([])
    with pytest.raises(FusionError, match=r"frame 0 is 12x8 px, frame 1 is 10x8 px") as info:
        fuse_frames([_frame(), _frame(shape=(H, 10))])
    assert "\n" not in str(info.value)
    with pytest.raises(FusionError, match="quantile"):
        fuse_frames([_frame()], quantile=1.5)
    with pytest.raises(FusionError, match="'associate', 'vote', 'components', got 'auto'"):
        fuse_frames([_frame()], instances="auto")


def test_frames_that_number_their_instances_differently_fuse_to_one_wall():
    """Each frame numbers its instances anew (the wall is 5, 7, 7, 3 in turn; a car in frames 1
    and 2 takes the wall's id of another frame): the wall is one fused instance, the car gone."""
    frames = []
    for wall, car in ((5, None), (7, 5), (7, 3), (3, None)):
        f = _frame(car=None if car is None else CAR)
        inst = np.where(f.instance_id == 1, wall, np.where(f.instance_id == 2, car or 0, 0))
        instances = tuple(
            Instance(wall if i.instance_id == 1 else car, i.class_name, i.score, i.box_xyxy_px)
            for i in f.instances
        )
        frames.append(PerceptionResult(f.depth_m, inst, instances, "range", "noisy:mild"))
    fused = fuse_frames(frames)
    assert np.all(fused.instance_id[:6] == 1) and np.all(fused.instance_id[6:] == 0)
    assert [(i.instance_id, i.class_name) for i in fused.to_perception().instances] == [
        (1, "building")
    ]
    # voting the frames' own ids, as the site twin did for the noisy backend, splits the wall
    # (behind the car the frames without it say 5 and 3, elsewhere 7 wins)
    voted = fuse_frames(frames, instances="vote")
    assert len(np.unique(voted.instance_id[:6])) == 2


def test_vote_is_the_per_pixel_mode():
    rng = np.random.default_rng(3)
    values = rng.integers(-1, 4, size=(7, 5, 6))
    got = _vote(values)
    for i in range(5):
        for j in range(6):
            v = values[:, i, j]
            v = v[v >= 0]
            if v.size == 0:
                assert got[i, j] == -1
            else:
                counts = np.bincount(v)
                assert got[i, j] == int(np.argmax(counts))
