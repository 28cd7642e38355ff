"""Segment Anything: encoder preprocessing, box prompts, low-res mask post-processing, loading."""

import numpy as np
import pytest

from meshtwin.perception.base import PerceptionError
from meshtwin.perception.onnx import (
    SAM_PIXEL_MEAN,
    SAM_PIXEL_STD,
    SamSegmenter,
    sam_box_prompt,
    sam_lowres_to_image,
    sam_preprocess,
    sam_resized_size,
)

from .onnx_graphs import SAM_DECODER_INPUTS, sam_decoder_model, sam_encoder_model

H, W = 54, 96  # resized to 576 x 1024 in SAM's frame


def _low_res():
    """Logits +5 on the low-res cells of image rect [24, 12, 72, 42] (u, v), -5 elsewhere."""
    lr = np.full((256, 256), -5.0, np.float32)
    lr[32:112, 64:192] = 5.0  # rows 12..42 and cols 24..72 scaled by 1024/96, then by 1/4
    return lr


def _rect():
    m = np.zeros((H, W), bool)
    m[12:42, 24:72] = True
    return m


def test_resized_size_matches_resize_longest_side():
    assert sam_resized_size((540, 960)) == (576, 1024)
    assert sam_resized_size((H, W)) == (576, 1024)
    assert sam_resized_size((1024, 512)) == (1024, 512)


def test_pixel_stats_are_segment_anythings():
    # Derived from the ImageNet statistics; equal to segment-anything 1.0's literals.
    assert SAM_PIXEL_MEAN == (123.675, 116.28, 103.53)
    assert SAM_PIXEL_STD == (58.395, 57.12, 57.375)


def test_preprocess_normalises_and_pads_bottom_right():
    img = np.full((H, W, 3), 200, np.uint8)
    x = sam_preprocess(img)
    assert x.shape == (1, 3, 1024, 1024) and x.dtype == np.float32
    expected = (200 - np.array(SAM_PIXEL_MEAN)) / np.array(SAM_PIXEL_STD)
    np.testing.assert_allclose(x[0, :, :576, :].mean(axis=(1, 2)), expected, rtol=1e-5)
    assert np.all(x[0, :, 576:, :] == 0)


def test_box_prompt_is_in_the_1024_frame_with_corner_labels():
    coords, labels = sam_box_prompt([24, 12, 72, 42], (H, W))
    s = 1024 / 96
    np.testing.assert_allclose(coords, [[[24 * s, 12 * s], [72 * s, 42 * s], [0, 0]]], rtol=1e-6)
    np.testing.assert_array_equal(labels, [[2, 3, -1]])
    assert coords.dtype == labels.dtype == np.float32


def test_lowres_mask_is_mapped_back_to_the_image():
    np.testing.assert_array_equal(sam_lowres_to_image(_low_res(), (H, W)), _rect())
    # The same low-res grid read for a 540 x 960 image (10x): the rect scales with it.
    big = sam_lowres_to_image(_low_res(), (540, 960))
    rows, cols = np.flatnonzero(big.any(1)), np.flatnonzero(big.any(0))
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == (120, 420, 240, 720)
    with pytest.raises(PerceptionError, match=r"one mask of shape \(h, w\)"):
        sam_lowres_to_image(np.zeros((1, 256, 256)), (H, W))


def _decoder(path, inputs=SAM_DECODER_INPUTS, low_name="low_res_masks"):
    return sam_decoder_model(path, _low_res(), inputs, low_name)


def _encoder(path, inputs=None):
    return sam_encoder_model(path, inputs)


def test_segmenter_recovers_the_crafted_low_res_mask(tmp_path):
    sam = SamSegmenter(_encoder(tmp_path / "enc.onnx"), _decoder(tmp_path / "dec.onnx"))
    img = np.full((H, W, 3), 100, np.uint8)
    assert sam.embed(img).shape == (1, 256, 64, 64)
    masks = sam.segment(img, [[20, 10, 80, 45], [0, 0, 10, 10]])
    assert len(masks) == 2
    np.testing.assert_array_equal(masks[0], _rect())
    assert sam.segment(img, np.zeros((0, 4))) == []


def test_segmenter_with_a_preprocessing_encoder_and_no_orig_im_size(tmp_path):
    inputs = {k: v for k, v in SAM_DECODER_INPUTS.items() if k != "orig_im_size"}
    sam = SamSegmenter(
        _encoder(tmp_path / "enc.onnx", {"input_image": ("h", "w", 3)}),
        _decoder(tmp_path / "dec.onnx", inputs),
    )
    (mask,) = sam.segment(np.zeros((H, W, 3), np.uint8), [[20, 10, 80, 45]])
    np.testing.assert_array_equal(mask, _rect())


def test_segmenter_interface_errors(tmp_path):
    enc = _encoder(tmp_path / "enc.onnx")
    partial = {k: v for k, v in SAM_DECODER_INPUTS.items() if k != "mask_input"}
    with pytest.raises(PerceptionError) as err:
        SamSegmenter(enc, _decoder(tmp_path / "sam_decoder.onnx", partial))
    msg = str(err.value)
    assert msg.startswith("sam_decoder.onnx: expected inputs ['has_mask_input', 'image_embeddings'")
    assert "got 'image_embeddings' (1, 256, 64, 64), 'point_coords' (1, num_points, 2)" in msg
    with pytest.raises(PerceptionError, match=r"an output 'low_res_masks'.*got 'masks'"):
        SamSegmenter(enc, _decoder(tmp_path / "d2.onnx", low_name="low_res"))
    bad_enc = _encoder(tmp_path / "e2.onnx", {"x": (1, 1024, 1024)})
    with pytest.raises(PerceptionError, match=r"e2\.onnx: expected one input .* got 'x'"):
        SamSegmenter(bad_enc, _decoder(tmp_path / "d3.onnx"))
    with pytest.raises(PerceptionError, match=r"vit_b_encoder\.onnx: SAM encoder file not found"):
        SamSegmenter(tmp_path / "vit_b_encoder.onnx", tmp_path / "d3.onnx")
