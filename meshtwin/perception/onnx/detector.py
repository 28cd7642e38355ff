"""Ultralytics YOLOv8 / YOLO11 detectors (:class:`YoloDetector`): letterbox, decoding, NMS.

Detection and segmentation exports (channel-first ``output0``, seg prototypes ``output1``) and
end-to-end exports (NMS inside the model) are read; boxes and masks come back in image pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit

from meshtwin.perception._ort import OrtModel, format_shape, is_static, load_session, run
from meshtwin.perception.base import PerceptionError
from meshtwin.perception.coco import COCO80_NAMES
from meshtwin.perception.onnx._common import (
    _check_image,
    _dim_ok,
    _image_input_hw,
    _literal_or_none,
    _pixel_range,
    parse_class_names,
    resample_bilinear,
    resize_bilinear,
)

__all__ = [
    "YOLO_DEFAULT_SIZE_PX",
    "YOLO_MASK_THRESHOLD",
    "YOLO_MAX_DET",
    "YOLO_NUM_MASK_COEFFS",
    "YOLO_PAD_VALUE",
    "YOLO_PROTO_STRIDE",
    "YoloDetection",
    "YoloDetector",
    "decode_yolo",
    "letterbox",
    "nms",
]

#: Ultralytics letterbox padding value (0-255) and default input size (h, w) [px].
YOLO_PAD_VALUE: int = 114
YOLO_DEFAULT_SIZE_PX: tuple[int, int] = (640, 640)
#: Most detections kept per image (Ultralytics' ``max_det``).
YOLO_MAX_DET: int = 300
#: Mask prototypes are at 1/4 of the input resolution in Ultralytics seg heads.
YOLO_PROTO_STRIDE: int = 4
#: A seg mask pixel is on when its sigmoid probability exceeds this.
YOLO_MASK_THRESHOLD: float = 0.5
#: Mask coefficients per detection (= prototype channels) of Ultralytics seg heads.
YOLO_NUM_MASK_COEFFS: int = 32


class YoloDetection(NamedTuple):
    """One detection in image pixels.

    Attributes
    ----------
    box_xyxy : ndarray, shape (4,), float64
        (u_min, v_min, u_max, v_max) [px], clipped to the image.
    score : float
        Class confidence in [0, 1].
    class_index : int
        Index into the detector's class names.
    mask : ndarray, shape (H, W), bool, or None
        Instance mask (seg models), None for detection-only models.
    """

    box_xyxy: NDArray
    score: float
    class_index: int
    mask: NDArray | None


def letterbox(
    image: ArrayLike, size: tuple[int, int], pad_value: int = YOLO_PAD_VALUE
) -> tuple[NDArray, float, tuple[int, int]]:
    """Ultralytics letterbox: scale to fit, pad symmetrically with ``pad_value``, RGB / 255.

    Parameters
    ----------
    image : array_like, shape (H, W, 3), uint8
    size : (int, int)
        Model input (h_in, w_in) [px].
    pad_value : int
        Padding grey level (0-255).

    Returns
    -------
    tensor : ndarray, shape (1, 3, h_in, w_in), float32
        In [0, 1].
    gain : float
        r = min(h_in / H, w_in / W): input px per image px.
    pad : (int, int)
        (left, top) padding [input px]; an image point (u, v) sits at
        (u * gain + left, v * gain + top) in the input.
    """
    img = _check_image(image)
    h, w = img.shape[:2]
    h_in, w_in = (int(v) for v in size)
    gain = min(h_in / h, w_in / w)
    new_w, new_h = round(w * gain), round(h * gain)
    left = round((w_in - new_w) / 2 - 0.1)
    top = round((h_in - new_h) / 2 - 0.1)
    canvas = np.full((h_in, w_in, 3), float(pad_value), dtype=np.float32)
    canvas[top : top + new_h, left : left + new_w] = resize_bilinear(img, (new_h, new_w))
    tensor = np.ascontiguousarray((canvas / 255.0).transpose(2, 0, 1)[None], dtype=np.float32)
    return tensor, gain, (left, top)


def nms(boxes: ArrayLike, scores: ArrayLike, iou: float) -> NDArray:
    """Greedy non-maximum suppression.

    Parameters
    ----------
    boxes : array_like, shape (N, 4)
        (x1, y1, x2, y2) [px].
    scores : array_like, shape (N,)
    iou : float
        A box is dropped when its IoU with a kept, higher-scoring box exceeds this.

    Returns
    -------
    ndarray, shape (K,), int64
        Indices of the kept boxes, by descending score.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    s = np.asarray(scores, dtype=np.float64).ravel()
    if s.shape[0] != b.shape[0]:
        raise PerceptionError(f"nms: {b.shape[0]} boxes but {s.shape[0]} scores")
    area = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    order = np.argsort(-s, kind="stable")
    keep = []
    while order.size:
        i, rest = order[0], order[1:]
        keep.append(i)
        iw = np.clip(np.minimum(b[i, 2], b[rest, 2]) - np.maximum(b[i, 0], b[rest, 0]), 0, None)
        ih = np.clip(np.minimum(b[i, 3], b[rest, 3]) - np.maximum(b[i, 1], b[rest, 1]), 0, None)
        inter = iw * ih
        union = area[i] + area[rest] - inter
        overlap = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
        order = rest[overlap <= iou]
    return np.asarray(keep, dtype=np.int64)


def _seg_masks(
    coeffs: NDArray,
    boxes: NDArray,
    protos: NDArray,
    gain: float,
    pad: tuple[float, float],
    input_hw: tuple[int, int],
    image_hw: tuple[int, int],
) -> list[NDArray]:
    """Masks sigmoid(coeffs @ protos), mapped from the letterboxed frame, cropped to each box."""
    nm, mh, mw = protos.shape
    prob = expit(coeffs @ protos.reshape(nm, -1)).reshape(-1, mh, mw)
    sy, sx = mh / input_hw[0], mw / input_hw[1]
    h, w = image_hw
    masks = []
    for p, (x1, y1, x2, y2) in zip(prob, boxes, strict=True):
        mask = np.zeros((h, w), dtype=bool)
        c0, c1 = _pixel_range(x1, x2, w)
        r0, r1 = _pixel_range(y1, y2, h)
        if c1 > c0 and r1 > r0:
            # Image pixel centre -> letterboxed input -> prototype grid; only the un-padded
            # region of the prototypes is ever sampled.
            rows = ((np.arange(r0, r1) + 0.5) * gain + pad[1]) * sy
            cols = ((np.arange(c0, c1) + 0.5) * gain + pad[0]) * sx
            mask[r0:r1, c0:c1] = resample_bilinear(p, rows, cols) > YOLO_MASK_THRESHOLD
        masks.append(mask)
    return masks


def _read_protos(protos: ArrayLike | None) -> NDArray | None:
    """Seg mask prototypes (1, nm, mh, mw) as a float64 (nm, mh, mw) array (None stays None)."""
    if protos is None:
        return None
    proto = np.asarray(protos, dtype=np.float64)
    if proto.ndim == 4 and proto.shape[0] == 1:
        proto = proto[0]
    if proto.ndim != 3:
        raise PerceptionError(
            f"decode_yolo(protos): expected shape (1, nm, mh, mw), "
            f"got {format_shape(np.shape(protos))}"
        )
    return proto


def _candidates_end2end(
    out: NDArray, nm: int, conf: float
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Boxes, scores, classes, mask coefficients and kept rows (by score) of an end-to-end output.

    ``out`` is (max_det, 6 + nm): x1, y1, x2, y2 [letterboxed px], score, class, coefficients.
    """
    if out.shape[1] < 6 + nm:
        raise PerceptionError(
            f"decode_yolo(output0): an end-to-end output needs 6 + {nm} values per row, "
            f"got {out.shape[1]}"
        )
    boxes, scores = out[:, :4].copy(), out[:, 4]
    classes = np.rint(out[:, 5]).astype(np.int64)
    coeffs = out[:, 6 : 6 + nm]
    keep = np.flatnonzero(scores > conf)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return boxes, scores, classes, coeffs, keep


def _candidates_channels_first(
    out: NDArray, nm: int, conf: float, iou: float
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Boxes (xyxy), scores, classes, mask coefficients and rows kept by class-wise NMS.

    ``out`` is (4 + nc + nm, N): cx, cy, w, h [letterboxed px], nc class scores, nm coefficients.
    """
    pred = out.T
    nc = pred.shape[1] - 4 - nm
    if nc < 1:
        raise PerceptionError(
            f"decode_yolo(output0): {pred.shape[1]} channels leave no class scores after "
            f"4 box values and {nm} mask coefficients"
        )
    cls_scores = pred[:, 4 : 4 + nc]
    classes = np.argmax(cls_scores, axis=1)
    scores = cls_scores[np.arange(pred.shape[0]), classes]
    coeffs = pred[:, 4 + nc :]
    cx, cy, bw, bh = pred[:, 0], pred[:, 1], pred[:, 2], pred[:, 3]
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
    cand = np.flatnonzero(scores > conf)
    if cand.size:
        # Offsetting each class's boxes apart makes one NMS pass class-wise.
        offset = classes[cand, None] * (np.abs(boxes[cand]).max() + 1.0)
        keep = cand[nms(boxes[cand] + offset, scores[cand], iou)]
    else:
        keep = cand
    return boxes, scores, classes, coeffs, keep


def decode_yolo(
    output0: ArrayLike,
    conf: float,
    iou: float,
    gain: float,
    pad: tuple[float, float],
    image_shape: tuple[int, ...],
    protos: ArrayLike | None = None,
    *,
    input_size: tuple[int, int] | None = None,
    layout: str = "auto",
    max_det: int = YOLO_MAX_DET,
) -> list[YoloDetection]:
    """Detections in image pixels from an Ultralytics ``output0`` (and ``output1``).

    Parameters
    ----------
    output0 : array_like, shape (1, 4 + nc + nm, N) or (1, max_det, 6 + nm)
        Channel-first head output: rows cx, cy, w, h [letterboxed px], nc sigmoided class
        scores (no objectness), nm mask coefficients. Or an end-to-end (NMS inside) output:
        x1, y1, x2, y2 [letterboxed px], score, class, nm mask coefficients per row.
    conf : float
        Keep detections whose score exceeds this.
    iou : float
        Class-wise NMS IoU threshold (channel-first layout; end-to-end outputs are final).
    gain, pad
        From :func:`letterbox`.
    image_shape : (H, W) or (H, W, 3)
        The original image's size [px].
    protos : array_like, shape (1, nm, mh, mw), optional
        Seg mask prototypes (``output1``); nm is taken from it.
    input_size : (int, int), optional
        Model input (h_in, w_in) [px]; default ``4 * (mh, mw)`` (prototypes at stride 4).
    layout : {"auto", "channels_first", "end2end"}
        "auto": end-to-end when the last axis has 6 + nm entries and is the shorter one.
    max_det : int
        Most detections returned.

    Returns
    -------
    list of YoloDetection
        By descending score; boxes clipped to the image, empty boxes dropped.
    """
    out = np.asarray(output0, dtype=np.float64)
    if out.ndim == 3 and out.shape[0] == 1:
        out = out[0]
    if out.ndim != 2:
        raise PerceptionError(
            f"decode_yolo(output0): expected shape (1, 4 + classes (+ masks), anchors) or "
            f"(1, max_det, 6), got {format_shape(np.shape(output0))}"
        )
    proto = _read_protos(protos)
    nm = 0 if proto is None else proto.shape[0]
    if layout == "auto":
        end2end = out.shape[1] == 6 + nm and out.shape[0] > out.shape[1]
    elif layout in ("channels_first", "end2end"):
        end2end = layout == "end2end"
    else:
        raise PerceptionError(
            f"decode_yolo(layout): expected 'auto', 'channels_first' or 'end2end', got {layout!r}"
        )
    if end2end:
        boxes, scores, classes, coeffs, keep = _candidates_end2end(out, nm, conf)
    else:
        boxes, scores, classes, coeffs, keep = _candidates_channels_first(out, nm, conf, iou)
    keep = keep[: int(max_det)]
    h, w = int(image_shape[0]), int(image_shape[1])
    img_boxes = boxes[keep].copy()
    img_boxes[:, [0, 2]] = np.clip((img_boxes[:, [0, 2]] - pad[0]) / gain, 0, w)
    img_boxes[:, [1, 3]] = np.clip((img_boxes[:, [1, 3]] - pad[1]) / gain, 0, h)
    nonempty = (img_boxes[:, 2] > img_boxes[:, 0]) & (img_boxes[:, 3] > img_boxes[:, 1])
    keep, img_boxes = keep[nonempty], img_boxes[nonempty]
    masks: list[NDArray | None] = [None] * keep.size
    if proto is not None and keep.size:
        in_hw = (
            (int(input_size[0]), int(input_size[1]))
            if input_size is not None
            else (YOLO_PROTO_STRIDE * proto.shape[1], YOLO_PROTO_STRIDE * proto.shape[2])
        )
        masks = _seg_masks(coeffs[keep], img_boxes, proto, gain, pad, in_hw, (h, w))
    return [
        YoloDetection(img_boxes[j], float(np.clip(scores[k], 0.0, 1.0)), int(classes[k]), masks[j])
        for j, k in enumerate(keep)
    ]


def _parse_imgsz(text: str) -> tuple[int, int] | None:
    value = _literal_or_none(text)
    if isinstance(value, int) and value > 0:
        return value, value
    if (
        isinstance(value, (list, tuple))
        and len(value) == 2
        and all(isinstance(v, int) and v > 0 for v in value)
    ):
        return int(value[0]), int(value[1])
    return None


class YoloDetector:
    """An Ultralytics YOLOv8 / YOLO11 ONNX export (detect or seg), or an end-to-end export.

    Parameters
    ----------
    path : path-like
        The ``.onnx`` file: input ``images`` (1, 3, h, w); output ``output0``
        (1, 4 + nc (+ nm), N) or (1, max_det, 6 (+ nm)); seg models add ``output1``
        (1, nm, mh, mw) prototypes.
    conf : float
        Score threshold.
    iou : float
        NMS IoU threshold.
    class_names : sequence of str, optional
        Overrides the model's ``names`` metadata; without either, the COCO-80 names.
    max_det : int
        Most detections per image.

    Attributes
    ----------
    input_size : (int, int)
        Letterbox size (h, w) [px]: the static input size, else the ``imgsz`` metadata, else
        640 x 640.
    class_names : tuple of str
        Name of each class index.
    layout : {"channels_first", "end2end", "auto"}
        How ``output0`` is read ("auto" when its shape is dynamic).
    num_mask_coeffs : int or None
        Mask coefficients per detection of a seg model (None: detection only or dynamic).
    """

    def __init__(
        self,
        path: str | Path,
        conf: float = 0.25,
        iou: float = 0.5,
        *,
        class_names: Sequence[str] | None = None,
        max_det: int = YOLO_MAX_DET,
    ) -> None:
        self.conf, self.iou, self.max_det = float(conf), float(iou), int(max_det)
        m = load_session(path, "YOLO detector")
        self._model = m
        h, w = _image_input_hw(m, "images")
        if h is None or w is None:
            meta = _parse_imgsz(m.metadata.get("imgsz", ""))
            h, w = (h or (meta or YOLO_DEFAULT_SIZE_PX)[0], w or (meta or YOLO_DEFAULT_SIZE_PX)[1])
        self.input_size: tuple[int, int] = (int(h), int(w))
        out0, out1 = m.output("output0"), m.output("output1")
        expected = (
            f"an output named 'output0' of shape (1, 4 + classes (+ {YOLO_NUM_MASK_COEFFS}), "
            f"anchors) or (1, max_det, 6), and for seg models 'output1' "
            f"(1, {YOLO_NUM_MASK_COEFFS}, mh, mw)"
        )
        if out0 is None or (out0.shape and (len(out0.shape) != 3 or not _dim_ok(out0.shape[0], 1))):
            raise PerceptionError(f"{m.label}: expected {expected}, got {m.describe_outputs()}")
        if out1 is not None and (len(out1.shape) != 4 or not _dim_ok(out1.shape[0], 1)):
            raise PerceptionError(f"{m.label}: expected {expected}, got {m.describe_outputs()}")
        self.num_mask_coeffs: int | None = None
        if out1 is not None:
            self.num_mask_coeffs = out1.shape[1] if is_static(out1.shape[1]) else None
        if class_names is not None:
            names, source = tuple(str(n) for n in class_names), "class_names"
        elif "names" in m.metadata:
            names, source = parse_class_names(m.metadata["names"], m.label), "metadata 'names'"
        else:
            names, source = COCO80_NAMES, "the COCO-80 fallback (no 'names' metadata)"
        self.class_names: tuple[str, ...] = names
        self.layout = "auto"
        if out0.shape and all(is_static(d) for d in out0.shape[1:]):
            c, n = out0.shape[1], out0.shape[2]
            nm = self.num_mask_coeffs or (0 if out1 is None else YOLO_NUM_MASK_COEFFS)
            if n == 6 + nm and c > n:
                self.layout = "end2end"
            else:
                self.layout = "channels_first"
                nc = c - 4 - nm
                if nc != len(names):
                    raise PerceptionError(
                        f"{m.label}: output0 {format_shape(out0.shape)} has {nc} class channels "
                        f"(4 box + {nc} classes + {nm} mask coefficients) but {source} gives "
                        f"{len(names)} names"
                    )

    @property
    def model(self) -> OrtModel:
        """The loaded model (names, shapes, metadata)."""
        return self._model

    @property
    def is_segmentation(self) -> bool:
        """True when the model has mask prototypes (``output1``)."""
        return self._model.output("output1") is not None

    def class_name(self, index: int) -> str:
        """Name of a class index (``class_<i>`` when the index has no name)."""
        return self.class_names[index] if 0 <= index < len(self.class_names) else f"class_{index}"

    def detect(self, image: ArrayLike) -> list[YoloDetection]:
        """Detections (and seg masks) of one image.

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8

        Returns
        -------
        list of YoloDetection
            By descending score, in image pixels.
        """
        img = _check_image(image)
        tensor, gain, pad = letterbox(img, self.input_size)
        names = ("output0", "output1") if self.is_segmentation else ("output0",)
        outs = run(self._model, {"images": tensor}, names)
        out0, protos = outs["output0"], outs.get("output1")
        if out0.ndim != 3 or out0.shape[0] != 1:
            raise PerceptionError(
                f"{self._model.label}: expected output0 of shape (1, C, N), "
                f"got {format_shape(out0.shape)}"
            )
        if protos is not None and (protos.ndim != 4 or protos.shape[0] != 1):
            raise PerceptionError(
                f"{self._model.label}: expected output1 of shape "
                f"(1, {YOLO_NUM_MASK_COEFFS}, mh, mw), "
                f"got {format_shape(protos.shape)}"
            )
        return decode_yolo(
            out0,
            self.conf,
            self.iou,
            gain,
            pad,
            img.shape,
            protos,
            input_size=self.input_size,
            layout=self.layout,
            max_det=self.max_det,
        )
