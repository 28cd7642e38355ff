"""The ``onnx`` perception backend: user-supplied ONNX models, no weights ship with meshtwin.

Models and their conventions (``shared/notes/perception-and-meshing.md`` §2 and §4):

* :class:`DepthModel` - monocular depth. ``kind="relative"``: affine-invariant inverse depth
  (Depth Anything V2), made metric with the known ground plane (:func:`fit_disparity_to_ground`);
  ``kind="metric"``: metric z-depth in metres (PixelFormer-like), optionally rescaled to the
  ground plane (``ground_scale=True``).
* :class:`YoloDetector` - an Ultralytics YOLOv8 / YOLO11 detection or segmentation export
  (:func:`letterbox`, :func:`decode_yolo`, :func:`nms`), or an end-to-end export.
* :class:`SamSegmenter` - Segment Anything v1 encoder + decoder prompted with boxes
  (:func:`sam_preprocess`, :func:`sam_box_prompt`, :func:`sam_lowres_to_image`).
* :class:`SemanticModel` - any per-pixel class-logit model (Cityscapes, ADE20K...) for the
  classes that COCO lacks (re-exported by :mod:`meshtwin.perception.rules`).
* :class:`OnnxPerception` - composes them into a :class:`~meshtwin.perception.base.PerceptionResult`
  (``backend="onnx"``).

Pre- and post-processing are pure NumPy functions of arrays; onnxruntime is reached only through
:mod:`meshtwin.perception._ort`. Images are RGB ``uint8`` arrays of shape (H, W, 3). Pixel
coordinates are continuous, pixel (i, j) having its centre at (u, v) = (j + 0.5, i + 0.5), as in
:mod:`meshtwin.camera`; all resampling here uses that convention (bilinear, edge-clamped, i.e.
``align_corners=False``).
"""

from __future__ import annotations

import ast
import dataclasses
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit

from meshtwin.camera import Camera, CameraIntrinsics, pixel_centres, pixel_to_ray
from meshtwin.classes import CLASSES
from meshtwin.perception import rules
from meshtwin.perception._ort import OrtModel, format_shape, is_static, load_session, run
from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult
from meshtwin.perception.coco import COCO80_NAMES, detector_class_to_meshtwin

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

# --- Constants ----------------------------------------------------------------------------------

#: ImageNet channel mean and std of RGB / 255 (Depth Anything V2, PixelFormer, most segmenters).
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)

#: Depth Anything V2 input for a dynamic-size model: short side >= 518 px, both sides multiples
#: of 14 px, aspect kept ("lower_bound" resize of its ``util/transform.py``).
DEPTH_SHORT_SIDE_PX: int = 518
DEPTH_MULTIPLE_PX: int = 14

#: The disparity fit uses pixels whose ground-plane range is below this [m] (notes §4.3).
FIT_MAX_RANGE_M: float = 150.0
#: Re-fits of the disparity / scale fit, each keeping the pixels that agree with the plane.
FIT_ITERATIONS: int = 5
#: A pixel agrees with the plane when its fitted depth is within max(this, median residual).
FIT_TOLERANCE: float = 0.05
#: Fewest ground pixels the fits accept.
FIT_MIN_PIXELS: int = 50

#: Ultralytics letterbox padding value (0-255) and default input size (h, w) [px].
YOLO_PAD_VALUE: int = 114
YOLO_DEFAULT_SIZE_PX: tuple[int, int] = (640, 640)
#: Most detections kept per image (Ultralytics' ``max_det``).
YOLO_MAX_DET: int = 300
#: Mask prototypes are at 1/4 of the input resolution in Ultralytics seg heads.
YOLO_PROTO_STRIDE: int = 4
#: A seg mask pixel is on when its sigmoid probability exceeds this.
YOLO_MASK_THRESHOLD: float = 0.5

#: Segment Anything v1: long side of the encoder frame [px] and its pixel mean/std (0-255 RGB).
SAM_LONG_SIDE_PX: int = 1024
SAM_PIXEL_MEAN: tuple[float, float, float] = (123.675, 116.28, 103.53)
SAM_PIXEL_STD: tuple[float, float, float] = (58.395, 57.12, 57.375)
#: SAM decoder's mask prior size and embedding channels.
SAM_LOW_RES_PX: int = 256
SAM_EMBED_DIM: int = 256

#: Classes that a semantic model adds next to a COCO detector (COCO lacks or misses them).
SEMANTIC_EXTRA_CLASSES: tuple[str, ...] = ("building", "tree", "pole", "sign")

_OBJECT_CLASSES: tuple[str, ...] = tuple(c for c in CLASSES if c not in ("none", "ground"))

# --- Images and resampling ----------------------------------------------------------------------


def _check_image(image: ArrayLike, what: str = "image") -> NDArray:
    """The image as a (H, W, 3) uint8 array, or a PerceptionError naming what was received."""
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or 0 in img.shape:
        raise PerceptionError(
            f"{what}: expected an RGB image of shape (H, W, 3) and dtype uint8, "
            f"got shape {img.shape} and dtype {img.dtype}"
        )
    return img


def _axis_weights(n_src: int, coords: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    x = np.clip(np.asarray(coords, dtype=np.float64) - 0.5, 0.0, n_src - 1)
    i0 = np.minimum(np.floor(x).astype(np.intp), max(n_src - 2, 0))
    i1 = np.minimum(i0 + 1, n_src - 1)
    return i0, i1, x - i0


def resample_bilinear(
    array: ArrayLike,
    row_coords_px: ArrayLike,
    col_coords_px: ArrayLike,
    axes: tuple[int, int] = (0, 1),
) -> NDArray:
    """Sample an array bilinearly at continuous source coordinates (a separable grid).

    Parameters
    ----------
    array : array_like, shape (..., h, ..., w, ...)
        Finite values; ``axes`` name its row and column axes.
    row_coords_px, col_coords_px : array_like, shape (n_rows,), (n_cols,)
        Source coordinates [source px]; source pixel i has its centre at i + 0.5. Coordinates
        outside the array clamp to the edge pixels.
    axes : (int, int)
        Row and column axes of ``array``.

    Returns
    -------
    ndarray
        ``array`` with its row and column axes replaced by (n_rows, n_cols); float32 for integer
        or float32 input, float64 for float64 input.
    """
    a = np.moveaxis(np.asarray(array), axes, (0, 1))
    dtype = np.result_type(a.dtype, np.float32)
    a = a.astype(dtype, copy=False)
    r0, r1, wr = _axis_weights(a.shape[0], np.asarray(row_coords_px).ravel())
    c0, c1, wc = _axis_weights(a.shape[1], np.asarray(col_coords_px).ravel())
    tail = (1,) * (a.ndim - 2)
    wr = wr.astype(dtype).reshape(-1, 1, *tail)
    wc = wc.astype(dtype).reshape(1, -1, *tail)
    rows = a[r0] * (1 - wr) + a[r1] * wr
    out = rows[:, c0] * (1 - wc) + rows[:, c1] * wc
    return np.moveaxis(out, (0, 1), axes)


def resize_bilinear(
    array: ArrayLike, out_hw: tuple[int, int], axes: tuple[int, int] = (0, 1)
) -> NDArray:
    """Resize the (row, column) axes of an array to ``out_hw`` (bilinear, half-pixel centres).

    Parameters
    ----------
    array : array_like
        Finite values with rows and columns on ``axes``.
    out_hw : (int, int)
        Output (rows, columns) [px].
    axes : (int, int)

    Returns
    -------
    ndarray
        As :func:`resample_bilinear`; equals OpenCV ``INTER_LINEAR`` and PyTorch
        ``interpolate(mode="bilinear", align_corners=False)`` when upsampling.
    """
    a = np.asarray(array)
    h, w = a.shape[axes[0]], a.shape[axes[1]]
    oh, ow = int(out_hw[0]), int(out_hw[1])
    if (oh, ow) == (h, w):
        return a.astype(np.result_type(a.dtype, np.float32))
    rows = (np.arange(oh) + 0.5) * (h / oh)
    cols = (np.arange(ow) + 0.5) * (w / ow)
    return resample_bilinear(a, rows, cols, axes)


def _normalise_nchw(rgb: NDArray, mean: Sequence[float], std: Sequence[float]) -> NDArray:
    """(H, W, 3) float -> (1, 3, H, W) float32 of (rgb - mean) / std."""
    x = (rgb - np.asarray(mean, dtype=np.float32)) / np.asarray(std, dtype=np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None], dtype=np.float32)


def _pixel_range(lo: float, hi: float, n: int) -> tuple[int, int]:
    """First and one-past-last pixel index whose centre lies in [lo, hi), clipped to [0, n]."""
    a = int(np.clip(np.ceil(lo - 0.5), 0, n))
    b = int(np.clip(np.ceil(hi - 0.5), 0, n))
    return a, max(a, b)


def _box_mask(box_xyxy: ArrayLike, image_hw: tuple[int, int]) -> NDArray:
    """(H, W) bool: pixels whose centre lies inside the box (u_min, v_min, u_max, v_max) [px]."""
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    h, w = image_hw
    mask = np.zeros((h, w), dtype=bool)
    c0, c1 = _pixel_range(x1, x2, w)
    r0, r1 = _pixel_range(y1, y2, h)
    mask[r0:r1, c0:c1] = True
    return mask


def _mask_box(mask: NDArray) -> tuple[float, float, float, float]:
    """Pixel-edge bounding box (u_min, v_min, u_max, v_max) [px] of a non-empty (H, W) mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)


# --- Model interface checks ---------------------------------------------------------------------


def _dim_ok(dim: int | str | None, expected: int | None) -> bool:
    """A model dimension is compatible with an expected size (None = anything)."""
    return expected is None or not is_static(dim) or dim == expected


def _image_input_hw(model: OrtModel, name: str | None = None) -> tuple[int | None, int | None]:
    """Check an NCHW image input ((1, 3, H, W)); return its static (H, W) or None per side."""
    if name is None:
        spec = model.inputs[0] if len(model.inputs) == 1 else None
        wanted = "one input"
    else:
        spec = model.input(name) if len(model.inputs) == 1 else None
        wanted = f"an input named {name!r}"
    ok = (
        spec is not None
        and len(spec.shape) == 4
        and _dim_ok(spec.shape[0], 1)
        and _dim_ok(spec.shape[1], 3)
    )
    if not ok:
        raise PerceptionError(
            f"{model.label}: expected {wanted} of shape (1, 3, H, W), got {model.describe_inputs()}"
        )
    h, w = spec.shape[2], spec.shape[3]
    return (h if is_static(h) else None, w if is_static(w) else None)


def parse_class_names(text: str, label: str = "model") -> tuple[str, ...]:
    """Class names from a metadata string: a ``str(dict)`` {0: 'person', ...} or a list.

    Parameters
    ----------
    text : str
        E.g. Ultralytics' ``names`` metadata entry.
    label : str
        Model file name for the message.

    Returns
    -------
    tuple of str
        Names in class-index order.

    Raises
    ------
    PerceptionError
        If the text is not such a literal, or the dict keys are not 0..n-1.
    """
    try:
        value = ast.literal_eval(str(text))
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        value = None
    if isinstance(value, dict):
        keys = sorted(value) if all(isinstance(k, int) for k in value) else None
        if keys is None or keys != list(range(len(keys))):
            raise PerceptionError(
                f"{label}: metadata 'names' must map class indices 0..n-1 to names, "
                f"got keys {list(value)[:5]}"
            )
        return tuple(str(value[k]) for k in keys)
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise PerceptionError(
        f"{label}: metadata 'names' is not a dict {{index: name}} or a list of names: "
        f"{str(text)[:80]!r}"
    )


# --- Depth --------------------------------------------------------------------------------------


def depth_input_size(
    image_hw: tuple[int, int],
    short_side_px: int = DEPTH_SHORT_SIDE_PX,
    multiple_px: int = DEPTH_MULTIPLE_PX,
) -> tuple[int, int]:
    """Depth Anything V2's input size for a dynamic-size model.

    Keeps the aspect ratio, scales so that both sides are at least ``short_side_px`` ("lower
    bound") and rounds each side to a multiple of ``multiple_px`` (up if rounding would fall
    below the bound).

    Parameters
    ----------
    image_hw : (int, int)
        Image (H, W) [px].

    Returns
    -------
    (int, int)
        Model input (h, w) [px]; (518, 924) for a 540 x 960 image.
    """
    h, w = (int(v) for v in image_hw)
    scale = max(short_side_px / h, short_side_px / w)

    def constrain(x: float) -> int:
        y = round(x / multiple_px) * multiple_px
        if y < short_side_px:
            y = int(np.ceil(x / multiple_px)) * multiple_px
        return y

    return constrain(scale * h), constrain(scale * w)


def depth_preprocess(
    image: ArrayLike,
    size_hw: tuple[int, int],
    mean: Sequence[float] = IMAGENET_MEAN,
    std: Sequence[float] = IMAGENET_STD,
) -> NDArray:
    """Depth-model input: RGB / 255, resized (bilinear) to ``size_hw``, ImageNet-normalised.

    Parameters
    ----------
    image : array_like, shape (H, W, 3), uint8
    size_hw : (int, int)
        Model input (h, w) [px].

    Returns
    -------
    ndarray, shape (1, 3, h, w), float32
    """
    img = _check_image(image)
    rgb = resize_bilinear(img.astype(np.float32) / 255.0, size_hw)
    return _normalise_nchw(rgb, mean, std)


def ray_cosines(intrinsics: CameraIntrinsics) -> NDArray:
    """z component of each pixel's unit viewing ray: z-depth = range * cosine.

    Returns
    -------
    ndarray, shape (height_px, width_px), float64
        In (0, 1].
    """
    return pixel_to_ray(pixel_centres(intrinsics), intrinsics)[..., 2]


def ground_plane_range(camera: Camera) -> NDArray:
    """Range from the camera to the flat z = 0 ground along every pixel's viewing ray.

    Parameters
    ----------
    camera : Camera
        Posed camera; its height above the ground is ``camera.pose.position_m[2]``.

    Returns
    -------
    ndarray, shape (height_px, width_px), float64
        Range [m] (distance along the viewing ray); inf for rays at or above the horizon.
    """
    height = float(camera.pose.position_m[2])
    if not height > 0:
        raise PerceptionError(
            f"ground_plane_range: the camera must be above the z = 0 ground, got height {height} m"
        )
    rays = camera.pixel_to_world_ray(pixel_centres(camera.intrinsics))
    down = -rays[..., 2]
    out = np.full(down.shape, np.inf)
    hits = down > 1e-12
    out[hits] = height / down[hits]
    return out


def fit_disparity_to_ground(
    disp: ArrayLike,
    ground_range_m: ArrayLike,
    ray_z: ArrayLike | None = None,
    *,
    max_range_m: float = FIT_MAX_RANGE_M,
    iterations: int = FIT_ITERATIONS,
    tolerance: float = FIT_TOLERANCE,
    min_pixels: int = FIT_MIN_PIXELS,
) -> tuple[float, float, NDArray]:
    """Fit the affine inverse-depth model 1 / z = A + B * disp to the known ground plane.

    Candidates are the pixels whose ground-plane range is finite and below ``max_range_m``;
    no ground mask is needed. Each round fits A, B by least squares on the current inliers,
    then keeps the candidates whose fitted depth agrees with the plane's within
    ``max(tolerance, median relative residual over the candidates)``; it stops after
    ``iterations`` rounds or when the inliers stop changing (notes §4.3).

    Parameters
    ----------
    disp : array_like, shape (H, W)
        Relative disparity (the model's output resized to the image) [arbitrary units].
    ground_range_m : array_like, shape (H, W)
        Range to the ground plane [m] (:func:`ground_plane_range`), inf above the horizon.
    ray_z : array_like, shape (H, W), optional
        z components of the unit viewing rays (:func:`ray_cosines`). When given, z is the
        z-depth ``range * ray_z`` (the depth whose inverse a monocular network's disparity is
        affine in); without it, z is the range itself.
    max_range_m, iterations, tolerance, min_pixels
        See the constants ``FIT_*``.

    Returns
    -------
    a_per_m : float
        A [1/m].
    b_per_m : float
        B [1/m per disparity unit]; positive for a disparity-like output.
    inliers : ndarray, shape (H, W), bool
        Pixels of the last fit.

    Raises
    ------
    PerceptionError
        If fewer than ``min_pixels`` pixels can see the ground.
    """
    d = np.asarray(disp, dtype=np.float64)
    g = np.asarray(ground_range_m, dtype=np.float64)
    if d.shape != g.shape or d.ndim != 2:
        raise PerceptionError(
            f"fit_disparity_to_ground: disp and ground_range_m must have the same shape (H, W), "
            f"got {d.shape} and {g.shape}"
        )
    target = g if ray_z is None else g * np.asarray(ray_z, dtype=np.float64)
    cand = np.isfinite(d) & np.isfinite(g) & (g > 0) & (g < max_range_m)
    n = int(cand.sum())
    if n < max(int(min_pixels), 2):
        raise PerceptionError(
            f"fit_disparity_to_ground: only {n} pixels see the ground plane closer than "
            f"{max_range_m} m, need {max(int(min_pixels), 2)} (is the camera pose right?)"
        )
    x, z = d[cand], target[cand]
    y = 1.0 / z
    design = np.stack([np.ones_like(x), x], axis=1)
    sel = np.ones(n, dtype=bool)
    a = b = 0.0
    for _ in range(max(int(iterations), 1)):
        (a, b), *_ = np.linalg.lstsq(design[sel], y[sel], rcond=None)
        inv = a + b * x
        with np.errstate(divide="ignore"):
            fitted = np.where(inv > 0, 1.0 / np.where(inv > 0, inv, 1.0), np.inf)
        residual = np.abs(fitted - z) / z
        new = residual <= max(tolerance, float(np.median(residual)))
        if new.sum() < 2 or np.array_equal(new, sel):
            break
        sel = new
    else:
        (a, b), *_ = np.linalg.lstsq(design[sel], y[sel], rcond=None)
    inliers = np.zeros(d.shape, dtype=bool)
    inliers[cand] = sel
    return float(a), float(b), inliers


def disparity_to_range(
    disp: ArrayLike, a_per_m: float, b_per_m: float, ray_z: ArrayLike | None = None
) -> NDArray:
    """Range depth from relative disparity with fitted A, B: z = 1 / (A + B * disp).

    Parameters
    ----------
    disp : array_like, shape (H, W)
    a_per_m, b_per_m : float
        From :func:`fit_disparity_to_ground` (with the same ``ray_z``).
    ray_z : array_like, shape (H, W), optional
        When given, z is z-depth and the range is ``z / ray_z``.

    Returns
    -------
    ndarray, shape (H, W), float64
        Range [m]; inf where A + B * disp <= 0 (sky, beyond the fitted model's horizon).
    """
    d = np.asarray(disp, dtype=np.float64)
    inv = a_per_m + b_per_m * d
    ok = np.isfinite(inv) & (inv > 1e-9)
    z = np.full(d.shape, np.inf)
    z[ok] = 1.0 / inv[ok]
    if ray_z is not None:
        z = z / np.asarray(ray_z, dtype=np.float64)
    return z


def fit_ground_scale(
    range_m: ArrayLike,
    ground_range_m: ArrayLike,
    *,
    max_range_m: float = FIT_MAX_RANGE_M,
    iterations: int = FIT_ITERATIONS,
    tolerance: float = FIT_TOLERANCE,
    min_pixels: int = FIT_MIN_PIXELS,
) -> tuple[float, NDArray]:
    """One global scale s with s * range ~= ground-plane range on the ground pixels.

    Same robust loop as :func:`fit_disparity_to_ground`: s is the median ratio
    ground / predicted over the inliers, and the inliers are the candidates within
    ``max(tolerance, median residual)``.

    Parameters
    ----------
    range_m : array_like, shape (H, W)
        Predicted range [m] of a metric model.
    ground_range_m : array_like, shape (H, W)
        Ground-plane range [m], inf above the horizon.

    Returns
    -------
    scale : float
        Multiply the predicted range by it.
    inliers : ndarray, shape (H, W), bool
    """
    r = np.asarray(range_m, dtype=np.float64)
    g = np.asarray(ground_range_m, dtype=np.float64)
    if r.shape != g.shape or r.ndim != 2:
        raise PerceptionError(
            f"fit_ground_scale: range_m and ground_range_m must have the same shape (H, W), "
            f"got {r.shape} and {g.shape}"
        )
    cand = np.isfinite(r) & (r > 0) & np.isfinite(g) & (g > 0) & (g < max_range_m)
    n = int(cand.sum())
    if n < max(int(min_pixels), 1):
        raise PerceptionError(
            f"fit_ground_scale: only {n} pixels see the ground plane closer than {max_range_m} m "
            f"with a valid depth, need {max(int(min_pixels), 1)}"
        )
    pred, ground = r[cand], g[cand]
    ratio = ground / pred
    sel = np.ones(n, dtype=bool)
    scale = float(np.median(ratio))
    for _ in range(max(int(iterations), 1)):
        scale = float(np.median(ratio[sel]))
        residual = np.abs(scale * pred - ground) / ground
        new = residual <= max(tolerance, float(np.median(residual)))
        if not new.any() or np.array_equal(new, sel):
            break
        sel = new
    inliers = np.zeros(r.shape, dtype=bool)
    inliers[cand] = sel
    return scale, inliers


@dataclasses.dataclass(frozen=True)
class DepthPrediction:
    """Output of :meth:`DepthModel.predict`.

    Attributes
    ----------
    range_m : ndarray, shape (H, W), float64
        Metric range depth [m] along each viewing ray; inf where unknown (sky).
    raw : ndarray, shape (H, W), float64
        The model's output resized to the image (disparity, or metric z-depth [m]).
    ground_inliers : ndarray, shape (H, W), bool
        Pixels the ground-plane fit used (all False when no fit was made).
    params : Mapping[str, float]
        ``{"a_per_m", "b_per_m"}`` (relative) or ``{"scale"}`` (metric; 1.0 without a fit).
    """

    range_m: NDArray
    raw: NDArray
    ground_inliers: NDArray
    params: Mapping[str, float]


class DepthModel:
    """A monocular depth model in ONNX.

    Parameters
    ----------
    path : path-like
        The ``.onnx`` file: one input (1, 3, h, w) of ImageNet-normalised RGB, one output
        (1, h, w) or (1, 1, h, w) (the first output is used).
    kind : {"relative", "metric"}
        ``"relative"``: affine-invariant disparity (Depth Anything V2), made metric with the
        ground plane. ``"metric"``: z-depth in metres (PixelFormer, Depth Anything metric).
    input_size : (int, int), optional
        Model input (h, w) [px] for a dynamic-size model; default: the static size of the
        model's input, else :func:`depth_input_size` of the image.
    ground_scale : bool
        Metric kind only: rescale the prediction by one global factor fitted to the ground
        plane (:func:`fit_ground_scale`); corrects the scale error of a model trained with
        another focal length.

    Attributes
    ----------
    kind : str
    ground_scale : bool
    input_size : (int, int) or None
        Model input (h, w) [px]; None for a dynamic model without ``input_size`` (then
        :func:`depth_input_size` of each image).
    """

    def __init__(
        self,
        path: str | Path,
        kind: str = "relative",
        input_size: tuple[int, int] | None = None,
        *,
        ground_scale: bool = False,
    ) -> None:
        if kind not in ("relative", "metric"):
            raise PerceptionError(
                f"DepthModel(kind): expected 'relative' or 'metric', got {kind!r}"
            )
        self.kind = kind
        self.ground_scale = bool(ground_scale)
        self._model = load_session(path, f"{kind} depth model")
        h, w = _image_input_hw(self._model)
        static = (h, w) if h is not None and w is not None else None
        if input_size is not None:
            size = (int(input_size[0]), int(input_size[1]))
            if static is not None and size != static:
                raise PerceptionError(
                    f"{self._model.label}: input_size {size} differs from the model's static "
                    f"input {self._model.describe_inputs()}"
                )
            static = size
        self.input_size: tuple[int, int] | None = static
        if not self._model.outputs:
            raise PerceptionError(f"{self._model.label}: the depth model has no outputs")
        out = self._model.outputs[0]
        if out.shape and len(out.shape) not in (3, 4):
            raise PerceptionError(
                f"{self._model.label}: expected an output of shape (1, H, W) or (1, 1, H, W), "
                f"got {out.describe()}"
            )

    @property
    def model(self) -> OrtModel:
        """The loaded model (names, shapes, metadata)."""
        return self._model

    def input_size_for(self, image_hw: tuple[int, int]) -> tuple[int, int]:
        """Model input (h, w) [px] used for an image of size ``image_hw``."""
        return self.input_size if self.input_size is not None else depth_input_size(image_hw)

    def infer(self, image: ArrayLike) -> NDArray:
        """Run the model; its output resized (bilinear) to the image.

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8

        Returns
        -------
        ndarray, shape (H, W), float64
            Disparity (relative) or z-depth [m] (metric).
        """
        img = _check_image(image)
        size = self.input_size_for(img.shape[:2])
        x = depth_preprocess(img, size)
        out = self._model.outputs[0]
        y = run(self._model, {self._model.inputs[0].name: x}, (out.name,))[out.name]
        if y.ndim == 4 and y.shape[:2] == (1, 1):
            y = y[0, 0]
        elif y.ndim == 3 and y.shape[0] == 1:
            y = y[0]
        else:
            raise PerceptionError(
                f"{self._model.label}: expected output {out.name!r} of shape (1, H, W) or "
                f"(1, 1, H, W), got {format_shape(y.shape)}"
            )
        # Non-finite outputs become NaN: unknown where they are, and silent in the resampling.
        y = np.where(np.isfinite(y), y.astype(np.float64), np.nan)
        return resize_bilinear(y, img.shape[:2])

    def predict(
        self, image: ArrayLike, camera: Camera, ground_range_m: NDArray | None = None
    ) -> DepthPrediction:
        """Metric range depth of an image taken by ``camera``.

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8
            Must match the camera's image size.
        camera : Camera
        ground_range_m : ndarray, shape (H, W), optional
            :func:`ground_plane_range` of the camera, if already computed.

        Returns
        -------
        DepthPrediction
        """
        img = _check_image(image)
        _check_camera_size(img, camera)
        raw = self.infer(img)
        ground = ground_plane_range(camera) if ground_range_m is None else ground_range_m
        cos = ray_cosines(camera.intrinsics)
        if self.kind == "relative":
            a, b, inliers = fit_disparity_to_ground(raw, ground, cos)
            if not b > 0:
                raise PerceptionError(
                    f"{self._model.label}: fitting 1/z = A + B * output to the ground plane "
                    f"gave B = {b:.3g} <= 0: the output does not behave like inverse depth "
                    f"(for a model that outputs metres use kind='metric')"
                )
            rng = disparity_to_range(raw, a, b, cos)
            params = {"a_per_m": a, "b_per_m": b}
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                rng = np.where(np.isfinite(raw) & (raw > 0), raw / cos, np.inf)
            scale, inliers = 1.0, np.zeros(raw.shape, dtype=bool)
            if self.ground_scale:
                scale, inliers = fit_ground_scale(rng, ground)
                rng = rng * scale
            params = {"scale": scale}
        return DepthPrediction(rng, raw, inliers, MappingProxyType(params))


# --- YOLO ---------------------------------------------------------------------------------------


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
    proto = None
    nm = 0
    if protos is not None:
        proto = np.asarray(protos, dtype=np.float64)
        if proto.ndim == 4 and proto.shape[0] == 1:
            proto = proto[0]
        if proto.ndim != 3:
            raise PerceptionError(
                f"decode_yolo(protos): expected shape (1, nm, mh, mw), "
                f"got {format_shape(np.shape(protos))}"
            )
        nm = proto.shape[0]
    if layout == "auto":
        end2end = out.shape[1] == 6 + nm and out.shape[0] > out.shape[1]
    elif layout in ("channels_first", "end2end"):
        end2end = layout == "end2end"
    else:
        raise PerceptionError(
            f"decode_yolo(layout): expected 'auto', 'channels_first' or 'end2end', got {layout!r}"
        )
    if end2end:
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
    else:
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
            offset = classes[cand, None] * (np.abs(boxes[cand]).max() + 1.0)
            keep = cand[nms(boxes[cand] + offset, scores[cand], iou)]
        else:
            keep = cand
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
    try:
        value = ast.literal_eval(str(text))
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return None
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
            "an output named 'output0' of shape (1, 4 + classes (+ 32), anchors) or "
            "(1, max_det, 6), and for seg models 'output1' (1, 32, mh, mw)"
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
            nm = self.num_mask_coeffs or (0 if out1 is None else 32)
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
                f"{self._model.label}: expected output1 of shape (1, 32, mh, mw), "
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


# --- Segment Anything ---------------------------------------------------------------------------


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
                f"(1, {SAM_EMBED_DIM}, 64, 64), got {enc.describe_outputs()}"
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
                f"{dec.label}: expected an output 'low_res_masks' of shape (1, k, 256, 256), "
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
                f"{self._encoder.label}: expected {name!r} of shape (1, {SAM_EMBED_DIM}, 64, 64), "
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
                    f"{self._decoder.label}: expected 'low_res_masks' of shape (1, k, 256, 256), "
                    f"got {format_shape(low.shape)}"
                )
            masks.append(sam_lowres_to_image(low[0, 0], hw, self.long_side_px))
        return masks


# --- Semantic segmentation ----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class SemanticPrediction:
    """Output of :meth:`SemanticModel.predict`.

    Attributes
    ----------
    labels : ndarray, shape (H, W), int32
        Index into the model's class names per pixel.
    score : ndarray, shape (H, W), float32
        Softmax probability of that label, in [0, 1].
    """

    labels: NDArray
    score: NDArray


class SemanticModel:
    """A semantic segmentation model in ONNX: per-pixel class logits (1, C, h, w).

    Parameters
    ----------
    path : path-like
        One input (1, 3, h, w) of normalised RGB; the first output (1, C, h, w) of logits.
    class_names : sequence of str, optional
        The C class names; default the model's ``names`` metadata (dict or list literal).
        They are mapped to meshtwin classes by
        :data:`meshtwin.perception.rules.SEMANTIC_TO_MESHTWIN`.
    mean, std : (float, float, float)
        Normalisation of RGB / 255 (ImageNet by default).
    input_size : (int, int), optional
        (h, w) [px] for a dynamic-size model (default: the image size).
    """

    def __init__(
        self,
        path: str | Path,
        class_names: Sequence[str] | None = None,
        *,
        mean: Sequence[float] = IMAGENET_MEAN,
        std: Sequence[float] = IMAGENET_STD,
        input_size: tuple[int, int] | None = None,
    ) -> None:
        m = load_session(path, "semantic model")
        self._model = m
        h, w = _image_input_hw(m)
        if input_size is not None:
            size = (int(input_size[0]), int(input_size[1]))
            if h is not None and w is not None and size != (h, w):
                raise PerceptionError(
                    f"{m.label}: input_size {size} differs from the model's static input "
                    f"{m.describe_inputs()}"
                )
            h, w = size
        self.input_size = (h, w) if h is not None and w is not None else None
        self.mean, self.std = tuple(mean), tuple(std)
        if class_names is not None:
            names = tuple(str(n) for n in class_names)
        elif "names" in m.metadata:
            names = parse_class_names(m.metadata["names"], m.label)
        else:
            raise PerceptionError(
                f"{m.label}: the semantic model has no 'names' metadata; pass class_names"
            )
        self.class_names: tuple[str, ...] = names
        out = m.outputs[0] if m.outputs else None
        if out is None or (
            out.shape
            and (
                len(out.shape) != 4
                or not _dim_ok(out.shape[0], 1)
                or not _dim_ok(out.shape[1], len(names))
            )
        ):
            got = m.describe_outputs()
            raise PerceptionError(
                f"{m.label}: expected an output of shape (1, {len(names)}, h, w) "
                f"({len(names)} class names), got {got}"
            )

    @property
    def model(self) -> OrtModel:
        """The loaded model (names, shapes, metadata)."""
        return self._model

    def predict(self, image: ArrayLike) -> SemanticPrediction:
        """Per-pixel labels of one image (logits resized bilinearly to the image, then argmax).

        Parameters
        ----------
        image : array_like, shape (H, W, 3), uint8

        Returns
        -------
        SemanticPrediction
        """
        img = _check_image(image)
        size = self.input_size or img.shape[:2]
        x = depth_preprocess(img, size, self.mean, self.std)
        out = self._model.outputs[0].name
        logits = run(self._model, {self._model.inputs[0].name: x}, (out,))[out]
        c = len(self.class_names)
        if logits.ndim != 4 or logits.shape[:2] != (1, c):
            raise PerceptionError(
                f"{self._model.label}: expected output {out!r} of shape (1, {c}, h, w), "
                f"got {format_shape(logits.shape)}"
            )
        z = resize_bilinear(logits[0].astype(np.float32), img.shape[:2], axes=(1, 2))
        labels = np.argmax(z, axis=0).astype(np.int32)
        zmax = np.take_along_axis(z, labels[None], axis=0)[0]
        score = 1.0 / np.sum(np.exp(z - zmax[None]), axis=0)
        return SemanticPrediction(labels, score.astype(np.float32))


# --- Composition --------------------------------------------------------------------------------


def _check_camera_size(image: NDArray, camera: Camera) -> None:
    k = camera.intrinsics
    if image.shape[:2] != (k.height_px, k.width_px):
        raise PerceptionError(
            f"image: got {image.shape[1]}x{image.shape[0]} px, but the camera intrinsics are "
            f"{k.width_px}x{k.height_px} px"
        )


@dataclasses.dataclass(frozen=True)
class OnnxPerceptionOutput:
    """Everything :meth:`OnnxPerception.run_detailed` found.

    Attributes
    ----------
    result : PerceptionResult
        Range depth (inf = sky or beyond ``max_range_m``), instance ids 1..n, instances.
    summary : Mapping[str, int]
        ``detections`` (from the detector), ``detections_mapped`` (kept as instances),
        ``unmapped`` (detections of classes without a meshtwin class), ``semantic_instances``,
        ``rule_classified`` and ``unclassified`` (geometric-rule components) and ``instances``.
    unmapped_classes : Mapping[str, int]
        Detector class name -> number of detections ignored.
    rule_classes : Mapping[str, int]
        meshtwin class -> number of instances made by the geometric rules.
    depth : DepthPrediction
        The depth model's output.
    """

    result: PerceptionResult
    summary: Mapping[str, int]
    unmapped_classes: Mapping[str, int]
    rule_classes: Mapping[str, int]
    depth: DepthPrediction


class OnnxPerception:
    """The ``onnx`` backend: depth + detections + masks + classes COCO lacks, for one camera.

    Parameters
    ----------
    depth_model : DepthModel
        Required: gives the range depth.
    detector : YoloDetector, optional
        Objects with COCO (or meshtwin) classes, mapped by
        :func:`meshtwin.perception.coco.detector_class_to_meshtwin`.
    segmenter : SamSegmenter, optional
        Masks from the detector's boxes. Without it, a seg detector's own masks are used, and
        for a detection-only model each box keeps the largest depth-discontinuity component
        (:func:`meshtwin.perception.rules.depth_components`) inside it.
    semantic : SemanticModel, optional
        Adds instances of :data:`SEMANTIC_EXTRA_CLASSES` (every object class if there is no
        detector) and sets sky pixels to inf. Without it, the geometric rules of
        :mod:`meshtwin.perception.rules` classify what the detections leave.
    camera : Camera
        The camera that took the images (intrinsics size = image size; pose gives the ground).
    max_range_m : float
        Depth beyond this [m] is reported as inf (sky or far background).

    Notes
    -----
    Instances are painted by descending score, each pixel going to the first instance that
    claims it; detections come first (ids 1..), then semantic or rule instances. An instance
    whose mask ends up empty is kept (its box is the detector's).
    """

    def __init__(
        self,
        depth_model: DepthModel,
        detector: YoloDetector | None = None,
        segmenter: SamSegmenter | None = None,
        semantic: SemanticModel | None = None,
        *,
        camera: Camera,
        max_range_m: float = rules.MAX_OBJECT_RANGE_M,
    ) -> None:
        if segmenter is not None and detector is None:
            raise PerceptionError(
                "OnnxPerception: the segmenter is prompted with the detector's boxes; "
                "pass a detector too"
            )
        if not isinstance(camera, Camera):
            raise PerceptionError(
                f"OnnxPerception(camera): expected a meshtwin.camera.Camera, got "
                f"{type(camera).__name__}"
            )
        self.depth_model, self.detector = depth_model, detector
        self.segmenter, self.semantic = segmenter, semantic
        self.camera = camera
        self.max_range_m = float(max_range_m)

    def run(self, image_rgb: ArrayLike) -> PerceptionResult:
        """Perceive one image.

        Parameters
        ----------
        image_rgb : array_like, shape (H, W, 3), uint8
            Must match the camera intrinsics' size.

        Returns
        -------
        PerceptionResult
            ``backend="onnx"``, ``depth_kind="range"``.
        """
        return self.run_detailed(image_rgb).result

    def run_detailed(self, image_rgb: ArrayLike) -> OnnxPerceptionOutput:
        """Like :meth:`run`, plus the counts of what was kept, ignored and classified."""
        img = _check_image(image_rgb)
        _check_camera_size(img, self.camera)
        hw = img.shape[:2]
        ground = ground_plane_range(self.camera)
        depth = self.depth_model.predict(img, self.camera, ground)
        rng = np.asarray(depth.range_m, dtype=np.float64).copy()
        with np.errstate(invalid="ignore"):
            rng[~(np.isfinite(rng) & (rng > 0) & (rng <= self.max_range_m))] = np.inf

        sem_ids = sem = None
        if self.semantic is not None:
            sem = self.semantic.predict(img)
            sem_ids = rules.semantic_class_ids(sem.labels, self.semantic.class_names)
            rng[sem_ids == 0] = np.inf  # sky

        instance_id = np.zeros(hw, dtype=np.int32)
        taken = np.zeros(hw, dtype=bool)
        instances: list[Instance] = []

        def add(mask: NDArray, cls: str, score: float, box) -> None:
            k = len(instances) + 1
            m = mask & ~taken
            instance_id[m] = k
            taken[m] = True
            instances.append(Instance(k, cls, float(np.clip(score, 0.0, 1.0)), box))

        # 1. Detections.
        dets = self.detector.detect(img) if self.detector is not None else []
        unmapped: Counter[str] = Counter()
        kept = []
        for d in dets:
            name = self.detector.class_name(d.class_index)
            cls = detector_class_to_meshtwin(name)
            if cls is None:
                unmapped[name] += 1
            else:
                kept.append((d, cls))
        kept.sort(key=lambda t: -t[0].score)
        if kept:
            if self.segmenter is not None:
                masks = self.segmenter.segment(img, np.stack([d.box_xyxy for d, _ in kept]))
            else:
                comps = None
                masks = []
                for d, _ in kept:
                    if d.mask is not None:
                        masks.append(d.mask)
                        continue
                    if comps is None:
                        comps = rules.depth_components(
                            rng, rules.object_mask(rng, ground), min_pixels=1
                        )
                    masks.append(_largest_component_in_box(comps, d.box_xyxy))
            for (d, cls), mask in zip(kept, masks, strict=True):
                add(mask, cls, d.score, tuple(float(v) for v in d.box_xyxy))

        # 2. Classes COCO lacks: semantic model, else geometric rules.
        n_semantic = n_rule = n_unclassified = 0
        rule_classes: Counter[str] = Counter()
        if sem is not None:
            classes = SEMANTIC_EXTRA_CLASSES if self.detector is not None else _OBJECT_CLASSES
            avail = ~taken & np.isfinite(rng)
            for mask, cls, score in rules.semantic_instances(
                sem_ids, sem.score, rng, avail, classes
            ):
                add(mask, cls, score, _mask_box(mask))
                n_semantic += 1
        else:
            comps = rules.depth_components(rng, rules.object_mask(rng, ground) & ~taken)
            if comps.any():
                points = self.camera.depth_to_world(np.where(np.isfinite(rng), rng, np.nan))
                height = float(self.camera.pose.position_m[2])
                for k, cls in rules.classify_components(comps, points, height).items():
                    if cls is None:
                        n_unclassified += 1
                        continue
                    mask = comps == k
                    add(mask, cls, rules.RULE_SCORE, _mask_box(mask))
                    rule_classes[cls] += 1
                    n_rule += 1

        result = PerceptionResult(
            depth_m=rng.astype(np.float32),
            instance_id=instance_id,
            instances=tuple(instances),
            depth_kind="range",
            backend="onnx",
        )
        summary = {
            "detections": len(dets),
            "detections_mapped": len(kept),
            "unmapped": sum(unmapped.values()),
            "semantic_instances": n_semantic,
            "rule_classified": n_rule,
            "unclassified": n_unclassified,
            "instances": len(instances),
        }
        return OnnxPerceptionOutput(
            result=result,
            summary=MappingProxyType(summary),
            unmapped_classes=MappingProxyType(dict(unmapped)),
            rule_classes=MappingProxyType(dict(rule_classes)),
            depth=depth,
        )


def _largest_component_in_box(components: NDArray, box_xyxy: ArrayLike) -> NDArray:
    """(H, W) bool: the component with most pixels inside the box, restricted to the box."""
    inbox = _box_mask(box_xyxy, components.shape)
    labels = components[inbox]
    labels = labels[labels > 0]
    if labels.size == 0:
        return np.zeros(components.shape, dtype=bool)
    best = np.bincount(labels).argmax()
    return inbox & (components == best)
