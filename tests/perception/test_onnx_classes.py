"""Class-name tables (COCO, semantic models) and the SemanticModel wrapper."""

import subprocess
import sys

import numpy as np
import pytest

from meshtwin.classes import CLASS_IDS, CLASSES
from meshtwin.perception import rules
from meshtwin.perception.base import PerceptionError
from meshtwin.perception.coco import COCO80_NAMES, COCO_TO_MESHTWIN, detector_class_to_meshtwin
from meshtwin.perception.onnx import SemanticModel
from meshtwin.perception.rules import (
    SEMANTIC_TO_MESHTWIN,
    semantic_class_ids,
    semantic_to_meshtwin,
)

from .onnx_graphs import CITYSCAPES_NAMES, constant_model

CITYSCAPES = CITYSCAPES_NAMES


def test_coco_names_and_mapping():
    assert len(COCO80_NAMES) == 80 and len(set(COCO80_NAMES)) == 80
    assert (COCO80_NAMES[0], COCO80_NAMES[2], COCO80_NAMES[79]) == ("person", "car", "toothbrush")
    assert set(COCO_TO_MESHTWIN) <= set(COCO80_NAMES)
    assert set(COCO_TO_MESHTWIN.values()) <= set(CLASSES) - {"none", "ground"}
    expected = {
        "person": "person",
        "bicycle": "person",  # a rider
        "motorcycle": "person",
        "car": "car",
        "bus": "bus",
        "truck": "truck",
        "traffic light": "sign",
        "stop sign": "sign",
        "parking meter": "sign",
        "fire hydrant": "pole",
        "potted plant": "tree",
    }
    assert {n: detector_class_to_meshtwin(n) for n in expected} == expected
    assert detector_class_to_meshtwin("train") is None
    assert detector_class_to_meshtwin("dog") is None
    # A detector trained on meshtwin's own classes maps to itself.
    assert detector_class_to_meshtwin("van") == "van"
    assert detector_class_to_meshtwin("Traffic_Light") == "sign"
    assert detector_class_to_meshtwin("ground") is None


def test_semantic_names_map_cityscapes():
    got = {n: semantic_to_meshtwin(n) for n in CITYSCAPES}
    assert got["building"] == got["wall"] == got["fence"] == "building"
    assert got["pole"] == "pole" and got["traffic sign"] == got["traffic light"] == "sign"
    assert got["vegetation"] == "tree" and got["sky"] == "none"
    assert got["road"] == got["sidewalk"] == got["terrain"] == "ground"
    assert got["car"] == "car" and got["rider"] == "person"
    assert all(v in CLASSES for v in SEMANTIC_TO_MESHTWIN.values())
    assert semantic_to_meshtwin("Traffic-Sign") == "sign"
    assert semantic_to_meshtwin("ceiling") is None
    ids = semantic_class_ids(np.array([[2, 10], [8, 0]]), CITYSCAPES)
    np.testing.assert_array_equal(ids, [[CLASS_IDS["building"], 0], [CLASS_IDS["tree"], 1]])
    assert semantic_class_ids(np.array([1]), ["sidewalk", "ceiling"]).tolist() == [-1]
    with pytest.raises(ValueError, match=r"values must lie in \[0, 18\]"):
        semantic_class_ids(np.array([19]), CITYSCAPES)


def _logits(h=27, w=48):
    lab = np.zeros((h, w), np.int64)  # road
    lab[:8] = 10  # sky
    lab[8:20, 10:30] = 2  # building
    logits = np.full((1, len(CITYSCAPES), h, w), -4.0, np.float32)
    np.put_along_axis(logits[0], lab[None], 4.0, axis=0)
    return logits


def test_semantic_model_predicts_labels_at_image_size(tmp_path):
    path = constant_model(
        tmp_path / "seg.onnx",
        {"input": (1, 3, 27, 48)},
        {"logits": _logits()},
        {"names": str(list(CITYSCAPES))},
    )
    model = SemanticModel(path)
    assert model.class_names == CITYSCAPES
    pred = model.predict(np.zeros((54, 96, 3), np.uint8))
    assert pred.labels.shape == (54, 96)
    assert pred.labels[5, 50] == 10 and pred.labels[30, 40] == 2 and pred.labels[50, 5] == 0
    assert np.all((pred.score > 0) & (pred.score <= 1))
    assert pred.score[30, 40] == pytest.approx(1 / (1 + 18 * np.exp(-8.0)), rel=1e-5)


def test_semantic_model_errors(tmp_path):
    path = constant_model(tmp_path / "seg.onnx", {"input": (1, 3, 27, 48)}, {"logits": _logits()})
    with pytest.raises(
        PerceptionError, match=r"seg\.onnx: .*no 'names' metadata; pass class_names"
    ):
        SemanticModel(path)
    with pytest.raises(PerceptionError, match=r"expected an output of shape \(1, 3, h, w\)"):
        SemanticModel(path, class_names=["road", "sky", "building"])
    assert SemanticModel(path, class_names=CITYSCAPES).class_names[2] == "building"


def test_rules_do_not_import_the_onnx_package():
    # Dependencies go one way: meshtwin.perception.onnx uses rules, rules never the backend.
    code = "import sys, meshtwin.perception.rules; print('meshtwin.perception.onnx' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert not hasattr(rules, "SemanticModel")
