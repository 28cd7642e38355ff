"""Recall of static objects a frame missed, from earlier frames (meshtwin.sitetwin.recall)."""

import numpy as np
import pytest

from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult
from meshtwin.sitetwin.recall import RECALL_RANGE_TOL, recall_for_row, recall_static

H, W = 20, 30
WALL = (slice(0, 12), slice(None))
BUS = (slice(6, 12), slice(8, 20))


def _frame(wall=True, bus=False, parked=False, wall_range_m=20.0, shape=(H, W)):
    """A wall (building 1, rows 0-11) at ``wall_range_m``, ground at 15 m below; ``wall=False``
    leaves its pixels unlabelled (a missed detection, the depth still there); a bus (id 7) at
    8 m over :data:`BUS`; a parked car (id 3) at 12 m in the ground rows."""
    h, w = shape
    depth = np.full((h, w), 15.0, np.float32)
    depth[:12] = wall_range_m
    inst = np.zeros((h, w), np.int32)
    instances = []
    if wall:
        inst[WALL] = 1
        instances.append(Instance(1, "building", 0.9, (0, 0, w, 12)))
    if bus:
        depth[BUS], inst[BUS] = 8.0, 7
        instances.append(Instance(7, "bus", 0.8, (8, 6, 20, 12)))
    if parked:
        depth[14:18, 2:10], inst[14:18, 2:10] = 12.0, 3
        instances.append(Instance(3, "car", 0.7, (2, 14, 10, 18)))
    return PerceptionResult(depth, inst, tuple(instances), "range", "noisy")


def test_a_missed_wall_is_recalled_from_an_earlier_frame():
    frame = _frame(wall=False)
    out, notes = recall_static(frame, [_frame()])
    new = [i for i in out.instances if i.class_name == "building"]
    assert len(new) == 1 and new[0].instance_id >= 1 and new[0].score == 0.9
    assert np.all(out.instance_id[WALL] == new[0].instance_id)
    assert np.all(out.instance_id[12:] == 0)
    assert new[0].box_xyxy_px == (0.0, 0.0, float(W), 12.0)
    np.testing.assert_array_equal(out.depth_m, frame.depth_m)  # the frame's own depth
    assert len(notes) == 1 and "recalled building" in notes[0]


def test_a_bus_in_front_keeps_its_pixels_and_the_rest_of_the_wall_is_recalled():
    frame = _frame(wall=False, bus=True)
    out, _ = recall_static(frame, [_frame()])
    wall_id = next(i.instance_id for i in out.instances if i.class_name == "building")
    assert wall_id != 7
    assert np.all(out.instance_id[BUS] == 7)
    free = np.zeros((H, W), bool)
    free[WALL] = True
    free[BUS] = False
    assert np.all(out.instance_id[free] == wall_id)


def test_nothing_is_recalled_that_the_frame_sees_or_that_moves_or_that_is_not_there():
    seen = _frame(bus=True)
    out, notes = recall_static(seen, [_frame(wall=True, parked=True)])
    assert out is seen and notes == []  # the wall is seen; a parked car is never recalled
    # the earlier wall's pixels now show something nearer, unlabelled: not the same surface
    near = _frame(wall=False, wall_range_m=20.0 * (1 - 2 * RECALL_RANGE_TOL))
    out, notes = recall_static(near, [_frame()])
    assert out is near and notes == []
    # no earlier frame: the frame as it is (cold start)
    assert recall_static(near, []) == (near, [])


def test_the_latest_earlier_frame_is_recalled_from_once():
    out, notes = recall_static(_frame(wall=False), [_frame(), _frame()])
    assert len(notes) == 1 and "earlier frame 0" in notes[0]
    assert [i.class_name for i in out.instances] == ["building"]


def test_frames_of_another_size_or_depth_kind_are_refused():
    with pytest.raises(PerceptionError, match="same size"):
        recall_static(_frame(), [_frame(shape=(H, W + 2))])
    z = _frame()
    z = PerceptionResult(z.depth_m, z.instance_id, z.instances, "z", "noisy")
    with pytest.raises(PerceptionError, match="depth kind"):
        recall_static(_frame(), [z])


def test_a_dataset_row_recalls_from_earlier_rows_only(tiny_ds):
    from meshtwin.workflows import sample_perception, twin_for_sample

    asked = []

    def perceive(r):
        asked.append(int(tiny_ds.index[r]))
        return sample_perception(tiny_ds, r, "oracle")

    row = len(tiny_ds) - 1
    per = sample_perception(tiny_ds, row, "oracle")
    out, notes = recall_for_row(tiny_ds.index, row, per, 3, perceive)
    assert len(asked) == min(3, row) and max(asked) < int(tiny_ds.index[row])
    assert asked == sorted(asked, reverse=True)  # the most recent first
    assert out is per and notes == []  # the oracle misses nothing
    first = int(np.argmin(tiny_ds.index))
    asked.clear()
    per0 = sample_perception(tiny_ds, first, "oracle")
    assert recall_for_row(tiny_ds.index, first, per0, 3, perceive) == (per0, [])
    assert asked == []  # cold start
    with pytest.raises(ValueError, match="frames"):
        recall_for_row(tiny_ds.index, row, per, 0, perceive)
    twin = twin_for_sample(tiny_ds, row, "oracle", recall_frames=2)
    assert twin.info["recall"] == {"frames": 2, "recalled": []}


def _as(frame, cls):
    """``frame`` with its wall (building 1) labelled ``cls``."""
    inst = tuple(
        Instance(i.instance_id, cls, i.score, i.box_xyxy_px) if i.instance_id == 1 else i
        for i in frame.instances
    )
    return PerceptionResult(frame.depth_m, frame.instance_id, inst, frame.depth_kind, frame.backend)


def test_a_wall_labelled_a_tree_is_relabelled_when_the_earlier_frames_agree():
    frame = _as(_frame(bus=True), "tree")
    out, notes = recall_static(frame, [_frame(), _frame(bus=True)])
    cls = {i.instance_id: i.class_name for i in out.instances}
    assert cls == {1: "building", 7: "bus"}
    np.testing.assert_array_equal(out.instance_id, frame.instance_id)
    assert len(notes) == 1 and "tree -> building" in notes[0]
    # not with one earlier frame, nor when the earlier frames disagree or see another surface
    for earlier in (
        [_frame()],
        [_frame(), _as(_frame(), "tree")],
        [_frame(), _as(_frame(), "sign")],
        [_frame(wall_range_m=30.0), _frame(wall_range_m=30.0)],
    ):
        got, notes = recall_static(frame, earlier)
        assert {i.instance_id: i.class_name for i in got.instances}[1] == "tree", earlier
    # a vehicle's class is never voted
    bus_as_truck = _frame(bus=True)
    bus_as_truck = PerceptionResult(
        bus_as_truck.depth_m,
        bus_as_truck.instance_id,
        (bus_as_truck.instances[0], Instance(7, "truck", 0.8, (8, 6, 20, 12))),
        "range",
        "noisy",
    )
    got, _ = recall_static(bus_as_truck, [_frame(bus=True), _frame(bus=True)])
    assert {i.instance_id: i.class_name for i in got.instances}[7] == "truck"


def _renumbered(frame: PerceptionResult, new_ids: dict[int, int]) -> PerceptionResult:
    """The frame with its instance ids replaced (``new_ids``: old -> new), as a segmenter that
    numbers every image anew would give it."""
    lut = np.zeros(int(frame.instance_id.max(initial=0)) + 1, np.int32)
    for old, new in new_ids.items():
        lut[old] = new
    instances = tuple(
        Instance(new_ids[i.instance_id], i.class_name, i.score, i.box_xyxy_px)
        for i in frame.instances
    )
    return PerceptionResult(
        frame.depth_m, lut[frame.instance_id], instances, frame.depth_kind, frame.backend
    )


def test_recall_and_vote_match_earlier_frames_by_pixels_not_by_ids():
    # the frame's bus is 1; the earlier frames number the wall 7 and 1 and the bus 4: the wall
    # is recalled around the bus by its pixels, whatever ids the frames gave
    frame = _renumbered(_frame(wall=False, bus=True), {7: 1})
    earlier = [_renumbered(_frame(bus=True), {1: 7, 7: 4}), _renumbered(_frame(), {1: 1})]
    out, notes = recall_static(frame, earlier)
    assert {i.class_name for i in out.instances} == {"bus", "building"}
    wall_id = next(i.instance_id for i in out.instances if i.class_name == "building")
    free = np.zeros((H, W), bool)
    free[WALL] = True
    free[BUS] = False
    assert np.all(out.instance_id[BUS] == 1) and np.all(out.instance_id[free] == wall_id)
    assert len(notes) == 1 and "recalled building" in notes[0]
    # a wall labelled a tree (id 7, the id of the earlier frames' bus) is outvoted by the
    # earlier frames' walls (ids 2 and 5), never by the earlier frames' id 7
    frame = _renumbered(_as(_frame(bus=True), "tree"), {1: 7, 7: 3})
    earlier = [_renumbered(_frame(bus=True), {1: 2, 7: 7}), _renumbered(_frame(), {1: 5})]
    out, notes = recall_static(frame, earlier)
    assert {i.instance_id: i.class_name for i in out.instances} == {7: "building", 3: "bus"}
    assert len(notes) == 1 and "tree -> building" in notes[0]
