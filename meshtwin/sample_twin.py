"""The twin of one synthetic dataset sample, the same wherever it is built: each frame's
perception seed (:func:`frame_seed`), its oracle or noisy perception from the ground-truth
sidecars (:func:`sample_perception`), and the twin with the recall of missed static objects and
the GPS track fit (:func:`twin_for_sample`). ``meshtwin build``, the benchmark's twin stage and
the fidelity ladder all come here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from meshtwin.perception.base import PerceptionResult

__all__ = ["BuildError", "frame_seed", "sample_perception", "track_warning", "twin_for_sample"]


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


def _sidecar_perception(ds, row: int, backend: str, noise: str, seed: int, shape):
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


def twin_for_sample(
    ds,
    row: int,
    perception: str = "oracle",
    noise: str = "mild",
    seed: int = 0,
    meshing=None,
    *,
    perceived: PerceptionResult | None = None,
    ue_fix_latlon_deg: ArrayLike | None = None,
    recall_frames: int = 0,
    gps_track_fixes: int = 1,
):
    """Build the twin of one dataset row (synthetic data: oracle or noisy perception): the
    :class:`meshtwin.recipe.TwinRecipe` of these arguments.

    Warnings of the build (UE not seen, skipped meshes) are recorded in ``twin.info`` only.

    Parameters
    ----------
    ds : meshtwin.data.Dataset
        A synthetic dataset with its site (ground-truth sidecars).
    row : int
        Row of ``ds`` (0-based position, not the CSV's ``index``).
    perception : {"oracle", "noisy"}
    noise : str
        Noise preset of the ``noisy`` backend: ``"clean"``, ``"mild"`` or ``"harsh"``.
    seed : int
        Run seed of the ``noisy`` backend (each frame's draw: :func:`frame_seed`).
    meshing : meshtwin.reconstruct.meshing.MeshingConfig, optional
    perceived : PerceptionResult, optional
        The row's perception already run (:func:`sample_perception` with the same arguments),
        to build several twins of one sample without perceiving it again.
    ue_fix_latlon_deg : array_like, shape (2,), optional
        A UE GPS fix (latitude, longitude) [deg] in place of the row's own fixes (e.g. the true
        position, to measure what the GPS error costs the twin).
    recall_frames : int
        Recall the static objects the row's perception missed from the perceptions of up to
        this many of the latest earlier rows (:func:`meshtwin.sitetwin.recall.recall_for_row`;
        0: none). The notes go to ``twin.info["recall"]``.
    gps_track_fixes : int
        Place the UE at a constant-velocity fit through up to this many latest fixes of its pass
        (:func:`meshtwin.ue_track.track_for_row`; only earlier rows; 1: the row's own fix). The
        fit's record goes to ``twin.info["gps_track"]``. Ignored with ``ue_fix_latlon_deg``.

    Returns
    -------
    DigitalTwin
    """
    from meshtwin.recipe import TwinRecipe

    recipe = TwinRecipe(
        perception=perception,
        noise=noise,
        seed=seed,
        meshing=meshing,
        recall_frames=recall_frames,
        gps_track_fixes=gps_track_fixes,
    )
    return recipe.twin(ds, row, perceived=perceived, ue_fix_latlon_deg=ue_fix_latlon_deg)


def sample_perception(
    ds, row: int, perception: str = "oracle", noise: str = "mild", seed: int = 0
) -> PerceptionResult:
    """The oracle or noisy perception of one synthetic dataset row (from its sidecars); the
    ``noisy`` backend is seeded with :func:`frame_seed` of the run seed ``seed`` and the row's
    sample index."""
    from meshtwin.recipe import TwinRecipe

    if perception not in ("oracle", "noisy"):
        raise BuildError(f"perception {perception!r} needs images and models; use oracle or noisy")
    return TwinRecipe(perception=perception, noise=noise, seed=seed).perceive(ds, row)
