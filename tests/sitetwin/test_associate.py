"""Association of instances across frames from masks and range only: hand-made stacks in which
every frame numbers its instances at random and a moving vehicle hides part of the static
scene, checked against the known truth by mask IoU."""

import numpy as np
import pytest

from meshtwin.classes import CLASS_IDS
from meshtwin.sitetwin.associate import AssociationError, associate_frames
from meshtwin.sitetwin.fusion import fuse_images

H, W = 40, 60
K = 6  # frames
#: The true static objects: name -> (class, rows, cols, range [m]); later ones stand in front.
STATIC = {
    "facade_a": ("building", slice(8, 31), slice(2, 29), 30.0),
    "facade_b": ("building", slice(10, 31), slice(30, 58), 40.0),
    "tree": ("tree", slice(14, 27), slice(6, 13), 18.0),
    "pole": ("pole", slice(5, 35), slice(40, 42), 15.0),
}
GROUND_M, VEHICLE_M = 10.0, 7.0
#: The vehicle of each frame: (class, rows, cols). Frame 3's bus hides most of facade_a
#: (a plain IoU of its visible part with the whole facade is below 0.2); frame 4 has none.
VEHICLES = [
    ("car", slice(20, 35), slice(0, 18)),
    ("car", slice(20, 35), slice(14, 32)),
    ("car", slice(20, 35), slice(30, 48)),
    ("bus", slice(6, 35), slice(0, 25)),
    None,
    ("car", slice(20, 35), slice(42, 60)),
]
MIN_IOU = 0.5  # a fused instance "is" a true object at the PASCAL VOC criterion


def _scene(frame: int):
    """Truth of one frame: (range [m] (H, W) with NaN for sky, class ids (H, W), truth labels
    (H, W): 1..4 for the objects of STATIC in order, 5 for the vehicle, 0 for ground and sky)."""
    rng = np.full((H, W), np.nan)
    rng[31:] = GROUND_M
    cls = np.zeros((H, W), np.int64)
    cls[31:] = CLASS_IDS["ground"]
    truth = np.zeros((H, W), np.int64)
    for k, (c, rows, cols, r) in enumerate(STATIC.values(), start=1):
        rng[rows, cols] = r + 0.05 * np.arange(cols.stop - cols.start)  # a slanted surface
        cls[rows, cols] = CLASS_IDS[c]
        truth[rows, cols] = k
    if VEHICLES[frame] is not None:
        c, rows, cols = VEHICLES[frame]
        rng[rows, cols] = VEHICLE_M
        cls[rows, cols] = CLASS_IDS[c]
        truth[rows, cols] = len(STATIC) + 1
    return rng, cls, truth


def _stack(seed: int):
    """Perceived frames: each frame's range off by its own global scale (5 %), its instances
    renumbered at random (ids up to 99), the pole missed in frame 2.

    Returns range (K, H, W) [m], class ids (K, H, W), instance ids (K, H, W) and the truth
    labels (K, H, W)."""
    g = np.random.default_rng(seed)
    out = [], [], [], []
    for f in range(K):
        rng, cls, truth = _scene(f)
        if f == 2:
            missed = truth == 4
            cls[missed], truth[missed] = CLASS_IDS["ground"], 0
        labels = np.zeros(len(STATIC) + 2, np.int64)
        labels[1:] = g.choice(np.arange(1, 100), len(STATIC) + 1, replace=False)
        inst = labels[truth]
        scaled = rng * np.exp(0.05 * g.standard_normal())
        for a, b in zip(out, (scaled, cls, inst, truth), strict=True):
            a.append(b)
    return tuple(np.stack(a) for a in out)


def _iou(a, b) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def _true_static():
    """The true static objects' masks (H, W) over the whole view (no vehicle in front)."""
    masks = {}
    for name, (_, rows, cols, _) in STATIC.items():
        m = np.zeros((H, W), bool)
        m[rows, cols] = True
        masks[name] = m
    # later objects stand in front: take their pixels out of the earlier ones
    names = list(masks)
    for i, n in enumerate(names):
        for later in names[i + 1 :]:
            masks[n] &= ~masks[later]
    return masks


def test_each_object_keeps_one_track_over_frames_with_random_ids():
    rng, _, inst, truth = _stack(seed=1)
    tracks = associate_frames(rng, inst)
    assert tracks.dtype == np.int32 and tracks.shape == inst.shape
    assert np.array_equal(tracks > 0, inst > 0)
    for k, name in enumerate(STATIC, start=1):
        ids = np.unique(tracks[truth == k])
        assert ids.size == 1, (name, ids)  # bus-hidden, missed or not, one track
    # the vehicles are other tracks than every static object's
    static_tracks = set(np.unique(tracks[(truth >= 1) & (truth <= len(STATIC))]).tolist())
    vehicle_tracks = set(np.unique(tracks[truth == len(STATIC) + 1]).tolist())
    assert len(static_tracks) == len(STATIC) and not static_tracks & vehicle_tracks


def test_the_fused_frame_has_one_instance_per_true_static_object():
    rng, cls, inst, _ = _stack(seed=2)
    fused = fuse_images(rng, cls, inst)
    assert fused.instances == "associate"
    truth = _true_static()
    ids = np.unique(fused.instance_id[fused.instance_id > 0])
    assert ids.tolist() == list(range(1, len(STATIC) + 1))  # 1..n, one per object
    classes = fused.instance_classes()
    for name, mask in truth.items():
        best = max(ids, key=lambda i: _iou(fused.instance_id == i, mask))
        assert _iou(fused.instance_id == best, mask) >= 0.95, name  # the whole object
        assert classes[int(best)] == STATIC[name][0]
    # the bus hid most of facade_a in one frame only: the facade is whole, the bus is gone
    assert not np.isin(fused.class_id, [CLASS_IDS["car"], CLASS_IDS["bus"]]).any()


def test_the_result_does_not_depend_on_the_frames_ids():
    rng, cls, inst, _ = _stack(seed=3)
    g = np.random.default_rng(30)
    permuted = np.zeros_like(inst)
    for f in range(K):
        labels = np.zeros(200, np.int64)
        labels[1:] = g.permutation(np.arange(1, 200))
        permuted[f] = labels[inst[f]]
    assert not np.array_equal(permuted, inst)
    assert np.array_equal(associate_frames(rng, permuted), associate_frames(rng, inst))
    a, b = fuse_images(rng, cls, inst), fuse_images(rng, cls, permuted)
    assert np.array_equal(a.instance_id, b.instance_id)
    assert np.array_equal(a.class_id, b.class_id)
    np.testing.assert_array_equal(a.range_m, b.range_m)


def test_the_ground_truth_ids_would_not_be_needed():
    """The same frames with the truth's ids (stable across frames) fuse to the same instances:
    association finds what the ids used to give."""
    rng, cls, inst, truth = _stack(seed=4)
    stable = np.where(inst > 0, truth, 0)
    a, b = fuse_images(rng, cls, inst), fuse_images(rng, cls, stable)
    assert np.array_equal(a.instance_id, b.instance_id)


def _two_objects_at(mask_rows, first_m: float, second_m: float):
    """Six frames: one object over ``mask_rows`` at ``first_m`` in frames 0-2, then another
    with the same mask at ``second_m`` in frames 3-5 (each frame's id is 1)."""
    rng = np.full((K, H, W), GROUND_M)
    inst = np.zeros((K, H, W), np.int64)
    for f in range(K):
        rng[f, mask_rows, 10:30] = first_m if f < 3 else second_m
        inst[f, mask_rows, 10:30] = 1
    return rng, inst


def test_the_range_gate_tells_a_parked_van_from_the_facade_behind_it():
    rows = slice(5, 25)
    rng, inst = _two_objects_at(rows, 12.0, 30.0)  # van at 12 m left: the facade at 30 m
    tracks = associate_frames(rng, inst)
    assert np.unique(tracks[:3, rows, 10:30]).tolist() == [1]
    assert np.unique(tracks[3:, rows, 10:30]).tolist() == [2]
    rng, inst = _two_objects_at(rows, 30.0, 33.0)  # 10 %: the depth noise of one object
    assert np.unique(associate_frames(rng, inst)[inst > 0]).tolist() == [1]


def test_a_shifted_mask_below_the_iou_threshold_opens_a_new_track():
    rng = np.full((2, H, W), 20.0)
    inst = np.zeros((2, H, W), np.int64)
    inst[0, 5:25, 10:30] = 4
    inst[1, 5:25, 22:42] = 4  # the same id, shifted by 12 of 20 columns: IoU 0.25
    tracks = associate_frames(rng, inst)
    assert np.unique(tracks[0][inst[0] > 0]).tolist() == [1]
    assert np.unique(tracks[1][inst[1] > 0]).tolist() == [2]
    inst[1] = 0
    inst[1, 5:25, 12:32] = 9  # shifted by 2 columns: IoU 0.82, one object
    assert np.unique(associate_frames(rng, inst)[inst > 0]).tolist() == [1]


def test_bad_input_raises_errors_that_name_it():
    rng = np.ones((2, 4, 5))
    with pytest.raises(AssociationError, match=r"\(2, 4, 5\) and \(2, 4, 4\)"):
        associate_frames(rng, np.zeros((2, 4, 4), int))
    with pytest.raises(AssociationError, match="ids >= 0"):
        associate_frames(rng, -np.ones((2, 4, 5), int))
    with pytest.raises(AssociationError, match="min_iou"):
        associate_frames(rng, np.zeros((2, 4, 5), int), min_iou=0.0)
    with pytest.raises(AssociationError, match="max_range_ratio"):
        associate_frames(rng, np.zeros((2, 4, 5), int), max_range_ratio=1.0)
