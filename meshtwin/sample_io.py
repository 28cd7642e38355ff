"""What every build of a dataset sample reads first: the frame's perception seed
(:func:`frame_seed`), its oracle or noisy perception from the ground-truth sidecars
(:func:`sidecar_perception`), its image (:func:`read_image`), and the errors and warnings of a
build. :mod:`meshtwin.recipe` builds twins from these.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError

from meshtwin.perception.undistort import undistort_image

__all__ = ["BuildError", "frame_seed", "read_image", "sidecar_perception", "track_warning"]


class BuildError(ValueError):
    """The inputs of a build are inconsistent or unreadable (the message says which); also
    :class:`meshtwin.workflows.BuildError`."""


def frame_seed(run_seed: int, sample_index: int) -> int:
    """The noisy backend's seed for one camera frame of a run: a pure function of the run's seed
    and the frame's sample index (the dataset CSV's ``index``), mixed by NumPy's SeedSequence.

    Every caller that perceives a dataset sample seeds it with this: ``meshtwin build``,
    ``build-site``, the benchmark's twins (one set per run seed) and the fidelity ladder. So a
    frame has one perception per run seed, whichever sample's twin it serves (its own, or a
    later one that recalls objects from it), and different run seeds give independent draws
    (``seed + index`` would make seed s of sample i the draw of seed s + 1 of sample i - 1).

    Parameters
    ----------
    run_seed : int
        Non-negative seed of the run (``--seed``; the benchmark's seeds 0 .. seeds - 1).
    sample_index : int
        Non-negative sample index of the frame.

    Returns
    -------
    int
        A seed in [0, 2**32).

    Examples
    --------
    >>> frame_seed(0, 12) == frame_seed(0, 12), frame_seed(0, 12) != frame_seed(1, 11)
    (True, True)
    """
    for name, v in (("run_seed", run_seed), ("sample_index", sample_index)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise BuildError(f"{name}: expected a non-negative integer, got {v!r}")
    state = np.random.SeedSequence([int(run_seed), int(sample_index)]).generate_state(1)
    return int(state[0])


def sidecar_perception(ds, row: int, backend: str, noise: str, seed: int, shape):
    """Oracle or noisy perception of a synthetic dataset row (from its ground-truth sidecars),
    undistorted with the site's ``camera_lens_distortion`` (as :func:`meshtwin.workflows.
    read_image` undistorts an image before a model perceives it)."""
    from meshtwin.perception.undistort import undistort_perception

    if backend == "oracle":
        from meshtwin.perception.oracle import oracle_perception

        result = oracle_perception(ds.sidecar_paths[row], shape)
    else:
        from meshtwin.perception.noisy import noisy_perception

        result = noisy_perception(ds.sidecar_paths[row], noise, seed, shape)
    site = ds.site
    return undistort_perception(result, site.camera.intrinsics, site.camera_lens_distortion)


def track_warning(track_info: dict | None) -> str | None:
    """The warning line for GPS fixes the track fit rejected as outliers (None if none)."""
    from meshtwin.constants import UE_TRACK_OUTLIER_SIGMAS

    rejected = (track_info or {}).get("rejected") or []
    if not rejected:
        return None
    which = ", ".join(str(i) for i in rejected)
    return (
        f"GPS track: {len(rejected)} fix(es) rejected as outliers (sample index {which}): more "
        f"than {UE_TRACK_OUTLIER_SIGMAS:g} sigma from a robust line through the pass"
    )


def read_image(path: str | Path, site) -> NDArray:
    """Read an RGB image, check its size against the site's camera and undistort it with the
    site's ``camera_lens_distortion`` (:func:`meshtwin.perception.undistort.undistort_image`).

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
    """
    p = Path(path)
    if p.is_dir():
        raise BuildError(f"image {str(p)!r} is a directory, expected an image file")
    if not p.is_file():
        raise BuildError(f"image {str(p)!r} does not exist")
    try:
        with Image.open(p) as im:
            rgb = np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError) as err:
        raise BuildError(f"image {str(p)!r} cannot be read: {err}") from None
    k = site.camera.intrinsics
    if rgb.shape[:2] != (k.height_px, k.width_px):
        raise BuildError(
            f"image {str(p)!r} is {rgb.shape[1]}x{rgb.shape[0]} px, but the site's camera is "
            f"{k.width_px}x{k.height_px} px (fix the image or the site file's camera)"
        )
    return undistort_image(rgb, k, site.camera_lens_distortion)
