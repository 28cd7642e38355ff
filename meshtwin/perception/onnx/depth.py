"""Monocular depth models (:class:`DepthModel`) and their metric fit to the known ground plane.

``kind="relative"``: affine-invariant inverse depth (Depth Anything V2), made metric with the known
ground plane (:func:`fit_disparity_to_ground`); ``kind="metric"``: metric z-depth in metres
(PixelFormer-like), optionally rescaled to the ground plane (``ground_scale=True``,
:func:`fit_ground_scale`). Notes: ``docs/notes/perception-and-meshing.md`` §4.3.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.camera import Camera, CameraIntrinsics, pixel_centres, pixel_to_ray
from meshtwin.constants import IMAGENET_MEAN, IMAGENET_STD
from meshtwin.perception._ort import OrtModel, format_shape, load_session, run
from meshtwin.perception.base import PerceptionError
from meshtwin.perception.onnx._common import (
    _check_camera_size,
    _check_image,
    _image_input_hw,
    _normalise_nchw,
    resize_bilinear,
)

__all__ = [
    "DEPTH_MULTIPLE_PX",
    "DEPTH_SHORT_SIDE_PX",
    "FIT_ITERATIONS",
    "FIT_MAX_RANGE_M",
    "FIT_MIN_PIXELS",
    "FIT_TOLERANCE",
    "DepthModel",
    "DepthPrediction",
    "depth_input_size",
    "depth_preprocess",
    "disparity_to_range",
    "fit_disparity_to_ground",
    "fit_ground_scale",
    "ground_plane_range",
    "ray_cosines",
]

#: Depth Anything V2 input for a dynamic-size model: short side >= 518 px, both sides multiples
#: of 14 px, aspect kept ("lower_bound" resize of its ``util/transform.py``).
DEPTH_SHORT_SIDE_PX: int = 518
DEPTH_MULTIPLE_PX: int = 14

#: The disparity fit uses pixels whose ground-plane range is below this [m]
#: (docs/notes/perception-and-meshing.md §4.3).
FIT_MAX_RANGE_M: float = 150.0
#: Re-fits of the disparity / scale fit, each keeping the pixels that agree with the plane.
FIT_ITERATIONS: int = 5
#: A pixel agrees with the plane when its fitted depth is within max(this, median residual).
FIT_TOLERANCE: float = 0.05
#: Fewest ground pixels the fits accept.
FIT_MIN_PIXELS: int = 50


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
    ``iterations`` rounds or when the inliers stop changing
    (``docs/notes/perception-and-meshing.md`` §4.3).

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


def _check_informative(raw: NDArray, label: str) -> None:
    """Refuse a depth output that holds no depth: NaN or infinite everywhere, or one constant
    value (all zeros, say), which would give a twin of the ground alone.

    Parameters
    ----------
    raw : ndarray, shape (H, W)
        The model's output resized to the image (:meth:`DepthModel.infer`).
    label : str
        The model file's name, which starts the message.
    """
    finite = raw[np.isfinite(raw)]
    hint = "it gives no depth (is it the right model file, and does it run on this image?)"
    if finite.size == 0:
        raise PerceptionError(
            f"{label}: the depth model's output is NaN or infinite at every pixel: {hint}"
        )
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo <= 1e-9 * max(abs(hi), abs(lo), 1e-30):
        raise PerceptionError(
            f"{label}: the depth model's output is one constant value ({hi:.3g}) over the "
            f"whole image: {hint}"
        )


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
        _check_informative(raw, self._model.label)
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
