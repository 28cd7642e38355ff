"""The streaming beam predictor: one frame in, the best beams out, state kept across frames.

:class:`BeamPredictor` holds what does not change from frame to frame: the site twin's static
objects, the persistent Sionna RT scene of them (:class:`meshtwin.sitetwin.scene.SiteScene`,
its acceleration structure built once; each frame swaps its dynamic objects in and out), the
codebooks and, per pass of the UE, the latest GPS fixes that the track fit runs through. Each
:meth:`BeamPredictor.predict` call perceives one frame with the :class:`meshtwin.recipe.
TwinRecipe`, fits the UE's track through the fixes seen so far (never a later frame: frames
must come in sample-index order), meshes the frame's vehicles, persons and UE onto the site twin
(:func:`meshtwin.sitetwin.combine.twin_with_site`), traces it (mesh mode) or evaluates the
paper's point reflectors (point mode) and ranks the beams. Every stage is timed.

The twin of a frame is the one ``meshtwin build DATASET --index I --site-twin SITE`` builds with
the same recipe and seed (``tests/predict``).
"""

from __future__ import annotations

import collections
import dataclasses
import time

import numpy as np
from numpy.typing import NDArray

from meshtwin.recipe import TwinRecipe
from meshtwin.sample_io import BuildError, track_warning

__all__ = ["PREDICT_MODES", "STAGES", "BeamPrediction", "BeamPredictor", "PredictError"]

#: The simulators a predictor can rank beams with.
PREDICT_MODES = ("mesh", "point")

#: The timed stages of one prediction, in order (:attr:`BeamPrediction.latency_s`).
STAGES = ("perception", "track", "dynamic_meshing", "scene_edit", "trace", "ranking")


class PredictError(BuildError):
    """A frame the predictor cannot take (out of order, another site, unreadable)."""


@dataclasses.dataclass(frozen=True, eq=False)
class BeamPrediction:
    """The predicted beams of one frame.

    Attributes
    ----------
    sample_index : int
        The frame's sample index.
    mode : {"mesh", "point"}
        The simulator that ranked the beams (``"point"`` also where the mesh mode fell back).
    l2_beams, l1_beams : ndarray of int, shape (k,), (k1,)
        The top-k L2 beams (of 64) and L1 beams (of 6), best first, 0-based.
    l2_power, l1_power : ndarray, shape (k,), (k1,)
        Their predicted powers (linear, the simulator's units: relative, not calibrated).
    confidence_margin_db : float
        How far the best L2 beam's predicted power lies above the second's [dB] (inf when the
        second is 0): a small margin says that a short sweep of the top-k is worth its time.
    ue_latlon_deg : ndarray, shape (2,)
        The UE position the twin was built at (latitude, longitude) [deg]: the track fit's.
    ue_position_m : ndarray, shape (3,)
        The UE antenna in the site's ENU frame [m].
    latency_s : dict of str -> float
        Seconds per stage (:data:`STAGES`) and ``total``.
    fallback : str or None
        Why the mesh mode handed over to the point mode (``ue_inside_mesh``, ``no_paths``).
    warnings : tuple of str
        The twin's build warnings (UE not seen, objects dropped, fixes rejected).
    """

    sample_index: int
    mode: str
    l2_beams: NDArray
    l2_power: NDArray
    l1_beams: NDArray
    l1_power: NDArray
    confidence_margin_db: float
    ue_latlon_deg: NDArray
    ue_position_m: NDArray
    latency_s: dict
    fallback: str | None = None
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        """A JSON-ready dict (one line of ``meshtwin predict``'s output)."""
        margin = self.confidence_margin_db
        return {
            "sample_index": int(self.sample_index),
            "mode": self.mode,
            "l2_beams": [int(b) for b in self.l2_beams],
            "l2_power": [float(p) for p in self.l2_power],
            "l1_beams": [int(b) for b in self.l1_beams],
            "l1_power": [float(p) for p in self.l1_power],
            "confidence_margin_db": float(margin) if np.isfinite(margin) else None,
            "ue_latlon_deg": [float(v) for v in self.ue_latlon_deg],
            "ue_position_m": [float(v) for v in self.ue_position_m],
            "latency_s": {k: float(v) for k, v in self.latency_s.items()},
            "fallback": self.fallback,
            "warnings": list(self.warnings),
        }


def _margin_db(powers: NDArray) -> float:
    p = np.sort(np.asarray(powers, dtype=np.float64))[::-1]
    if p.size < 2 or p[0] <= 0:
        return 0.0
    return float("inf") if p[1] <= 0 else float(10.0 * np.log10(p[0] / p[1]))


class BeamPredictor:
    """Predict each frame's best beams from a site twin, frame after frame.

    Parameters
    ----------
    site_twin : meshtwin.sitetwin.site_twin.SiteTwin
        The static part of the site, built from frames before the first one to predict.
    recipe : TwinRecipe, optional
        Perception, seed, meshing of the dynamic objects and track fit (default: the oracle, the
        benchmark's dt_mesh meshing and track fit). Its ``recall_frames`` play no role: the site
        twin holds the static part.
    mode : {"mesh", "point"}
        Rank with Sionna RT on the meshes (default) or with the paper's point reflectors (on
        the frame's visible surfaces, without the recipe's completion steps, as the
        benchmark's ``dt_point``; the frame's objects are not meshed, which changes no
        reflector).
    sim_cfg : meshtwin.propagation.sionna_mesh.MeshSimConfig, optional
        Mesh-mode settings (default: the benchmark's, :func:`meshtwin.benchmark.twins.
        mesh_sim_config`).
    top_k : int
        L2 beams to report (the L1 beams: all 6 ranked, at most ``top_k``).
    model : meshtwin.perception.onnx.OnnxPerception, optional
        The models of an ``onnx`` recipe.
    site : meshtwin.data.site.Site, optional
        The site whose codebooks rank the beams (default the site twin's); frames must come
        from the same BS pose and camera.

    Attributes
    ----------
    frames : int
        Frames predicted so far.
    last_twin : DigitalTwin or None
        The twin of the latest frame predicted (to save or view it).
    """

    def __init__(
        self,
        site_twin,
        recipe: TwinRecipe | None = None,
        *,
        mode: str = "mesh",
        sim_cfg=None,
        top_k: int = 3,
        model=None,
        site=None,
    ):
        from meshtwin.benchmark.protocol import BenchmarkConfig
        from meshtwin.benchmark.twins import mesh_sim_config

        if mode not in PREDICT_MODES:
            raise PredictError(f"mode: expected one of {', '.join(PREDICT_MODES)}, got {mode!r}")
        if isinstance(top_k, bool) or not isinstance(top_k, (int, np.integer)) or top_k < 1:
            raise PredictError(f"top_k: expected an integer >= 1, got {top_k!r}")
        bench = BenchmarkConfig(scenarios=())
        self.recipe = recipe if recipe is not None else TwinRecipe.of_benchmark(bench)
        self.site_twin = site_twin
        self.site = site if site is not None else site_twin.site
        self.mode = mode
        self.top_k = int(top_k)
        self.model = model
        self.sim_cfg = sim_cfg if sim_cfg is not None else mesh_sim_config(bench)
        # the point mode reads the reflectors only: no completion (the benchmark's dt_point
        # twin) and no meshes of the frame's objects (the same reflectors, without the time)
        self.meshing = self.recipe.meshing
        if mode == "point":
            self.meshing = dataclasses.replace(self.recipe.per_frame().meshing, method="none")
        self.l2, self.l1 = self.site.l2, self.site.l1
        self.scene = None
        if mode == "mesh":
            from meshtwin.sitetwin.scene import SiteScene

            self.scene = SiteScene(site_twin, self.l2, self.l1, self.sim_cfg)
        n = self.recipe.gps_track_fixes
        self._passes: dict[int, collections.deque] = collections.defaultdict(
            lambda: collections.deque(maxlen=n)
        )
        self._last_index: int | None = None
        self.frames = 0
        self.last_twin = None

    def _check_order(self, frame) -> None:
        if self._last_index is not None and frame.sample_index <= self._last_index:
            raise PredictError(
                f"frame {frame.sample_index}: frames must come in sample-index order (the last "
                f"one was {self._last_index}); a streaming predictor never looks back or ahead"
            )

    def observe(self, frame) -> None:
        """Take a frame's GPS fix into the UE's track without predicting it (frames before the
        first to predict, or those a resumed run predicted already)."""
        self._check_order(frame)
        self._remember(frame)
        self._last_index = frame.sample_index

    def _remember(self, frame) -> list:
        """Add the frame's newest fix to its pass; the pass's latest fixes, this one last."""
        entry = (frame.sample_index, frame.time_stamp, frame.ue_latlon_deg[-1])
        if frame.seq_index < 0:
            return [entry]
        queue = self._passes[frame.seq_index]
        queue.append(entry)
        return list(queue)

    def _track(self, frame) -> tuple[NDArray, NDArray, dict | None]:
        """The UE's fitted position from this frame's fix and its pass's latest earlier ones."""
        from meshtwin.ue_track import fit_pass_track

        n = self.recipe.gps_track_fixes
        history = self._remember(frame)
        index = np.array([h[0] for h in history])
        newest = np.stack([h[2] for h in history])
        fix, track, info = fit_pass_track(
            self.site, frame.ue_latlon_deg, newest, [h[1] for h in history], index, n
        )
        return fix, track, info if n > 1 else None

    def predict(self, frame) -> BeamPrediction:
        """The best beams of one frame.

        Parameters
        ----------
        frame : meshtwin.predict.frames.Frame
            A later sample than every frame predicted so far.

        Returns
        -------
        BeamPrediction

        Raises
        ------
        PredictError
            The frame is not later than the last one, or comes from another site.
        """
        import warnings

        from meshtwin.sitetwin.combine import twin_with_site
        from meshtwin.sitetwin.site_twin import SiteMismatchError
        from meshtwin.twin import TwinWarning

        index = frame.sample_index
        self._check_order(frame)
        t = [time.perf_counter()]
        per = self.recipe.perceive(frame.ds, frame.row, self.model)
        t.append(time.perf_counter())
        fix, track, track_info = self._track(frame)
        t.append(time.perf_counter())
        source = dict(self.recipe.source(frame.ds, frame.row), site_twin="predictor")
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", TwinWarning)
                twin = twin_with_site(
                    self.site_twin,
                    per,
                    frame.ds.site,
                    fix,
                    meshing=self.meshing,
                    source=source,
                    sample_index=index,
                    ue_track_latlon_deg=track,
                )
        except SiteMismatchError as err:
            raise PredictError(f"frame {index}: {err}") from None
        notes = [str(w.message) for w in caught]
        note = track_warning(track_info)
        if note:
            notes.append(note)
        t.append(time.perf_counter())
        powers, mode, fallback, t_edit = self._beam_powers(twin)
        t.append(t_edit)
        t.append(time.perf_counter())
        l2_rank = np.argsort(-powers[0], kind="stable")[: self.top_k]
        l1_rank = np.argsort(-powers[1], kind="stable")[: self.top_k]
        t.append(time.perf_counter())
        latency = {s: t[i + 1] - t[i] for i, s in enumerate(STAGES)}
        latency["total"] = t[-1] - t[0]
        self._last_index = index
        self.frames += 1
        self.last_twin = twin
        return BeamPrediction(
            sample_index=index,
            mode=mode,
            l2_beams=l2_rank,
            l2_power=powers[0][l2_rank],
            l1_beams=l1_rank,
            l1_power=powers[1][l1_rank],
            confidence_margin_db=_margin_db(powers[0]),
            ue_latlon_deg=np.asarray(fix, dtype=np.float64),
            ue_position_m=np.asarray(twin.ue_position_m, dtype=np.float64),
            latency_s=latency,
            fallback=fallback,
            warnings=tuple(notes),
        )

    def _beam_powers(self, twin) -> tuple[tuple[NDArray, NDArray], str, str | None, float]:
        """((L2, L1) beam powers, mode used, fallback reason, time the scene edit ended): the
        mesh mode with the benchmark's fallback to the point mode where it cannot run or finds
        no path."""
        from meshtwin.propagation.point_reflector import simulate_point
        from meshtwin.propagation.sionna_mesh import simulate_or_why

        fallback = None
        if self.scene is not None:
            simulator = self.scene.simulator(twin)
            t_edit = time.perf_counter()
            res, fallback = simulate_or_why(simulator)
            if res is not None:
                return (res.l2_powers, res.l1_powers), "mesh", None, t_edit
        else:
            t_edit = time.perf_counter()
        res = simulate_point(twin, self.l2.patterns, self.l1.patterns)
        return (res.l2_powers, res.l1_powers), "point", fallback, t_edit
