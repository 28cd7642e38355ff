"""Perception of a distorted camera image moved onto the ideal (pinhole) pixel grid.

The twin back-projects pixels through a pinhole camera (:func:`meshtwin.camera.pixel_to_ray`).
A real lens bends the image: with the one-parameter division model of the site file's
``camera.lens_distortion`` (:func:`meshtwin.camera.undistort_division`), a distorted pixel at
(u_d, v_d) sees the ray of the ideal pixel ``undistort_division((u_d, v_d))``. Resampling a
perception's depth and instance images at the distorted positions of the ideal pixel centres
gives what a pinhole camera would have perceived, pixel for pixel, without touching a backend.

Nearest-neighbour sampling keeps ids and depths exact (no blend of two objects' depths or ids).
Depth is unchanged by the move: a distorted pixel and the ideal pixel it maps to see one ray, so
the range along it, and its z-depth, are the same.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin.camera import CameraIntrinsics, distort_division, pixel_centres
from meshtwin.perception.base import PerceptionResult, boxes_from_masks

__all__ = ["undistort_image", "undistort_perception"]


def _source_pixels(intrinsics: CameraIntrinsics, coefficient: float):
    """For each ideal pixel, the distorted pixel that sees its ray: (inside, rows, cols), each
    shape (H, W); ``inside`` False where that pixel lies outside the image (or beyond the
    model's fold), rows and cols 0 there."""
    c = float(coefficient)
    if not np.isfinite(c):
        raise ValueError(f"lens distortion coefficient must be finite, got {coefficient!r}")
    uv = distort_division(pixel_centres(intrinsics), intrinsics, c)
    h, w = intrinsics.height_px, intrinsics.width_px
    with np.errstate(invalid="ignore"):
        col = np.floor(uv[..., 0])
        row = np.floor(uv[..., 1])
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)  # NaN (beyond the fold): False
    return (
        inside,
        np.where(inside, row, 0).astype(np.intp),
        np.where(inside, col, 0).astype(np.intp),
    )


def _check_shape(shape, intrinsics: CameraIntrinsics, what: str) -> None:
    want = (intrinsics.height_px, intrinsics.width_px)
    if tuple(shape[:2]) != want:
        raise ValueError(f"{what}: an image of {tuple(shape[:2])} px, the camera's is {want}")


def undistort_image(image: NDArray, intrinsics: CameraIntrinsics, coefficient: float) -> NDArray:
    """A distorted camera image resampled onto the ideal (pinhole) pixel grid.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C)
        The distorted image (any dtype), (H, W) the intrinsics' image size.
    intrinsics : CameraIntrinsics
    coefficient : float
        The division-model coefficient (0: the image itself).

    Returns
    -------
    ndarray, like ``image``
        Each ideal pixel's value from the distorted pixel that sees its ray (nearest
        neighbour); 0 where that pixel lies outside the image.
    """
    img = np.asarray(image)
    _check_shape(img.shape, intrinsics, "undistort_image")
    if float(coefficient) == 0.0:
        return img
    inside, rows, cols = _source_pixels(intrinsics, coefficient)
    mask = inside.reshape(inside.shape + (1,) * (img.ndim - 2))
    return np.where(mask, img[rows, cols], 0).astype(img.dtype)


def undistort_perception(
    result: PerceptionResult, intrinsics: CameraIntrinsics, coefficient: float
) -> PerceptionResult:
    """The perception of a distorted image, resampled onto the ideal pixel grid.

    Parameters
    ----------
    result : PerceptionResult
        Perception of the distorted image, shape (H, W) = the intrinsics' image size.
    intrinsics : CameraIntrinsics
        The camera's pinhole intrinsics.
    coefficient : float
        The lens's division-model coefficient (dimensionless; 0: a pinhole camera, the result
        itself is returned).

    Returns
    -------
    PerceptionResult
        Depth [m] and instance ids at each ideal pixel: those of the distorted pixel that sees
        its ray (nearest neighbour); depth NaN and id 0 where that pixel lies outside the image.
        Every instance is kept; the boxes are those of the resampled masks (an instance whose
        mask left the image keeps its box).

    Raises
    ------
    ValueError
        When the result's shape is not the intrinsics' image size, or the coefficient is not
        finite.
    """
    _check_shape(result.shape, intrinsics, "undistort_perception")
    if float(coefficient) == 0.0:
        return result
    inside, ri, ci = _source_pixels(intrinsics, coefficient)
    depth = np.where(inside, result.depth_m[ri, ci], np.nan).astype(np.float32)
    ids = np.where(inside, result.instance_id[ri, ci], 0).astype(np.int32)
    boxes = boxes_from_masks(ids)
    instances = tuple(
        dataclasses.replace(i, box_xyxy_px=boxes[i.instance_id]) if i.instance_id in boxes else i
        for i in result.instances
    )
    return dataclasses.replace(result, depth_m=depth, instance_id=ids, instances=instances)
