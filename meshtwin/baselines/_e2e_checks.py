"""Input checks of the end-to-end baseline (:mod:`meshtwin.baselines.end_to_end`).

NumPy only, so that both the torch-free module :mod:`meshtwin.baselines.end_to_end` and the torch
networks of :mod:`meshtwin.baselines._e2e_net` can use them without importing each other.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MIN_IMAGE_SIDE_PX"]

#: Smallest accepted image side [px]: ResNet-18 downsamples by 32.
MIN_IMAGE_SIDE_PX = 32


def _check_image_size(image_size: Any, name: str = "image_size") -> tuple[int, int]:
    try:
        h, w = (int(v) for v in image_size)
        ok = (h, w) == tuple(image_size)
    except (TypeError, ValueError):
        ok = False
    if not ok or min(h, w) < MIN_IMAGE_SIDE_PX:
        raise ValueError(
            f"{name}: expected (height, width), two integers >= {MIN_IMAGE_SIDE_PX}, "
            f"got {image_size!r}"
        )
    return h, w


def _check_images(images: ArrayLike, image_size: tuple[int, int]) -> NDArray:
    x = np.asarray(images)
    h, w = image_size
    if x.ndim != 4 or x.shape[1:] != (3, h, w):
        raise ValueError(f"images: expected shape (N, 3, {h}, {w}), got {x.shape}")
    if not np.issubdtype(x.dtype, np.floating):
        raise ValueError(
            f"images: expected floating-point normalised images (see prepare_images), "
            f"got dtype {x.dtype}"
        )
    x = np.ascontiguousarray(x, dtype=np.float32)
    if not np.all(np.isfinite(x)):
        raise ValueError("images: contains non-finite values")
    return x


def _check_azimuth(azimuth_deg: ArrayLike, n: int) -> NDArray:
    az = np.asarray(azimuth_deg, dtype=np.float64)
    if az.shape != (n,):
        raise ValueError(f"azimuth_deg: expected shape ({n},), got {az.shape}")
    return az
