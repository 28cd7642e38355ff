"""Helpers shared by the ONNX model wrappers: image checks, resampling, model interface checks.

Pixel coordinates are continuous, pixel (i, j) having its centre at (u, v) = (j + 0.5, i + 0.5),
as in :mod:`meshtwin.camera`; all resampling here uses that convention (bilinear, edge-clamped,
i.e. ``align_corners=False``).
"""

from __future__ import annotations

import ast
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.camera import Camera
from meshtwin.perception._ort import OrtModel, is_static
from meshtwin.perception.base import PerceptionError

__all__ = ["parse_class_names", "resample_bilinear", "resize_bilinear"]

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


def _check_camera_size(image: NDArray, camera: Camera) -> None:
    k = camera.intrinsics
    if image.shape[:2] != (k.height_px, k.width_px):
        raise PerceptionError(
            f"image: got {image.shape[1]}x{image.shape[0]} px, but the camera intrinsics are "
            f"{k.width_px}x{k.height_px} px"
        )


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


def _literal_or_none(text: str) -> object:
    """``ast.literal_eval`` of ``str(text)`` (a metadata string), or None if it is no literal."""
    try:
        return ast.literal_eval(str(text))
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
        return None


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
    value = _literal_or_none(text)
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
