"""Segment Anything v1 (:class:`SamSegmenter`): ONNX encoder + decoder prompted with boxes.

Pre- and post-processing follow segment-anything 1.0 (``ResizeLongestSide``,
``Sam.postprocess_masks``): :func:`sam_preprocess`, :func:`sam_box_prompt`,
:func:`sam_lowres_to_image`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import IMAGENET_MEAN, IMAGENET_STD
from meshtwin.perception._ort import format_shape, is_static, load_session, run
from meshtwin.perception.base import PerceptionError
from meshtwin.perception.onnx._common import (
    _check_image,
    _dim_ok,
    _normalise_nchw,
    resample_bilinear,
    resize_bilinear,
)

__all__ = [
    "SAM_EMBED_DIM",
    "SAM_EMBED_GRID_PX",
    "SAM_LONG_SIDE_PX",
    "SAM_LOW_RES_PX",
    "SAM_PIXEL_MEAN",
    "SAM_PIXEL_STD",
    "SamSegmenter",
    "sam_box_prompt",
    "sam_lowres_to_image",
    "sam_preprocess",
    "sam_resized_size",
]

#: Segment Anything v1: long side of the encoder frame [px] and its pixel mean/std (0-255 RGB):
#: the ImageNet statistics times 255, i.e. segment-anything's (123.675, 116.28, 103.53) and
#: (58.395, 57.12, 57.375); rounded to 3 decimals so that the floats equal those literals.
SAM_LONG_SIDE_PX: int = 1024
SAM_PIXEL_MEAN: tuple[float, float, float] = tuple(round(255.0 * v, 3) for v in IMAGENET_MEAN)
SAM_PIXEL_STD: tuple[float, float, float] = tuple(round(255.0 * v, 3) for v in IMAGENET_STD)
#: SAM decoder's mask prior size and embedding channels.
SAM_LOW_RES_PX: int = 256
SAM_EMBED_DIM: int = 256
#: Side of SAM v1's image-embedding grid (SAM_LONG_SIDE_PX / 16) [embedding px].
SAM_EMBED_GRID_PX: int = 64


def sam_resized_size(
    image_hw: tuple[int, int], long_side_px: int = SAM_LONG_SIDE_PX
) -> tuple[int, int]:
    """Size (h, w) [px] of the image resized so that its long side is ``long_side_px``.

    Same rounding as ``ResizeLongestSide.get_preprocess_shape``: (576, 1024) for 540 x 960.
    """
    h, w = (int(v) for v in image_hw)
    scale = long_side_px / max(h, w)
    return int(h * scale + 0.5), int(w * scale + 0.5)


def sam_preprocess(image: ArrayLike, long_side_px: int = SAM_LONG_SIDE_PX) -> NDArray:
    """SAM v1 encoder input: long side resized to 1024, normalised on 0-255, padded.

    Parameters
    ----------
    image : array_like, shape (H, W, 3), uint8

    Returns
    -------
    ndarray, shape (1, 3, long_side_px, long_side_px), float32
        (rgb - SAM_PIXEL_MEAN) / SAM_PIXEL_STD in the top-left (h, w) of
        :func:`sam_resized_size`; zeros in the bottom/right padding.
    """
    img = _check_image(image)
    nh, nw = sam_resized_size(img.shape[:2], long_side_px)
    x = _normalise_nchw(resize_bilinear(img, (nh, nw)), SAM_PIXEL_MEAN, SAM_PIXEL_STD)
    out = np.zeros((1, 3, long_side_px, long_side_px), dtype=np.float32)
    out[:, :, :nh, :nw] = x
    return out


def sam_box_prompt(
    box_xyxy: ArrayLike, image_hw: tuple[int, int], long_side_px: int = SAM_LONG_SIDE_PX
) -> tuple[NDArray, NDArray]:
    """SAM decoder prompt for one box: its corners (labels 2, 3) plus a padding point (-1).

    Parameters
    ----------
    box_xyxy : array_like, shape (4,)
        (u_min, v_min, u_max, v_max) [image px].
    image_hw : (int, int)

    Returns
    -------
    point_coords : ndarray, shape (1, 3, 2), float32
        Corners in the resized 1024-long-side frame, then (0, 0).
    point_labels : ndarray, shape (1, 3), float32
        (2, 3, -1).
    """
    h, w = (int(v) for v in image_hw)
    nh, nw = sam_resized_size((h, w), long_side_px)
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    sx, sy = nw / w, nh / h
    coords = np.array([[[x1 * sx, y1 * sy], [x2 * sx, y2 * sy], [0.0, 0.0]]], dtype=np.float32)
    labels = np.array([[2.0, 3.0, -1.0]], dtype=np.float32)
    return coords, labels


def sam_lowres_to_image(
    low_res_logits: ArrayLike, image_hw: tuple[int, int], long_side_px: int = SAM_LONG_SIDE_PX
) -> NDArray:
    """Image-size mask from a SAM decoder's ``low_res_masks`` logits.

    The low-res grid covers the padded 1024 x 1024 frame; each image pixel centre is mapped
    to that frame (through the resized, un-padded image) and the logits are sampled there
    bilinearly, which is the upsample-to-1024, crop, resize-to-(H, W) of
    ``Sam.postprocess_masks`` done in one resampling. Avoids the exported ``masks`` output,
    whose crop is frozen to the export's dummy aspect ratio in segment-anything 1.0.

    Parameters
    ----------
    low_res_logits : array_like, shape (h_l, w_l)
        One mask's logits (256 x 256 for SAM v1).
    image_hw : (int, int)

    Returns
    -------
    ndarray, shape (H, W), bool
        Logit > 0.
    """
    lr = np.asarray(low_res_logits, dtype=np.float32)
    if lr.ndim != 2:
        raise PerceptionError(
            f"sam_lowres_to_image: expected one mask of shape (h, w), got {format_shape(lr.shape)}"
        )
    h, w = (int(v) for v in image_hw)
    nh, nw = sam_resized_size((h, w), long_side_px)
    rows = (np.arange(h) + 0.5) * (nh / h) * (lr.shape[0] / long_side_px)
    cols = (np.arange(w) + 0.5) * (nw / w) * (lr.shape[1] / long_side_px)
    return resample_bilinear(lr, rows, cols) > 0.0


_SAM_DECODER_INPUTS = ("image_embeddings", "point_coords", "point_labels", "mask_input")


class SamSegmenter:
    """Segment Anything v1 (ONNX encoder + official ONNX decoder), prompted with boxes.

    Parameters
    ----------
    encoder_path : path-like
        Image encoder: one input, either (1, 3, 1024, 1024) normalised and padded (done here)
        or samexporter's ``--use-preprocess`` (H, W, 3) float 0-255 resized image; output
        ``image_embeddings`` (or its only output) (1, 256, 64, 64).
    decoder_path : path-like
        ``scripts/export_onnx_model.py`` decoder: inputs ``image_embeddings``,
        ``point_coords``, ``point_labels``, ``mask_input``, ``has_mask_input`` and optionally
        ``orig_im_size``; output ``low_res_masks`` (1, k, 256, 256), of which mask 0 (the
        single-mask output) is used.
    """

    def __init__(self, encoder_path: str | Path, decoder_path: str | Path) -> None:
        enc = load_session(encoder_path, "SAM encoder")
        dec = load_session(decoder_path, "SAM decoder")
        self._encoder, self._decoder = enc, dec
        spec = enc.inputs[0] if len(enc.inputs) == 1 else None
        rank4 = (
            spec is not None
            and len(spec.shape) == 4
            and _dim_ok(spec.shape[0], 1)
            and _dim_ok(spec.shape[1], 3)
            and (not is_static(spec.shape[2]) or spec.shape[2] == spec.shape[3])
        )
        rank3 = spec is not None and len(spec.shape) == 3 and _dim_ok(spec.shape[2], 3)
        if not (rank4 or rank3):
            raise PerceptionError(
                f"{enc.label}: expected one input of shape (1, 3, 1024, 1024) or (H, W, 3), "
                f"got {enc.describe_inputs()}"
            )
        self._encoder_hwc = rank3
        self.long_side_px = (
            int(spec.shape[2]) if rank4 and is_static(spec.shape[2]) else SAM_LONG_SIDE_PX
        )
        emb = enc.output("image_embeddings") or (enc.outputs[0] if enc.outputs else None)
        if emb is None or (
            emb.shape and (len(emb.shape) != 4 or not _dim_ok(emb.shape[1], SAM_EMBED_DIM))
        ):
            raise PerceptionError(
                f"{enc.label}: expected an output 'image_embeddings' of shape "
                f"(1, {SAM_EMBED_DIM}, {SAM_EMBED_GRID_PX}, {SAM_EMBED_GRID_PX}), "
                f"got {enc.describe_outputs()}"
            )
        self._embedding_output = emb.name
        names = set(dec.input_names)
        required = {*_SAM_DECODER_INPUTS, "has_mask_input"}
        allowed = required | {"orig_im_size"}
        if not required <= names or not names <= allowed:
            raise PerceptionError(
                f"{dec.label}: expected inputs {sorted(required)} (and optionally "
                f"'orig_im_size'), got {dec.describe_inputs()}"
            )
        low = dec.output("low_res_masks")
        if low is None or (low.shape and len(low.shape) != 4):
            raise PerceptionError(
                f"{dec.label}: expected an output 'low_res_masks' of shape "
                f"(1, k, {SAM_LOW_RES_PX}, {SAM_LOW_RES_PX}), "
                f"got {dec.describe_outputs()}"
            )
        mask_spec = dec.input("mask_input")
        mh = mask_spec.shape[2] if len(mask_spec.shape) == 4 else SAM_LOW_RES_PX
        mw = mask_spec.shape[3] if len(mask_spec.shape) == 4 else SAM_LOW_RES_PX
        self._mask_input_hw = (
            int(mh) if is_static(mh) else SAM_LOW_RES_PX,
            int(mw) if is_static(mw) else SAM_LOW_RES_PX,
        )

    def embed(self, image: ArrayLike) -> NDArray:
        """Image embeddings of one image.

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8

        Returns
        -------
        ndarray, shape (1, 256, 64, 64), float32
        """
        img = _check_image(image)
        if self._encoder_hwc:
            nh, nw = sam_resized_size(img.shape[:2], self.long_side_px)
            x = resize_bilinear(img, (nh, nw))
        else:
            x = sam_preprocess(img, self.long_side_px)
        name = self._embedding_output
        emb = run(self._encoder, {self._encoder.inputs[0].name: x}, (name,))[name]
        if emb.ndim != 4 or emb.shape[:2] != (1, SAM_EMBED_DIM):
            raise PerceptionError(
                f"{self._encoder.label}: expected {name!r} of shape "
                f"(1, {SAM_EMBED_DIM}, {SAM_EMBED_GRID_PX}, {SAM_EMBED_GRID_PX}), "
                f"got {format_shape(emb.shape)}"
            )
        return emb.astype(np.float32, copy=False)

    def segment(self, image: ArrayLike, boxes_xyxy: ArrayLike) -> list[NDArray]:
        """One mask per box prompt.

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8
        boxes_xyxy : array_like, shape (N, 4)
            Boxes (u_min, v_min, u_max, v_max) [px].

        Returns
        -------
        list of ndarray, shape (H, W), bool
        """
        img = _check_image(image)
        boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
        if boxes.shape[0] == 0:
            return []
        hw = img.shape[:2]
        emb = self.embed(img)
        feeds_base = {
            "image_embeddings": emb,
            "mask_input": np.zeros((1, 1, *self._mask_input_hw), dtype=np.float32),
            "has_mask_input": np.zeros(1, dtype=np.float32),
        }
        if "orig_im_size" in self._decoder.input_names:
            feeds_base["orig_im_size"] = np.array(hw, dtype=np.float32)
        masks = []
        for box in boxes:
            coords, labels = sam_box_prompt(box, hw, self.long_side_px)
            feeds = {**feeds_base, "point_coords": coords, "point_labels": labels}
            low = run(self._decoder, feeds, ("low_res_masks",))["low_res_masks"]
            if low.ndim != 4 or low.shape[0] != 1 or low.shape[1] < 1:
                raise PerceptionError(
                    f"{self._decoder.label}: expected 'low_res_masks' of shape "
                    f"(1, k, {SAM_LOW_RES_PX}, {SAM_LOW_RES_PX}), "
                    f"got {format_shape(low.shape)}"
                )
            masks.append(sam_lowres_to_image(low[0, 0], hw, self.long_side_px))
        return masks
