"""The twin of one synthetic dataset sample by name: :func:`twin_for_sample` and
:func:`sample_perception` are the :class:`meshtwin.recipe.TwinRecipe` of their arguments (the
fidelity ladder and the adaptation runs call them); :func:`frame_seed`, :class:`BuildError` and
:func:`track_warning` come from :mod:`meshtwin.sample_io`.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from meshtwin.perception.base import PerceptionResult
from meshtwin.recipe import TwinRecipe
from meshtwin.sample_io import BuildError, frame_seed, track_warning

__all__ = ["BuildError", "frame_seed", "sample_perception", "track_warning", "twin_for_sample"]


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
    if perception not in ("oracle", "noisy"):
        raise BuildError(f"perception {perception!r} needs images and models; use oracle or noisy")
    return TwinRecipe(perception=perception, noise=noise, seed=seed).perceive(ds, row)
