"""Geometric rules: object pixels, depth components, 3-D extents and the classes they give."""

import numpy as np
import pytest

from meshtwin.perception.onnx import ground_plane_range
from meshtwin.perception.rules import (
    ComponentExtent,
    classify_components,
    classify_extent,
    component_extent,
    depth_components,
    object_mask,
    semantic_instances,
)

from .onnx_graphs import raycast, street_camera

CAM = street_camera(320, 180)  # 6 m up, 10 deg down, facing +x (east); +y is image left
POLE = ("cylinder", (8.0, 0.5), 0.2, 0.0, 7.0)  # 0.4 m wide, 7 m tall
WALL = ("box", (25.0, -14.0, 0.0), (26.0, -2.0, 9.0))  # 12 m wide facade
CROWN = ("sphere", (14.0, 7.0, 6.0), 2.5)  # floating 3.5 m above the ground, no trunk


def street():
    """Range and hit images of the pole / wall / crown scene (hit 1, 2, 3)."""
    return raycast(CAM, [POLE, WALL, CROWN])


def test_object_mask_separates_objects_from_ground_and_sky():
    rng, hit = street()
    ground = ground_plane_range(CAM)
    obj = object_mask(rng, ground)
    assert not obj[hit == 0].any()  # ground
    assert not obj[hit == -1].any()  # sky (inf depth)
    assert obj[hit == 2].mean() > 0.95 and obj[hit == 3].all()
    # Pixels farther than the plane (depth errors) are not objects; above the horizon they are.
    behind = np.where(hit == 0, rng * 1.2, rng)
    assert not object_mask(behind, ground)[hit == 0].any()
    assert object_mask(np.full(rng.shape, 50.0), ground)[np.isinf(ground)].all()


def test_depth_components_cut_at_jumps_and_drop_small_ones():
    depth = np.full((10, 20), 10.0)
    depth[:, 10:] = 10.3  # a 3 % step: same component
    mask = np.ones(depth.shape, bool)
    assert np.unique(depth_components(depth, mask)).tolist() == [1]
    depth[:, 10:] = 11.0  # a 10 % step: cut
    depth[4:7, 2:5] = 5.0  # a 9-pixel blob: too small
    lab = depth_components(depth, mask)
    assert lab[0, 0] == 1 and lab[0, 19] == 2
    assert np.all(lab[4:7, 2:5] == 0)
    assert np.all(lab[:, 10:] == 2)
    mask[:, 15:] = False
    assert np.all(depth_components(depth, mask)[:, 15:] == 0)
    assert depth_components(depth, mask, min_pixels=1)[5, 3] == 3  # numbered by first pixel
    assert not depth_components(np.full((4, 4), np.inf), np.ones((4, 4), bool)).any()


def _majority(labels, where):
    vals = labels[where]
    vals = vals[vals > 0]
    return int(np.bincount(vals).argmax())


def test_rules_classify_a_pole_a_building_wall_and_a_floating_crown():
    rng, hit = street()
    ground = ground_plane_range(CAM)
    comps = depth_components(rng, object_mask(rng, ground))
    points = CAM.depth_to_world(rng)
    classes = classify_components(comps, points, camera_height_m=6.0)
    pole, wall, crown = (_majority(comps, hit == k) for k in (1, 2, 3))
    assert len({pole, wall, crown}) == 3
    assert (classes[pole], classes[wall], classes[crown]) == ("pole", "building", "tree")
    ext = {k: component_extent(points, comps == k) for k in (pole, wall, crown)}
    assert ext[pole].width_m < 0.45 and ext[pole].height_m > 6.0
    assert ext[wall].width_m == pytest.approx(12.0, rel=0.05)
    assert ext[wall].vertical_fraction > 0.95
    # The crown's steep limb is cut off at depth jumps: its extent is a bit under 5 m.
    assert ext[crown].bottom_m > 3.4 and 3.5 < ext[crown].width_m < 5.2
    assert ext[crown].vertical_fraction < 0.7


def test_classify_extent_thresholds():
    def ext(width, height, bottom, vertical):
        return ComponentExtent(500, width, height, bottom, bottom + height, vertical)

    assert classify_extent(ext(0.3, 4.0, 0.1, 1.0), 6.0) == "pole"
    assert classify_extent(ext(0.3, 2.5, 0.1, 1.0), 6.0) is None  # too short for a pole
    assert classify_extent(ext(8.0, 4.0, 0.1, 0.9), 6.0) == "building"
    assert classify_extent(ext(8.0, 4.0, 0.1, 0.4), 6.0) is None  # large but not vertical
    assert classify_extent(ext(4.5, 1.5, 0.2, 0.6), 6.0) is None  # a car-sized box
    assert classify_extent(ext(4.0, 3.0, 2.0, 0.3), 6.0) == "tree"
    assert classify_extent(ext(4.0, 3.0, 0.6, 0.3), 6.0) is None  # 0.5 + 0.04 * 6 = 0.74 m
    assert classify_extent(ext(12.0, 3.0, 2.0, 0.3), 6.0) is None  # too wide for a crown
    assert classify_extent(ext(float("nan"), float("nan"), 0, 0), 6.0) is None


def test_semantic_instances_split_one_class_at_depth_jumps():
    cid = np.zeros((20, 40), np.int32)
    cid[2:18, 2:38] = 2  # "building"
    depth = np.full(cid.shape, 30.0)
    depth[:, 20:] = 40.0  # two facades at different depths
    score = np.full(cid.shape, 0.8)
    avail = np.ones(cid.shape, bool)
    avail[2:6, 2:6] = False  # taken by a detection
    inst = semantic_instances(cid, score, depth, avail, ["building", "tree"])
    assert [c for _, c, _ in inst] == ["building", "building"]
    assert inst[0][0].sum() == 16 * 18 - 16 and inst[1][0].sum() == 16 * 18
    assert inst[0][2] == pytest.approx(0.8)
    with pytest.raises(ValueError, match="not an object class"):
        semantic_instances(cid, score, depth, avail, ["ground"])
