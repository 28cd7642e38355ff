"""One recipe for a twin: how a dataset sample's twin is made, wherever it is made.

A :class:`TwinRecipe` holds every choice that makes a sample's twin: the perception backend and
its noise preset, the seed policy of the noisy backend (:func:`frame_seed` of the run seed and
the frame's sample index), the meshing and completion steps, the recall of missed static
objects from earlier frames and the GPS track fit. ``meshtwin build``
(:func:`meshtwin.workflows.perceive`), the benchmark's twin stage
(:func:`meshtwin.benchmark.twins.twin_task`, :meth:`TwinRecipe.of_benchmark`), the fidelity
ladder (:func:`meshtwin.sample_twin.twin_for_sample`) and the streaming predictor
(:class:`meshtwin.predict.BeamPredictor`) all build through it, so the same sample and seed give
the same twin in each (``tests/test_recipe.py``).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.perception.base import PerceptionResult
from meshtwin.reconstruct.meshing import MeshingConfig
from meshtwin.sample_io import BuildError, frame_seed, read_image, sidecar_perception, track_warning

__all__ = ["PERCEPTION_BACKENDS", "RecipeInputs", "TwinRecipe"]

#: Perception backends a recipe can name: the ground-truth sidecars of synthetic data as they
#: are (``oracle``) or degraded (``noisy``), or ONNX models on the image (``onnx``).
PERCEPTION_BACKENDS = ("oracle", "noisy", "onnx")


@dataclasses.dataclass(frozen=True, eq=False)
class RecipeInputs:
    """What a recipe gives a sample's twin before meshing.

    Attributes
    ----------
    perception : PerceptionResult
        The sample's perception, with the static objects recalled from earlier frames.
    ue_latlon_deg : ndarray, shape (2,)
        The UE position to build the twin at (latitude, longitude) [deg].
    ue_track_latlon_deg : ndarray, shape (k, 2)
        The UE's recent track, oldest first (its direction of motion).
    track_info : dict or None
        The track fit's record (:func:`meshtwin.ue_track.track_for_row`); None when the recipe
        takes the sample's own fix.
    recall_notes : list or None
        What the recall added (:func:`meshtwin.sitetwin.recall.recall_for_row`); None without it.
    timings_s : dict of str -> float
        ``perception`` and ``recall`` [s].
    """

    perception: PerceptionResult
    ue_latlon_deg: NDArray
    ue_track_latlon_deg: NDArray
    track_info: dict | None
    recall_notes: list | None
    timings_s: dict


def _check_count(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise BuildError(f"TwinRecipe.{name}: expected an integer >= {low}, got {value!r}")
    return int(value)


@dataclasses.dataclass(frozen=True)
class TwinRecipe:
    """How a dataset sample's twin is made.

    Attributes
    ----------
    perception : {"oracle", "noisy", "onnx"}
        Perception backend (:data:`PERCEPTION_BACKENDS`); ``onnx`` needs a model at each call.
    noise : str
        Noise preset of the ``noisy`` backend (``clean``, ``mild``, ``harsh``).
    seed : int
        Run seed of the ``noisy`` backend: each frame's draw is :func:`frame_seed` of it and the
        frame's sample index, whichever twin the frame serves.
    meshing : MeshingConfig
        Meshing and completion steps (amodal completion, the UE's car, the UE from the image).
    recall_frames : int
        Recall the static objects a frame's perception missed from up to this many of the latest
        earlier frames (0: none).
    gps_track_fixes : int
        Place the UE at a constant-velocity fit through up to this many latest fixes of its pass
        (1: the frame's own fix).
    """

    perception: str = "oracle"
    noise: str = "mild"
    seed: int = 0
    meshing: MeshingConfig = dataclasses.field(default_factory=MeshingConfig)
    recall_frames: int = 0
    gps_track_fixes: int = 1

    def __post_init__(self) -> None:
        if self.perception not in PERCEPTION_BACKENDS:
            raise BuildError(
                f"TwinRecipe.perception: expected one of {', '.join(PERCEPTION_BACKENDS)}, got "
                f"{self.perception!r}"
            )
        _check_count("seed", self.seed, 0)
        _check_count("recall_frames", self.recall_frames, 0)
        _check_count("gps_track_fixes", self.gps_track_fixes, 1)
        if self.meshing is None:
            object.__setattr__(self, "meshing", MeshingConfig())

    @classmethod
    def of_benchmark(cls, cfg, seed: int = 0) -> TwinRecipe:
        """The mesh rows' twin of a benchmark run (:class:`~meshtwin.benchmark.protocol.
        BenchmarkConfig`) for one of its perception seeds."""
        return cls(
            perception=cfg.perception,
            noise=cfg.noise,
            seed=int(seed),
            meshing=MeshingConfig(
                completion=cfg.mesh_completion,
                ue_body=cfg.mesh_ue_body,
                ue_from_image=cfg.mesh_ue_from_image,
            ),
            recall_frames=int(cfg.mesh_recall_frames),
            gps_track_fixes=int(cfg.mesh_gps_track_fixes),
        )

    @property
    def completed(self) -> bool:
        """Whether the twin differs from the per-frame, visible-surface twin
        (:meth:`per_frame`): a completion step, the recall or the track fit."""
        m = self.meshing
        return bool(
            m.completion != "visible"
            or m.ue_body
            or m.ue_from_image
            or self.recall_frames > 0
            or self.gps_track_fixes > 1
        )

    def per_frame(self) -> TwinRecipe:
        """The same perception's per-frame, visible-surface twin: default meshing, no recall,
        the frame's own fix (the point mode's twin in the benchmark)."""
        return dataclasses.replace(
            self, meshing=MeshingConfig(), recall_frames=0, gps_track_fixes=1
        )

    @property
    def label(self) -> str:
        """The perception as twins record it: ``oracle``, ``noisy:PRESET`` or ``onnx``."""
        return f"noisy:{self.noise}" if self.perception == "noisy" else self.perception

    def frame_seed(self, sample_index: int) -> int:
        """The noisy backend's seed for the frame of ``sample_index`` (:func:`frame_seed`)."""
        return frame_seed(self.seed, int(sample_index))

    def perceive(self, ds, row: int, model=None) -> PerceptionResult:
        """One dataset row's perception (no recall).

        Parameters
        ----------
        ds : meshtwin.data.Dataset
            With its site; synthetic (ground-truth sidecars) for ``oracle`` and ``noisy``.
        row : int
            Row of ``ds`` (0-based).
        model : meshtwin.perception.onnx.OnnxPerception, optional
            The ``onnx`` backend's models (required by it), run on the row's image.
        """
        if self.perception == "onnx":
            if model is None:
                raise BuildError("TwinRecipe: perception onnx needs its models")
            return model.run(read_image(ds[row].image_path, ds.site))
        if ds.sidecar_paths[row] is None:
            raise BuildError(
                f"perception {self.perception!r} reads the ground-truth sidecars of synthetic "
                f"data; {ds.root} has none (use onnx models)"
            )
        k = ds.site.camera.intrinsics
        seed = self.frame_seed(int(ds.index[row]))
        shape = (k.height_px, k.width_px)
        return sidecar_perception(ds, row, self.perception, self.noise, seed, shape)

    def prepare(
        self,
        ds,
        row: int,
        *,
        model=None,
        perceived: PerceptionResult | None = None,
        track: bool = True,
    ) -> RecipeInputs:
        """A row's perception, recall and UE track: everything of its twin but the meshing.

        Parameters
        ----------
        ds : meshtwin.data.Dataset
        row : int
        model : OnnxPerception, optional
            For the ``onnx`` backend.
        perceived : PerceptionResult, optional
            The row's own perception already run (:meth:`perceive`).
        track : bool
            Fit the UE track (else the row's own fix).
        """
        from meshtwin.ue_track import track_for_row

        t0 = time.perf_counter()
        per = perceived if perceived is not None else self.perceive(ds, row, model)
        t1 = time.perf_counter()
        notes = None
        if self.recall_frames:
            from meshtwin.sitetwin.recall import recall_for_row

            def earlier(r: int) -> PerceptionResult:
                return self.perceive(ds, r, model)

            per, notes = recall_for_row(ds.index, row, per, self.recall_frames, earlier)
        t2 = time.perf_counter()
        fixes = self.gps_track_fixes if track else 1
        fix, path, info = track_for_row(ds, row, fixes)
        return RecipeInputs(
            per,
            fix,
            path,
            info if fixes > 1 else None,
            notes,
            {"perception": t1 - t0, "recall": t2 - t1},
        )

    def source(self, ds, row: int) -> dict:
        """The provenance a twin of ``ds``'s row records."""
        return {
            "dataset": str(ds.root),
            "index": int(ds.index[row]),
            "perception": self.label,
            "site": ds.site.to_dict(),
        }

    def twin(
        self,
        ds,
        row: int,
        *,
        model=None,
        perceived: PerceptionResult | None = None,
        ue_fix_latlon_deg: ArrayLike | None = None,
    ):
        """The twin of one dataset row; the build's warnings are recorded in ``twin.info`` only.

        Parameters
        ----------
        ds, row, model, perceived
            As :meth:`prepare`.
        ue_fix_latlon_deg : array_like, shape (2,), optional
            A UE fix (latitude, longitude) [deg] in place of the recipe's (e.g. the true
            position); no track fit then.

        Returns
        -------
        DigitalTwin
        """
        inputs = self.prepare(
            ds, row, model=model, perceived=perceived, track=ue_fix_latlon_deg is None
        )
        track = inputs.ue_track_latlon_deg
        if ue_fix_latlon_deg is not None:
            track = np.asarray(ue_fix_latlon_deg, dtype=np.float64).reshape(1, 2)
        return self.twin_of_inputs(inputs, ds.site, self.source(ds, row), track)

    def twin_of_inputs(self, inputs: RecipeInputs, site, source: dict, track=None):
        """The twin of prepared inputs (:meth:`prepare`), at ``track[-1]`` (default the inputs'
        track); warnings are recorded in ``twin.info`` only."""
        import warnings

        from meshtwin.reconstruct.build import build_twin
        from meshtwin.twin import TwinWarning

        track = inputs.ue_track_latlon_deg if track is None else track
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TwinWarning)
            twin = build_twin(
                inputs.perception,
                site,
                track[-1],
                meshing=self.meshing,
                ue_track_latlon_deg=track,
                source=source,
            )
        if inputs.recall_notes is not None:
            twin.info["recall"] = {"frames": self.recall_frames, "recalled": inputs.recall_notes}
        if inputs.track_info is not None:
            twin.info["gps_track"] = inputs.track_info
            note = track_warning(inputs.track_info)
            if note:
                twin.info.setdefault("warnings", []).append(note)
        return twin
