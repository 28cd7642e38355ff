"""The ``onnx`` perception backend: user-supplied ONNX models, no weights ship with meshtwin.

Models and their conventions (``docs/notes/perception-and-meshing.md`` §2 and §4), one module
per model kind:

* :class:`DepthModel` (:mod:`.depth`) - monocular depth. ``kind="relative"``: affine-invariant
  inverse depth (Depth Anything V2), made metric with the known ground plane
  (:func:`fit_disparity_to_ground`); ``kind="metric"``: metric z-depth in metres
  (PixelFormer-like), optionally rescaled to the ground plane (``ground_scale=True``).
* :class:`YoloDetector` (:mod:`.detector`) - an Ultralytics YOLOv8 / YOLO11 detection or
  segmentation export (:func:`letterbox`, :func:`decode_yolo`, :func:`nms`), or an end-to-end
  export.
* :class:`SamSegmenter` (:mod:`.segmenter`) - Segment Anything v1 encoder + decoder prompted with
  boxes (:func:`sam_preprocess`, :func:`sam_box_prompt`, :func:`sam_lowres_to_image`).
* :class:`SemanticModel` (:mod:`.semantic`) - any per-pixel class-logit model (Cityscapes,
  ADE20K...) for the classes that COCO lacks.
* :class:`OnnxPerception` (:mod:`.compose`) - composes them into a
  :class:`~meshtwin.perception.base.PerceptionResult` (``backend="onnx"``).

Pre- and post-processing are pure NumPy functions of arrays; onnxruntime is reached only through
:mod:`meshtwin.perception._ort`. Images are RGB ``uint8`` arrays of shape (H, W, 3). Pixel
coordinates are continuous, pixel (i, j) having its centre at (u, v) = (j + 0.5, i + 0.5), as in
:mod:`meshtwin.camera`; all resampling here (:mod:`._common`) uses that convention (bilinear,
edge-clamped, i.e. ``align_corners=False``). Imports go one way: every model module uses
``_common``, ``semantic`` also uses ``depth``, and ``compose`` uses them all and
:mod:`meshtwin.perception.rules` (which imports nothing from here).
"""

from meshtwin.constants import IMAGENET_MEAN, IMAGENET_STD
from meshtwin.perception.onnx._common import parse_class_names, resample_bilinear, resize_bilinear
from meshtwin.perception.onnx.compose import OnnxPerception, OnnxPerceptionOutput
from meshtwin.perception.onnx.depth import (
    DEPTH_SHORT_SIDE_PX,
    FIT_MAX_RANGE_M,
    DepthModel,
    DepthPrediction,
    depth_input_size,
    depth_preprocess,
    disparity_to_range,
    fit_disparity_to_ground,
    fit_ground_scale,
    ground_plane_range,
    ray_cosines,
)
from meshtwin.perception.onnx.detector import (
    YoloDetection,
    YoloDetector,
    decode_yolo,
    letterbox,
    nms,
)
from meshtwin.perception.onnx.segmenter import (
    SAM_PIXEL_MEAN,
    SAM_PIXEL_STD,
    SamSegmenter,
    sam_box_prompt,
    sam_lowres_to_image,
    sam_preprocess,
    sam_resized_size,
)
from meshtwin.perception.onnx.semantic import (
    SEMANTIC_EXTRA_CLASSES,
    SemanticModel,
    SemanticPrediction,
)

__all__ = [
    "DEPTH_SHORT_SIDE_PX",
    "FIT_MAX_RANGE_M",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "SAM_PIXEL_MEAN",
    "SAM_PIXEL_STD",
    "SEMANTIC_EXTRA_CLASSES",
    "DepthModel",
    "DepthPrediction",
    "OnnxPerception",
    "OnnxPerceptionOutput",
    "SamSegmenter",
    "SemanticModel",
    "SemanticPrediction",
    "YoloDetection",
    "YoloDetector",
    "decode_yolo",
    "depth_input_size",
    "depth_preprocess",
    "disparity_to_range",
    "fit_disparity_to_ground",
    "fit_ground_scale",
    "ground_plane_range",
    "letterbox",
    "nms",
    "parse_class_names",
    "ray_cosines",
    "resample_bilinear",
    "resize_bilinear",
    "sam_box_prompt",
    "sam_lowres_to_image",
    "sam_preprocess",
    "sam_resized_size",
]
