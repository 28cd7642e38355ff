"""OnnxPerception: depth + detections + masks + semantic or rule classes, on stub graphs."""

import numpy as np
import pytest

from meshtwin.camera import pixel_centres, pixel_to_ray
from meshtwin.classes import CLASS_IDS
from meshtwin.perception.base import PerceptionError, PerceptionResult
from meshtwin.perception.onnx import (
    DepthModel,
    OnnxPerception,
    SamSegmenter,
    SemanticModel,
    YoloDetector,
)
from meshtwin.perception.rules import RULE_SCORE

from .onnx_graphs import (
    CITYSCAPES_NAMES,
    constant_model,
    disparity_from_range,
    raycast,
    sam_decoder_model,
    sam_encoder_model,
    street_camera,
    to_letterbox_cxcywh,
    unit_coeffs,
    yolo_output0,
    yolo_protos,
)

A, B = -0.21 / 37, 1 / 37
CAM = street_camera(96, 54)
GAIN, PAD = 64 / 96, (0, 14)


def _sam(tmp_path):
    """SAM stubs whose low-res mask is image rect [24, 12, 72, 42] (see test_onnx_sam)."""
    low = np.full((256, 256), -5.0, np.float32)
    low[32:112, 64:192] = 5.0
    enc = sam_encoder_model(tmp_path / "enc.onnx")
    return SamSegmenter(enc, sam_decoder_model(tmp_path / "dec.onnx", low))


def _depth_model(tmp_path, camera, shapes, name="depth.onnx"):
    rng, hit = raycast(camera, shapes)
    disp = disparity_from_range(rng, camera, A, B)
    h, w = rng.shape
    path = constant_model(tmp_path / name, {"image": (1, 3, h, w)}, {"depth": disp[None]})
    return DepthModel(path), rng, hit


def _image(camera):
    k = camera.intrinsics
    return np.full((k.height_px, k.width_px, 3), 120, np.uint8)


def _detector(tmp_path, boxes, classes, scores, coeffs=None, protos=None, name="yolo.onnx"):
    out = yolo_output0(
        [to_letterbox_cxcywh(b, GAIN, PAD) for b in boxes], classes, scores, coeffs=coeffs
    )
    outputs = {"output0": out} if protos is None else {"output0": out, "output1": protos}
    return YoloDetector(constant_model(tmp_path / name, {"images": (1, 3, 64, 64)}, outputs))


def _bbox(mask, grow=0):
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    return [cols[0] - grow, rows[0] - grow, cols[-1] + 1 + grow, rows[-1] + 1 + grow]


def test_detector_only_masks_come_from_the_box_and_depth_components(tmp_path):
    car = ("box", (6.0, -1.5, 0.0), (10.5, 1.5, 1.6))
    depth, rng, hit = _depth_model(tmp_path, CAM, [car])
    car_px = hit == 1
    det = _detector(tmp_path, [_bbox(car_px, grow=2), [70, 30, 90, 50]], [2, 16], [0.9, 0.8])
    out = OnnxPerception(depth, det, camera=CAM).run_detailed(_image(CAM))
    res = out.result
    assert isinstance(res, PerceptionResult) and res.backend == "onnx"
    assert res.depth_kind == "range" and res.shape == (54, 96)
    (inst,) = res.instances
    assert (inst.instance_id, inst.class_name, inst.score) == (1, "car", pytest.approx(0.9))
    np.testing.assert_allclose(inst.box_xyxy_px, _bbox(car_px, grow=2), atol=1e-3)
    mask = res.instance_id == 1
    assert not (mask & ~car_px).any()  # no ground or sky inside the box is taken
    # Lost: the lowest row (inside the 4 % ground band) and the far roof rows, which at this
    # low resolution are seen so obliquely that each row is > 5 % farther than the one below.
    assert mask[car_px].mean() > 0.75
    assert dict(out.summary) == {
        "detections": 2,
        "detections_mapped": 1,
        "unmapped": 1,
        "semantic_instances": 0,
        "rule_classified": 0,
        "unclassified": 0,
        "instances": 1,
    }
    assert dict(out.unmapped_classes) == {"dog": 1}
    np.testing.assert_allclose(res.depth_m[car_px], rng[car_px], rtol=0.02)
    assert np.all(np.isinf(res.depth_m[hit == -1]))  # sky
    assert np.all(np.isinf(res.depth_m[rng > 210]))  # beyond max_range_m = 200 m
    assert np.all(np.isfinite(res.depth_m[rng < 190]))


def test_seg_masks_are_painted_by_descending_score(tmp_path):
    depth, _, _ = _depth_model(tmp_path, CAM, [])
    protos = yolo_protos([(5, 10, 2, 8), (7, 10, 6, 10)])
    det = _detector(
        tmp_path,
        [[10, 7, 50, 41], [34, 19, 62, 41]],
        [2, 0],
        [0.9, 0.95],
        coeffs=[unit_coeffs(0), unit_coeffs(1)],
        protos=protos,
    )
    res = OnnxPerception(depth, det, camera=CAM).run(_image(CAM))
    assert [(i.instance_id, i.class_name) for i in res.instances] == [(1, "person"), (2, "car")]
    person = res.instance_id == 1
    car = res.instance_id == 2
    rows, cols = np.flatnonzero(person.any(1)), np.flatnonzero(person.any(0))
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (21, 39, 36, 60)
    rows, cols = np.flatnonzero(car.any(1)), np.flatnonzero(car.any(0))
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (9, 39, 12, 48)
    assert car[30, 20] and not car[30, 45] and person[30, 45]  # the overlap went to the person


def test_sam_masks_are_used_when_a_segmenter_is_given(tmp_path):
    depth, _, _ = _depth_model(tmp_path, CAM, [])
    det = _detector(tmp_path, [[20, 10, 80, 45]], [7], [0.7])
    res = OnnxPerception(depth, det, _sam(tmp_path), camera=CAM).run(_image(CAM))
    assert [i.class_name for i in res.instances] == ["truck"]
    expected = np.zeros((54, 96), bool)
    expected[12:42, 24:72] = True
    np.testing.assert_array_equal(res.instance_id == 1, expected)


def test_geometric_rules_classify_what_no_detector_saw(tmp_path):
    cam = street_camera(320, 180)
    pole = ("cylinder", (8.0, 0.5), 0.2, 0.0, 7.0)
    wall = ("box", (25.0, -14.0, 0.0), (26.0, -2.0, 9.0))
    crown = ("sphere", (14.0, 7.0, 6.0), 2.5)
    depth, _, hit = _depth_model(tmp_path, cam, [pole, wall, crown])
    out = OnnxPerception(depth, camera=cam).run_detailed(_image(cam))
    res = out.result
    assert out.summary["rule_classified"] == 3 and out.summary["detections"] == 0
    assert dict(out.rule_classes) == {"pole": 1, "building": 1, "tree": 1}
    assert [i.instance_id for i in res.instances] == [1, 2, 3]
    assert all(i.score == RULE_SCORE for i in res.instances)
    by_class = {i.class_name: res.instance_id == i.instance_id for i in res.instances}
    for name, k in (("pole", 1), ("building", 2), ("tree", 3)):
        m = by_class[name]
        assert (hit[m] == k).mean() > 0.99 and m[hit == k].mean() > 0.8


def test_semantic_model_adds_classes_and_sky(tmp_path):
    wall = ("box", (10.0, -5.0, 0.0), (11.0, 5.0, 5.0))
    rng, hit = raycast(CAM, [wall])
    cos = pixel_to_ray(pixel_centres(CAM.intrinsics), CAM.intrinsics)[..., 2]
    z = np.where(np.isfinite(rng), rng * cos, 80.0)  # a metric model never says inf
    depth = DepthModel(
        constant_model(tmp_path / "m.onnx", {"image": (1, 3, 54, 96)}, {"depth": z[None]}),
        kind="metric",
    )
    lab = np.select([hit == -1, hit == 1], [10, 2], 0)  # sky, building, road
    logits = np.full((1, len(CITYSCAPES_NAMES), 54, 96), -3.0, np.float32)
    np.put_along_axis(logits[0], lab[None], 3.0, axis=0)
    sem = SemanticModel(
        constant_model(tmp_path / "s.onnx", {"x": (1, 3, 54, 96)}, {"y": logits}),
        class_names=CITYSCAPES_NAMES,
    )
    out = OnnxPerception(depth, semantic=sem, camera=CAM).run_detailed(_image(CAM))
    res = out.result
    (inst,) = res.instances
    assert inst.class_name == "building" and 0.9 < inst.score <= 1.0
    np.testing.assert_array_equal(res.instance_id == 1, hit == 1)
    assert out.summary["semantic_instances"] == 1 and out.summary["rule_classified"] == 0
    assert np.all(np.isinf(res.depth_m[hit == -1]))  # sky from the semantic model
    np.testing.assert_allclose(res.depth_m[hit == 1], rng[hit == 1], rtol=1e-5)
    assert CLASS_IDS[inst.class_name] == 2


def test_input_errors(tmp_path):
    depth, _, _ = _depth_model(tmp_path, CAM, [])
    p = OnnxPerception(depth, camera=CAM)
    with pytest.raises(PerceptionError) as err:
        p.run(np.zeros((27, 48, 3), np.uint8))
    assert str(err.value) == "image: got 48x27 px, but the camera intrinsics are 96x54 px"
    with pytest.raises(
        PerceptionError, match=r"shape \(H, W, 3\) and dtype uint8, got shape \(54, 96\)"
    ):
        p.run(np.zeros((54, 96), np.uint8))
    with pytest.raises(PerceptionError, match="pass a detector too"):
        OnnxPerception(depth, segmenter=_sam(tmp_path), camera=CAM)
    with pytest.raises(PerceptionError, match=r"expected a meshtwin\.camera\.Camera"):
        OnnxPerception(depth, camera=CAM.intrinsics)
