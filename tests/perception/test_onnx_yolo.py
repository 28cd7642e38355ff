"""YOLOv8 / YOLO11 detector: letterbox, decoding, NMS, seg masks, end-to-end exports, loading."""

import numpy as np
import pytest

from meshtwin.perception.base import PerceptionError
from meshtwin.perception.coco import COCO80_NAMES
from meshtwin.perception.onnx import (
    YoloDetector,
    decode_yolo,
    letterbox,
    nms,
    parse_class_names,
)

from .onnx_graphs import constant_model, to_letterbox_cxcywh, yolo_output0, yolo_protos

H, W = 54, 96  # a 16:9 image, letterboxed into a 64 x 64 input
GAIN, PAD = 64 / 96, (0, 14)
CAR = [10.0, 8.0, 40.0, 30.0]
PERSON = [60.0, 20.0, 70.0, 50.0]


def _image(value=90):
    rng = np.random.default_rng(0)
    return rng.integers(value - 20, value + 20, size=(H, W, 3), dtype=np.uint8)


def _boxes_output(num_classes=80, coeffs=None):
    boxes = [to_letterbox_cxcywh(b, GAIN, PAD) for b in (CAR, PERSON)]
    return yolo_output0(boxes, [2, 0], [0.9, 0.8], num_classes, 84, coeffs)


def test_letterbox_of_a_non_square_image():
    img = _image()
    tensor, gain, pad = letterbox(img, (64, 64))
    assert tensor.shape == (1, 3, 64, 64) and tensor.dtype == np.float32
    assert gain == pytest.approx(GAIN) and pad == PAD
    np.testing.assert_allclose(tensor[0, :, :14], 114 / 255)  # top padding
    np.testing.assert_allclose(tensor[0, :, 50:], 114 / 255)  # bottom padding: 64 - 14 - 36
    content = tensor[0, :, 14:50]
    assert not np.allclose(content, 114 / 255)
    assert content.min() >= 69 / 255 - 1e-6 and content.max() <= 110 / 255 + 1e-6
    # Channel order stays RGB: a red image is red in channel 0.
    red = np.zeros((H, W, 3), np.uint8)
    red[..., 0] = 255
    t, _, _ = letterbox(red, (64, 64))
    np.testing.assert_allclose(t[0, 0, 14:50], 1.0)
    np.testing.assert_allclose(t[0, 1, 14:50], 0.0)


def test_decode_recovers_boxes_classes_and_undoes_the_letterbox():
    dets = decode_yolo(_boxes_output(), 0.25, 0.5, GAIN, PAD, (H, W))
    assert [d.class_index for d in dets] == [2, 0]
    assert [d.score for d in dets] == pytest.approx([0.9, 0.8])
    np.testing.assert_allclose(dets[0].box_xyxy, CAR, atol=1e-4)
    np.testing.assert_allclose(dets[1].box_xyxy, PERSON, atol=1e-4)
    assert all(d.mask is None for d in dets)


def test_decode_applies_the_confidence_threshold_and_clips_to_the_image():
    out = _boxes_output()
    assert [d.class_index for d in decode_yolo(out, 0.85, 0.5, GAIN, PAD, (H, W))] == [2]
    wide = yolo_output0([to_letterbox_cxcywh([-10, -5, 30, 70], GAIN, PAD)], [5], [0.7])
    (d,) = decode_yolo(wide, 0.25, 0.5, GAIN, PAD, (H, W))
    np.testing.assert_allclose(d.box_xyxy, [0, 0, 30, H], atol=1e-4)


def test_nms_removes_duplicates_and_keeps_separate_boxes():
    boxes = [[0, 0, 10, 10], [20, 20, 30, 30], [1, 0, 11, 10], [0, 0, 10, 10]]
    scores = [0.9, 0.7, 0.8, 0.3]
    np.testing.assert_array_equal(nms(boxes, scores, 0.5), [0, 1])
    # IoU of the first two overlapping boxes is 90 / 110 = 0.82: kept at a higher threshold.
    np.testing.assert_array_equal(nms(boxes, scores, 0.85), [0, 2, 1])
    assert nms(np.zeros((0, 4)), [], 0.5).size == 0


def test_decode_nms_is_class_wise():
    box = to_letterbox_cxcywh(CAR, GAIN, PAD)
    nudged = to_letterbox_cxcywh([11, 8, 41, 30], GAIN, PAD)
    same = yolo_output0([box, nudged], [2, 2], [0.9, 0.6])
    assert len(decode_yolo(same, 0.25, 0.5, GAIN, PAD, (H, W))) == 1
    other = yolo_output0([box, nudged], [2, 7], [0.9, 0.6])
    assert [d.class_index for d in decode_yolo(other, 0.25, 0.5, GAIN, PAD, (H, W))] == [2, 7]


def _protos():
    """Prototype 0 is +10 on the cells covering image rect [12, 9, 48, 39], -10 elsewhere."""
    return yolo_protos([(5, 10, 2, 8)])  # letterboxed y 20..40, x 8..32 at stride 4


def _rect(x1, y1, x2, y2):
    m = np.zeros((H, W), bool)
    m[y1:y2, x1:x2] = True
    return m


def _assert_rect_mask(mask, rect):
    """The mask fills the rectangle up to its bilinearly rounded corners (3 px each)."""
    assert not (mask & ~rect).any()
    assert (rect & ~mask).sum() <= 12
    rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
    rrows, rcols = np.flatnonzero(rect.any(1)), np.flatnonzero(rect.any(0))
    assert (rows[0], rows[-1], cols[0], cols[-1]) == (rrows[0], rrows[-1], rcols[0], rcols[-1])


def test_seg_masks_from_crafted_protos_and_coefficients():
    coeff = np.zeros(32)
    coeff[0] = 1.0
    boxes = [to_letterbox_cxcywh(b, GAIN, PAD) for b in ([10, 7, 50, 41], [20, 15, 40, 30])]
    out = yolo_output0(boxes, [2, 0], [0.9, 0.8], coeffs=[coeff, coeff])
    assert out.shape == (1, 116, 84)
    dets = decode_yolo(out, 0.25, 0.5, GAIN, PAD, (H, W), _protos(), input_size=(64, 64))
    assert len(dets) == 2
    _assert_rect_mask(dets[0].mask, _rect(12, 9, 48, 39))
    # The second box crops the same prototype mask (sharp corners: the box cuts them).
    np.testing.assert_array_equal(dets[1].mask, _rect(20, 15, 40, 30))
    # Default input size: prototypes at stride 4.
    again = decode_yolo(out, 0.25, 0.5, GAIN, PAD, (H, W), _protos())
    np.testing.assert_array_equal(again[0].mask, dets[0].mask)


def test_end_to_end_output_is_decoded_without_nms():
    out = np.zeros((1, 300, 6), np.float32)
    lb = lambda b: [b[0] * GAIN, b[1] * GAIN + 14, b[2] * GAIN, b[3] * GAIN + 14]  # noqa: E731
    out[0, 0] = [*lb(CAR), 0.9, 2]
    out[0, 1] = [*lb([11, 8, 41, 30]), 0.7, 2]  # overlapping, same class: still kept
    out[0, 2] = [*lb(PERSON), 0.1, 0]  # below conf
    dets = decode_yolo(out, 0.25, 0.5, GAIN, PAD, (H, W))
    assert [d.class_index for d in dets] == [2, 2]
    np.testing.assert_allclose(dets[0].box_xyxy, CAR, atol=1e-4)
    with pytest.raises(PerceptionError, match="layout"):
        decode_yolo(out, 0.25, 0.5, GAIN, PAD, (H, W), layout="rows")


def test_parse_class_names():
    assert parse_class_names("{0: 'person', 1: 'car'}") == ("person", "car")
    assert parse_class_names("['a', 'b']") == ("a", "b")
    with pytest.raises(PerceptionError, match=r"0\.\.n-1"):
        parse_class_names("{1: 'car'}", "m.onnx")
    with pytest.raises(PerceptionError, match=r"m\.onnx: metadata 'names'"):
        parse_class_names("person, car", "m.onnx")


# --- YoloDetector on stub graphs ------------------------------------------------------------------


def test_detector_reads_class_names_from_metadata(tmp_path):
    names = "{0: 'person', 1: 'bicycle', 2: 'car'}"
    out = _boxes_output(num_classes=3)
    path = constant_model(
        tmp_path / "yolo.onnx",
        {"images": (1, 3, 64, 64)},
        {"output0": out},
        {"names": names, "task": "detect"},
    )
    det = YoloDetector(path)
    assert det.class_names == ("person", "bicycle", "car")
    assert det.input_size == (64, 64) and not det.is_segmentation
    dets = det.detect(_image())
    assert [det.class_name(d.class_index) for d in dets] == ["car", "person"]
    np.testing.assert_allclose(dets[0].box_xyxy, CAR, atol=1e-3)


def test_detector_falls_back_to_coco_names(tmp_path):
    path = constant_model(
        tmp_path / "y.onnx", {"images": (1, 3, 64, 64)}, {"output0": _boxes_output()}
    )
    det = YoloDetector(path, conf=0.5)
    assert det.class_names == COCO80_NAMES
    assert det.class_name(2) == "car" and det.class_name(99) == "class_99"
    assert len(det.detect(_image())) == 2


def test_segmentation_detector(tmp_path):
    coeff = np.zeros(32)
    coeff[0] = 1.0
    box = to_letterbox_cxcywh([10, 7, 50, 41], GAIN, PAD)
    out = yolo_output0([box], [2], [0.9], coeffs=[coeff])
    path = constant_model(
        tmp_path / "seg.onnx",
        {"images": (1, 3, 64, 64)},
        {"output0": out, "output1": _protos()},
    )
    det = YoloDetector(path)
    assert det.is_segmentation and det.num_mask_coeffs == 32
    (d,) = det.detect(_image())
    _assert_rect_mask(d.mask, _rect(12, 9, 48, 39))


def test_dynamic_input_size_comes_from_metadata(tmp_path):
    path = constant_model(
        tmp_path / "dyn.onnx",
        {"images": ("batch", 3, "height", "width")},
        {"output0": _boxes_output()},
        {"imgsz": "[64, 64]"},
    )
    det = YoloDetector(path)
    assert det.input_size == (64, 64)
    np.testing.assert_allclose(det.detect(_image())[1].box_xyxy, PERSON, atol=1e-3)


def test_end_to_end_detector(tmp_path):
    out = np.zeros((1, 300, 6), np.float32)
    out[0, 0] = [CAR[0] * GAIN, CAR[1] * GAIN + 14, CAR[2] * GAIN, CAR[3] * GAIN + 14, 0.8, 2]
    path = constant_model(tmp_path / "e2e.onnx", {"images": (1, 3, 64, 64)}, {"output0": out})
    det = YoloDetector(path)
    assert det.layout == "end2end"
    (d,) = det.detect(_image())
    assert d.class_index == 2
    np.testing.assert_allclose(d.box_xyxy, CAR, atol=1e-3)


def test_wrong_input_is_named_with_expected_and_actual(tmp_path):
    path = constant_model(
        tmp_path / "detector.onnx", {"input": (1, 3, 224, 224)}, {"output0": _boxes_output()}
    )
    with pytest.raises(PerceptionError) as err:
        YoloDetector(path)
    assert str(err.value) == (
        "detector.onnx: expected an input named 'images' of shape (1, 3, H, W), "
        "got 'input' (1, 3, 224, 224)"
    )
    nhwc = constant_model(
        tmp_path / "nhwc.onnx", {"images": (1, 64, 64, 3)}, {"output0": _boxes_output()}
    )
    with pytest.raises(PerceptionError, match=r"got 'images' \(1, 64, 64, 3\)"):
        YoloDetector(nhwc)


def test_wrong_outputs_are_named(tmp_path):
    path = constant_model(
        tmp_path / "d.onnx", {"images": (1, 3, 64, 64)}, {"boxes": np.zeros((1, 4, 10))}
    )
    with pytest.raises(PerceptionError, match=r"named 'output0'.*got 'boxes' \(1, 4, 10\)"):
        YoloDetector(path)


def test_class_count_must_match_the_names(tmp_path):
    path = constant_model(
        tmp_path / "d.onnx",
        {"images": (1, 3, 64, 64)},
        {"output0": _boxes_output()},
        {"names": "{0: 'person', 1: 'car', 2: 'bus'}"},
    )
    with pytest.raises(PerceptionError, match=r"80 class channels .* metadata 'names' gives 3"):
        YoloDetector(path)
    assert len(YoloDetector(path, class_names=COCO80_NAMES).class_names) == 80


def test_missing_model_file_is_named(tmp_path):
    with pytest.raises(PerceptionError, match=r"yolo11n\.onnx: YOLO detector file not found"):
        YoloDetector(tmp_path / "yolo11n.onnx")
