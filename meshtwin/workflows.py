"""Glue between files and stages for the command line: pick a sample or a photo, load the site,
read and check the image, and run the chosen perception backend.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image, UnidentifiedImageError

from meshtwin.data.site import Site, load_site
from meshtwin.perception.base import PerceptionError, PerceptionResult

__all__ = [
    "BuildError",
    "BuildInputs",
    "codebooks_of_twin",
    "perceive",
    "read_image",
    "twin_for_sample",
]


class BuildError(ValueError):
    """The inputs of a build are inconsistent or unreadable (the message says which)."""


@dataclasses.dataclass(frozen=True)
class BuildInputs:
    """What the twin builder needs, resolved from the command line.

    Attributes
    ----------
    perception : PerceptionResult
    site : Site
    ue_latlon_deg : ndarray, shape (2,)
    source : dict
        Provenance (dataset, index, image, backend).
    timings_s : dict
        Seconds spent loading and in perception.
    """

    perception: PerceptionResult
    site: Site
    ue_latlon_deg: NDArray
    source: dict
    timings_s: dict


def read_image(path: str | Path, site: Site) -> NDArray:
    """Read an RGB image and check its size against the site's camera.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
    """
    p = Path(path)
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
    return rgb


def _onnx_perception(args, site: Site):
    """The ``onnx`` backend from the model files named on the command line."""
    from meshtwin.perception import onnx_backend as ob

    if not args.depth_model:
        raise BuildError("--perception onnx needs --depth-model F (an ONNX depth model)")
    depth = ob.DepthModel(args.depth_model, kind=args.depth_kind)
    detector = ob.YoloDetector(args.detector) if args.detector else None
    segmenter = None
    if args.segmenter:
        parts = args.segmenter.split(",")
        if len(parts) != 2:
            raise BuildError(
                f"--segmenter expects ENCODER,DECODER (two ONNX files), got {args.segmenter!r}"
            )
        if detector is None:
            raise BuildError("--segmenter is prompted with detections: give --detector too")
        segmenter = ob.SamSegmenter(parts[0], parts[1])
    semantic = ob.SemanticModel(args.semantic) if args.semantic else None
    return ob.OnnxPerception(depth, detector, segmenter, semantic, camera=site.camera)


def perceive(args) -> BuildInputs:
    """Resolve ``meshtwin build``'s arguments and run perception.

    ``args`` has the attributes of the ``build`` sub-command (dataset, index, image, ue_gps, site,
    perception, noise, seed, depth_model, depth_kind, detector, segmenter, semantic).
    """
    t0 = time.perf_counter()
    if (args.dataset is None) == (args.image is None):
        raise BuildError(
            "give either DATASET_DIR with --index, or --image with --ue-gps and --site"
        )
    try:
        if args.image is not None:
            return _perceive_photo(args, t0)
        return _perceive_sample(args, t0)
    except PerceptionError as err:
        raise BuildError(str(err)) from None


def _perceive_photo(args, t0: float) -> BuildInputs:
    if args.ue_gps is None or args.site is None:
        raise BuildError("--image needs --ue-gps LAT,LON and --site SITE_FILE")
    backend = args.perception or "onnx"
    if backend != "onnx":
        raise BuildError(
            f"--perception {backend} needs the ground-truth sidecars of a synthetic dataset "
            "sample; a single photo needs --perception onnx"
        )
    site = load_site(args.site)
    rgb = read_image(args.image, site)
    t1 = time.perf_counter()
    perception = _onnx_perception(args, site).run(rgb)
    t2 = time.perf_counter()
    source = {
        "image": str(Path(args.image).resolve()),
        "perception": "onnx",
        "site": site.to_dict(),
    }
    return BuildInputs(
        perception,
        site,
        np.asarray(args.ue_gps, dtype=np.float64),
        source,
        {"load": t1 - t0, "perception": t2 - t1},
    )


def _sidecar_perception(ds, row: int, backend: str, noise: str, seed: int, shape):
    """Oracle or noisy perception of a synthetic dataset row (from its ground-truth sidecars)."""
    if backend == "oracle":
        from meshtwin.perception.oracle import oracle_perception

        return oracle_perception(ds.sidecar_paths[row], shape)
    from meshtwin.perception.noisy import noisy_perception

    return noisy_perception(ds.sidecar_paths[row], noise, seed, shape)


def _perceive_sample(args, t0: float) -> BuildInputs:
    from meshtwin.data import read_dataset

    if args.index is None:
        raise BuildError("DATASET_DIR needs --index I (a value of the CSV's 'index' column)")
    site = load_site(args.site) if args.site else None
    ds = read_dataset(args.dataset, site=site)
    if ds.site is None:
        raise BuildError(
            f"{args.dataset}: no site.json; real DeepSense data has no BS heading or camera "
            "calibration, give them with --site SITE_FILE"
        )
    rows = np.nonzero(ds.index == args.index)[0]
    if rows.size == 0:
        raise BuildError(
            f"{args.dataset}: no sample with index {args.index} "
            f"(indices run from {int(ds.index.min())} to {int(ds.index.max())})"
        )
    row = int(rows[0])
    sample = ds[row]
    rgb = read_image(sample.image_path, ds.site)
    t1 = time.perf_counter()
    backend = args.perception or "oracle"
    shape = rgb.shape[:2]
    if backend in ("oracle", "noisy"):
        perception = _sidecar_perception(ds, row, backend, args.noise, args.seed, shape)
    else:
        perception = _onnx_perception(args, ds.site).run(rgb)
    t2 = time.perf_counter()
    source = {
        "dataset": str(Path(args.dataset).resolve()),
        "index": int(args.index),
        "perception": backend if backend != "noisy" else f"noisy:{args.noise}",
        "site": ds.site.to_dict(),
    }
    return BuildInputs(
        perception,
        ds.site,
        np.asarray(sample.ue_latlon_deg).reshape(-1, 2)[-1],
        source,
        {"load": t1 - t0, "perception": t2 - t1},
    )


def twin_for_sample(
    ds, row: int, perception: str = "oracle", noise: str = "mild", seed: int = 0, mesh_config=None
):
    """Build the twin of one dataset row (synthetic data: oracle or noisy perception).

    Warnings of the build (UE not seen, skipped meshes) are recorded in ``twin.info`` only.
    """
    import warnings

    from meshtwin.reconstruct.build import build_twin
    from meshtwin.twin import TwinWarning

    site = ds.site
    shape = (site.camera.intrinsics.height_px, site.camera.intrinsics.width_px)
    if perception not in ("oracle", "noisy"):
        raise BuildError(f"perception {perception!r} needs images and models; use oracle or noisy")
    per = _sidecar_perception(ds, row, perception, noise, seed + int(ds.index[row]), shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TwinWarning)
        twin = build_twin(
            per,
            site.camera,
            site.bs,
            site.bs_latlon_deg,
            np.asarray(ds.ue_latlon_deg[row]).reshape(-1, 2)[-1],
            site.ue_antenna_height_m,
            mesh_config,
            source={
                "dataset": str(ds.root),
                "index": int(ds.index[row]),
                "perception": perception,
                "site": site.to_dict(),
            },
        )
    return twin


def codebooks_of_twin(twin, site_file: str | None = None):
    """The (L2, L1) codebooks a twin was built for: from its recorded site, or a site file."""
    from meshtwin.data.site import site_from_dict

    if site_file is not None:
        site = load_site(site_file)
    elif "site" in twin.info.get("source", {}):
        site = site_from_dict(twin.info["source"]["site"], source="twin.json: info.source.site")
    else:
        raise BuildError("this twin records no site; give the site file with --site")
    return site.l2, site.l1
