"""Glue between files and stages for the command line: pick a sample or a photo, load the site,
read and check the image, run the chosen perception backend, and build and save a twin.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from meshtwin.data.site import Site, load_site
from meshtwin.perception.base import PerceptionError, PerceptionResult
from meshtwin.recipe import TwinRecipe
from meshtwin.sample_io import read_image
from meshtwin.sample_twin import (
    BuildError,
    frame_seed,
    sample_perception,
    track_warning,
    twin_for_sample,
)

if TYPE_CHECKING:
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.twin import DigitalTwin

__all__ = [
    "MAX_UE_DISTANCE_M",
    "BuildError",
    "BuildInputs",
    "BuiltTwin",
    "OnnxModelFiles",
    "build_and_save",
    "check_ue_fix",
    "codebooks_of_twin",
    "frame_seed",
    "perceive",
    "read_image",
    "sample_perception",
    "track_warning",
    "twin_for_sample",
]

PathLike = str | os.PathLike[str]


@dataclasses.dataclass(frozen=True)
class OnnxModelFiles:
    """The model files of the ``onnx`` perception backend.

    Attributes
    ----------
    depth_model : str or PathLike
        ONNX depth model.
    depth_kind : {"relative", "metric"}
        ``"relative"``: relative inverse depth (Depth Anything V2), scaled with the ground plane;
        ``"metric"``: metric depth in metres (PixelFormer-like).
    detector : str or PathLike or None
        ONNX YOLOv8/YOLO11 detector or ``-seg`` export; None: no detector.
    segmenter : tuple of str or PathLike, or None
        Segment Anything (encoder, decoder) ONNX files, prompted with the detections; must be
        two files and needs ``detector``. None: no segmenter.
    semantic : str or PathLike or None
        ONNX semantic segmentation model for the classes COCO lacks (tree, pole, building);
        None: geometric rules are used instead.
    """

    depth_model: PathLike
    depth_kind: str = "relative"
    detector: PathLike | None = None
    segmenter: tuple[PathLike, ...] | None = None
    semantic: PathLike | None = None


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
    ue_track_latlon_deg : ndarray, shape (k, 2), or None
        A dataset sample's fixes, oldest first (the last is ``ue_latlon_deg``), or with a GPS
        track fit the fitted line's ends (:func:`meshtwin.ue_track.track_for_row`): the UE's
        direction of motion for the twin builder; None for a single photo.
    """

    perception: PerceptionResult
    site: Site
    ue_latlon_deg: NDArray
    source: dict
    timings_s: dict
    ue_track_latlon_deg: NDArray | None = None


@dataclasses.dataclass(frozen=True)
class BuiltTwin:
    """A twin built from :class:`BuildInputs` and written to a folder.

    Attributes
    ----------
    twin : DigitalTwin
    summary : dict
        :meth:`DigitalTwin.summary` of the twin.
    warnings : tuple of str
        Messages of the warnings raised while building (UE not seen, meshes skipped, ...).
    timings_s : dict
        Seconds per stage: ``load`` and ``perception`` (from the inputs), the builder's own
        stages, and ``export`` (writing the folder).
    """

    twin: DigitalTwin
    summary: dict
    warnings: tuple[str, ...]
    timings_s: dict


#: Farthest a UE GPS fix may be from the BS [m]; mmWave links reach a few hundred metres.
MAX_UE_DISTANCE_M = 2000.0


def check_ue_fix(latlon_deg, site: Site, where: str) -> NDArray:
    """Refuse a UE GPS fix that is not finite or lies more than 2 km from the BS.

    Parameters
    ----------
    latlon_deg : array_like, shape (2,)
        The UE fix (latitude, longitude) [deg].
    site : Site
        The site whose BS the fix is measured from.
    where : str
        What to name in the error (an option or a file).

    Returns
    -------
    ndarray, shape (2,)
        The fix as float64.

    Raises
    ------
    BuildError
        Not finite, or farther than :data:`MAX_UE_DISTANCE_M` from the BS.
    """
    from meshtwin.gps import latlon_to_enu

    fix = np.asarray(latlon_deg, dtype=np.float64).reshape(-1)
    if fix.size != 2 or not np.all(np.isfinite(fix)):
        raise BuildError(f"{where}: UE GPS fix {fix.tolist()} is not a finite LAT,LON")
    bs_lat, bs_lon = site.bs_latlon_deg
    try:
        enu = latlon_to_enu(fix[0], fix[1], bs_lat, bs_lon)
    except ValueError as err:
        raise BuildError(f"{where}: UE GPS fix {fix.tolist()}: {err}") from None
    distance = float(np.hypot(*np.asarray(enu).reshape(-1)[:2]))
    if not distance <= MAX_UE_DISTANCE_M:
        raise BuildError(
            f"{where}: UE GPS fix {fix.tolist()} is {distance:.0f} m from the BS "
            f"({bs_lat}, {bs_lon}); at most {MAX_UE_DISTANCE_M:.0f} m is accepted"
        )
    return fix


def _onnx_perception(models: OnnxModelFiles | None, site: Site):
    """The ``onnx`` backend from the given model files."""
    from meshtwin.perception import onnx as ob

    if models is None or not models.depth_model:
        raise BuildError("--perception onnx needs --depth-model F (an ONNX depth model)")
    depth = ob.DepthModel(models.depth_model, kind=models.depth_kind)
    detector = ob.YoloDetector(models.detector) if models.detector else None
    segmenter = None
    if models.segmenter:
        if len(models.segmenter) != 2:
            given = ",".join(str(f) for f in models.segmenter)
            raise BuildError(f"--segmenter expects ENCODER,DECODER (two ONNX files), got {given!r}")
        if detector is None:
            raise BuildError("--segmenter is prompted with detections: give --detector too")
        segmenter = ob.SamSegmenter(models.segmenter[0], models.segmenter[1])
    semantic = ob.SemanticModel(models.semantic) if models.semantic else None
    return ob.OnnxPerception(depth, detector, segmenter, semantic, camera=site.camera)


def perceive(
    *,
    dataset: PathLike | None = None,
    index: int | None = None,
    image: PathLike | None = None,
    ue_gps: tuple[float, float] | None = None,
    site: PathLike | None = None,
    perception: str | None = None,
    noise: str = "mild",
    seed: int = 0,
    models: OnnxModelFiles | None = None,
    recall_frames: int = 0,
    gps_track_fixes: int = 1,
) -> BuildInputs:
    """Resolve a dataset sample or a single photo and run perception on it.

    Give either ``dataset`` and ``index`` (a sample), or ``image``, ``ue_gps`` and ``site``
    (a photo).

    Parameters
    ----------
    dataset : str or PathLike, optional
        DeepSense-layout scenario folder (real or synthetic).
    index : int, optional
        Sample index of ``dataset`` (a value of its CSV's ``index`` column).
    image : str or PathLike, optional
        A single photo instead of a dataset sample; its size must match the site's camera.
    ue_gps : (float, float), optional
        UE GPS fix (latitude, longitude) of ``image`` [deg].
    site : str or PathLike, optional
        Site file; required with ``image``, default ``dataset/site.json``.
    perception : {"oracle", "noisy", "onnx"}, optional
        Backend; default ``"oracle"`` for a sample, ``"onnx"`` for a photo. ``oracle`` and
        ``noisy`` read the ground-truth sidecars of synthetic data.
    noise : str
        Noise preset of the ``noisy`` backend: ``"clean"``, ``"mild"`` or ``"harsh"``.
    seed : int
        Run seed of the ``noisy`` backend; each frame is perceived with
        :func:`frame_seed` of it and the frame's sample index (as the benchmark does).
    models : OnnxModelFiles, optional
        Model files of the ``onnx`` backend (required by it).
    recall_frames : int
        A dataset sample only: recall the static objects its perception missed from the same
        backend's perception of up to this many of the latest earlier samples
        (:func:`meshtwin.sitetwin.recall.recall_for_row`; 0: none; recorded in
        ``source["recall"]``).
    gps_track_fixes : int
        A dataset sample only: place the UE at a constant-velocity fit through up to this many
        latest GPS fixes of its pass (:func:`meshtwin.ue_track.track_for_row`; 1: its own fix;
        recorded in ``source["gps_track"]``).

    Returns
    -------
    BuildInputs

    Raises
    ------
    BuildError
        Inconsistent or unreadable inputs, or a perception failure.
    """
    t0 = time.perf_counter()
    if (dataset is None) == (image is None):
        raise BuildError(
            "give either DATASET_DIR with --index, or --image with --ue-gps and --site"
        )
    try:
        if image is not None:
            return _perceive_photo(image, ue_gps, site, perception, models, t0)
        return _perceive_sample(
            dataset,
            index,
            site,
            perception,
            (noise, seed, recall_frames, gps_track_fixes),
            models,
            t0,
        )
    except PerceptionError as err:
        raise BuildError(str(err)) from None


def _perceive_photo(
    image: PathLike,
    ue_gps: tuple[float, float] | None,
    site_file: PathLike | None,
    perception: str | None,
    models: OnnxModelFiles | None,
    t0: float,
) -> BuildInputs:
    if ue_gps is None or site_file is None:
        raise BuildError("--image needs --ue-gps LAT,LON and --site SITE_FILE")
    backend = perception or "onnx"
    if backend != "onnx":
        raise BuildError(
            f"--perception {backend} needs the ground-truth sidecars of a synthetic dataset "
            "sample; a single photo needs --perception onnx"
        )
    site = load_site(site_file)
    rgb = read_image(image, site)
    check_ue_fix(ue_gps, site, "--ue-gps")
    t1 = time.perf_counter()
    result = _onnx_perception(models, site).run(rgb)
    t2 = time.perf_counter()
    source = {
        "image": str(Path(image).resolve()),
        "perception": "onnx",
        "site": site.to_dict(),
    }
    return BuildInputs(
        result,
        site,
        np.asarray(ue_gps, dtype=np.float64),
        source,
        {"load": t1 - t0, "perception": t2 - t1},
    )


def _perceive_sample(
    dataset: PathLike,
    index: int | None,
    site_file: PathLike | None,
    perception: str | None,
    draw: tuple[str, int, int, int],
    models: OnnxModelFiles | None,
    t0: float,
) -> BuildInputs:
    """``draw``: the noisy backend's preset and seed, the number of earlier rows to recall
    missed static objects from (0: none) and the number of the pass's latest GPS fixes to fit
    the UE position through (1: the sample's own)."""
    from meshtwin.data import read_dataset

    if index is None:
        raise BuildError("DATASET_DIR needs --index I (a value of the CSV's 'index' column)")
    site = load_site(site_file) if site_file else None
    ds = read_dataset(dataset, site=site)
    if ds.site is None:
        raise BuildError(
            f"{dataset}: no site.json; real DeepSense data has no BS heading or camera "
            "calibration, give them with --site SITE_FILE"
        )
    rows = np.nonzero(ds.index == index)[0]
    if rows.size == 0:
        raise BuildError(
            f"{dataset}: no sample with index {index} "
            f"(indices run from {int(ds.index.min())} to {int(ds.index.max())})"
        )
    row = int(rows[0])
    sample = ds[row]
    check_ue_fix(
        np.asarray(sample.ue_latlon_deg).reshape(-1, 2)[-1], ds.site, f"{dataset}: index {index}"
    )
    read_image(sample.image_path, ds.site)  # the image must be the site camera's
    t1 = time.perf_counter()
    backend = perception or "oracle"
    noise, seed, recall_frames, gps_track_fixes = draw
    model = None if backend in ("oracle", "noisy") else _onnx_perception(models, ds.site)
    recipe = TwinRecipe(
        perception=backend,
        noise=noise,
        seed=seed,
        recall_frames=recall_frames,
        gps_track_fixes=gps_track_fixes,
    )
    prepared = recipe.prepare(ds, row, model=model)
    source = dict(recipe.source(ds, row), dataset=str(Path(dataset).resolve()))
    timings = {"load": t1 - t0, "perception": prepared.timings_s["perception"]}
    if recall_frames:
        source["recall"] = {"frames": int(recall_frames), "recalled": prepared.recall_notes}
        timings["recall"] = prepared.timings_s["recall"]
    if prepared.track_info is not None:
        source["gps_track"] = prepared.track_info
    return BuildInputs(
        prepared.perception,
        ds.site,
        prepared.ue_latlon_deg,
        source,
        timings,
        prepared.ue_track_latlon_deg,
    )


def build_and_save(
    inputs: BuildInputs, out_dir: PathLike, meshing: MeshingConfig | None = None
) -> BuiltTwin:
    """Build the twin of perceived inputs and write it into a folder.

    Parameters
    ----------
    inputs : BuildInputs
        From :func:`perceive`.
    out_dir : str or PathLike
        Folder to write ``twin.json``, ``twin.glb``, ``points.npz``, ``meshes/*.ply`` and
        ``sionna/scene.xml`` into (only these are replaced; other files there are kept).
    meshing : meshtwin.reconstruct.meshing.MeshingConfig, optional
        Meshing method, solids and triangle budget; default the builder's.

    Returns
    -------
    BuiltTwin
        Every warning raised while building is recorded there (not shown).
    """
    import warnings

    from meshtwin.reconstruct.build import build_twin
    from meshtwin.twin import TwinWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TwinWarning)
        twin = build_twin(
            inputs.perception,
            inputs.site,
            inputs.ue_latlon_deg,
            meshing=meshing,
            source=inputs.source,
            ue_track_latlon_deg=inputs.ue_track_latlon_deg,
        )
    messages = [str(w.message) for w in caught]
    track_note = track_warning(inputs.source.get("gps_track"))
    if track_note:
        messages.append(track_note)
        twin.info.setdefault("warnings", []).append(track_note)
    t_build = time.perf_counter()
    twin.save(out_dir)
    t_end = time.perf_counter()
    summary = twin.summary()
    timings = dict(inputs.timings_s, **summary["timings_s"], export=t_end - t_build)
    return BuiltTwin(twin, summary, tuple(messages), timings)


def codebooks_of_twin(twin, site_file: str | None = None):
    """The (L2, L1) codebooks a twin was built for: from its recorded site, or a site file.

    Parameters
    ----------
    twin : DigitalTwin
    site_file : str, optional
        Site file whose codebooks replace the ones the twin recorded.

    Returns
    -------
    (Codebook, Codebook)
        The L2 and L1 codebooks (64 and 6 beams by default).

    Raises
    ------
    BuildError
        The twin records no site and no site file is given.
    """
    from meshtwin.data.site import site_from_dict

    if site_file is not None:
        site = load_site(site_file)
    elif "site" in twin.info.get("source", {}):
        site = site_from_dict(twin.info["source"]["site"], source="twin.json: info.source.site")
    else:
        raise BuildError("this twin records no site; give the site file with --site")
    return site.l2, site.l1
