"""Bounding boxes of an id image, against a plain per-id reference."""

import numpy as np

from meshtwin.perception.base import boxes_from_masks


def _reference(instance_id):
    out = {}
    for k in np.unique(instance_id[instance_id > 0]).tolist():
        rows, cols = np.nonzero(instance_id == k)
        out[k] = (float(cols.min()), float(rows.min()), cols.max() + 1.0, rows.max() + 1.0)
    return out


def test_a_single_pixel_spans_its_edges():
    img = np.zeros((4, 5), dtype=np.int32)
    img[2, 3] = 9
    assert boxes_from_masks(img) == {9: (3.0, 2.0, 4.0, 3.0)}
    assert boxes_from_masks(np.zeros((3, 3), dtype=np.int32)) == {}


def test_random_id_images_match_the_reference():
    rng = np.random.default_rng(0)
    for _ in range(100):
        h, w = rng.integers(1, 30, 2)
        ids = rng.choice([3, 7, 1000, 2**30], size=(h, w)) * (rng.random((h, w)) < 0.3)
        assert boxes_from_masks(ids) == _reference(ids)
