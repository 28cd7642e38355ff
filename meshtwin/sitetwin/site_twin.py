"""The site twin: the static part of a BS's surroundings, fused from many frames and meshed once.

A :class:`SiteTwin` holds the static frame of :mod:`meshtwin.sitetwin.fusion`, the static objects
meshed from it by :func:`meshtwin.reconstruct.build.build_twin` (ground, buildings, trees, poles,
signs, parked vehicles) as a :class:`meshtwin.twin.DigitalTwin` without a UE, the
:class:`meshtwin.data.site.Site` it was built for and its provenance (the frames used). It saves
into one folder (written to a temporary folder, then renamed in; only its own files replaced):

=========================  =====================================================================
``site_twin.json``         format ``meshtwin-site-twin/1``: the site, the frames used, the
                           fusion settings, the summary
``static.npz``             the static frame: ``range_m``, ``class_id``, ``instance_id``,
                           ``support``, ``score``, ``parked``, each (H, W)
``twin.json`` and the rest the static objects as a twin folder (:meth:`DigitalTwin.save`: PLY
                           meshes, GLB, Sionna scene); its UE position is NaN
=========================  =====================================================================
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
import warnings
from pathlib import Path

import numpy as np

from meshtwin._io import atomic_write, make_temp_dir, read_json, read_npz, swap_in
from meshtwin.data.site import Site, site_from_dict
from meshtwin.gps import enu_to_latlon
from meshtwin.perception.base import PerceptionResult
from meshtwin.reconstruct.meshing import MeshingConfig
from meshtwin.sitetwin.fusion import StaticFrame, fuse_frames
from meshtwin.twin import DigitalTwin, TwinWarning

__all__ = [
    "SITE_TWIN_FORMAT",
    "SiteMismatchError",
    "SiteTwin",
    "build_site_twin",
    "check_same_site",
]

#: Value of ``site_twin.json``'s ``format`` key.
SITE_TWIN_FORMAT = "meshtwin-site-twin/1"

#: Tolerances of :func:`check_same_site`: positions [m], angles [deg], pixels [px], GPS [deg].
_TOL_M, _TOL_DEG, _TOL_PX, _TOL_LATLON_DEG = 1e-3, 1e-3, 1e-3, 1e-7


class SiteMismatchError(ValueError):
    """A site twin is used with a frame of another site (BS pose or camera differ)."""


@dataclasses.dataclass(frozen=True)
class SiteTwin:
    """The static twin of one site.

    Attributes
    ----------
    twin : DigitalTwin
        The static objects and the ground; ``ue_position_m`` is NaN, ``ue_seen`` False.
    static : StaticFrame
        The fused static frame (per-pixel range, class, instance, support), shape (H, W).
    site : Site
        The site it was built for (BS pose, camera, codebooks).
    provenance : dict
        ``frame_indices`` (the dataset's sample indices used, oldest first, or None),
        ``num_frames``, ``perception`` (the frames' backends), ``fusion`` (settings),
        ``source`` (e.g. the dataset folder), ``timings_s``.
    """

    twin: DigitalTwin
    static: StaticFrame
    site: Site
    provenance: dict

    @property
    def frame_indices(self) -> list[int] | None:
        """Sample indices of the frames fused (None when unknown)."""
        return self.provenance.get("frame_indices")

    def summary(self) -> dict:
        """Objects per class, triangles, frames used and the share of pixels never seen static."""
        s = self.twin.summary()
        return {
            "frames": self.static.num_frames,
            "frame_indices": self.frame_indices,
            "objects": s["objects"],
            "objects_per_class": s["objects_per_class"],
            "triangles": s["triangles"],
            "unknown_pixel_share": float(np.mean(~self.static.known)),
            "parked_pixel_share": float(np.mean(self.static.parked)),
            "timings_s": self.provenance.get("timings_s", {}),
        }

    # --- files --------------------------------------------------------------------------------

    def save(self, folder: str | os.PathLike[str]) -> Path:
        """Write the site twin into ``folder`` (never half-written; only its own files replaced)."""
        final = Path(folder)
        final.parent.mkdir(parents=True, exist_ok=True)
        stage = make_temp_dir(f".{final.name}.", final.parent)
        try:
            self.twin.save(stage)
            meta = {
                "format": SITE_TWIN_FORMAT,
                "site": self.site.to_dict(),
                "provenance": self.provenance,
                "static": {
                    "num_frames": self.static.num_frames,
                    "quantile": self.static.quantile,
                    "instances": self.static.instances,
                    "shape": list(self.static.shape),
                },
                "summary": self.summary(),
            }
            with atomic_write(stage / "site_twin.json") as f:
                json.dump(meta, f, indent=1, default=_json_default)
            with atomic_write(stage / "static.npz", "wb") as f:
                np.savez_compressed(f, **self.static.arrays())
            swap_in(stage, final)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        return final

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> SiteTwin:
        """Read a site twin written by :meth:`save`."""
        root = Path(folder)
        path = root / "site_twin.json"
        if not path.exists():
            raise FileNotFoundError(f"{root}: not a saved site twin (no site_twin.json)")
        d = read_json(path, "site twin file")
        if not isinstance(d, dict) or d.get("format") != SITE_TWIN_FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ValueError(f"{path}: expected format {SITE_TWIN_FORMAT!r}, got {got!r}")
        arrays = read_npz(root / "static.npz", "site twin arrays file")
        try:
            st = d["static"]
            static = StaticFrame.from_arrays(
                arrays, st["num_frames"], st["quantile"], st["instances"]
            )
            site, provenance = d["site"], d["provenance"]
        except (KeyError, TypeError) as err:
            raise ValueError(
                f"{path}: not a valid site twin ({type(err).__name__}: {err})"
            ) from None
        site = site_from_dict(site, source=f"{path}: site")
        return cls(DigitalTwin.load(root), static, site, provenance)


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


# --- building ---------------------------------------------------------------------------------


def _fix_behind(site: Site) -> np.ndarray:
    """A GPS fix 100 m behind the BS (outside the camera's view): build_twin then matches no UE."""
    h = np.radians(site.bs_heading_deg)
    enu = -100.0 * np.array([np.sin(h), np.cos(h)])
    lat, lon, _ = enu_to_latlon(enu, *site.bs_latlon_deg)
    return np.array([float(lat), float(lon)])


def _common_backend(perceptions) -> str:
    names = sorted({p.backend for p in perceptions})
    return names[0] if len(names) == 1 else "mixed:" + ",".join(names)


def build_site_twin(
    perceptions: list[PerceptionResult],
    site: Site,
    *,
    frame_indices: list[int] | None = None,
    quantile: float = 0.8,
    instances: str = "associate",
    meshing: MeshingConfig | None = None,
    source: dict | None = None,
) -> SiteTwin:
    """Fuse frames 0..k-1 of one site into its static frame and mesh it once.

    Parameters
    ----------
    perceptions : list of PerceptionResult, length k >= 1
        Perception of the frames (same camera, all of the site camera's size (H, W)). A single
        frame works (cold start: its vehicles and persons are left out, what they hide stays
        unknown).
    site : Site
    frame_indices : list of int, optional
        The frames' sample indices (provenance; must be one per frame).
    quantile, instances
        Fusion settings (:func:`meshtwin.sitetwin.fusion.fuse_frames`).
    meshing : MeshingConfig, optional
        Meshing of the static objects (default: the builder's; no smoothing for oracle frames).
    source : dict, optional
        Provenance recorded with the site twin (dataset folder, ...).

    Returns
    -------
    SiteTwin
    """
    if frame_indices is not None and len(frame_indices) != len(perceptions):
        raise ValueError(
            f"frame_indices has {len(frame_indices)} entries for {len(perceptions)} frames"
        )
    from meshtwin.reconstruct.build import build_twin

    t0 = time.perf_counter()
    static = fuse_frames(perceptions, site.camera, quantile=quantile, instances=instances)
    t1 = time.perf_counter()
    backend = _common_backend(perceptions)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TwinWarning)
        # the static part has no UE: its body belongs to each frame's twin
        static_meshing = dataclasses.replace(meshing, ue_body=False) if meshing else None
        twin = build_twin(
            static.to_perception(backend),
            site,
            _fix_behind(site),
            meshing=static_meshing,
            source=source,
        )
    t2 = time.perf_counter()
    notes = [str(w.message) for w in caught if "UE" not in str(w.message)]
    timings = {"fusion": t1 - t0, "meshing": t2 - t1}
    info = dict(twin.info, warnings=notes, timings_s=timings, site_twin=True)
    info.pop("ue_match_distance_m", None)
    static_twin = dataclasses.replace(
        twin, ue_position_m=np.full(3, np.nan), ue_seen=False, ue_object_id=None, info=info
    )
    provenance = {
        "frame_indices": None if frame_indices is None else [int(i) for i in frame_indices],
        "num_frames": static.num_frames,
        "perception": backend,
        "fusion": {"quantile": static.quantile, "instances": static.instances},
        "source": dict(source or {}),
        "timings_s": timings,
    }
    return SiteTwin(static_twin, static, site, provenance)


# --- site checks --------------------------------------------------------------------------------


def _site_fields(camera, bs, latlon) -> dict[str, tuple[float, float]]:
    """Named scalars of a site's geometry and their tolerances."""
    k, p = camera.intrinsics, camera.pose
    out = {
        "image width [px]": (k.width_px, _TOL_PX),
        "image height [px]": (k.height_px, _TOL_PX),
        "camera fx [px]": (k.fx_px, _TOL_PX),
        "camera fy [px]": (k.fy_px, _TOL_PX),
        "camera cx [px]": (k.cx_px, _TOL_PX),
        "camera cy [px]": (k.cy_px, _TOL_PX),
        "camera heading [deg]": (p.heading_deg, _TOL_DEG),
        "camera tilt [deg]": (p.tilt_deg, _TOL_DEG),
        "camera roll [deg]": (p.roll_deg, _TOL_DEG),
        "BS heading [deg]": (bs.heading_deg, _TOL_DEG),
        "BS latitude [deg]": (latlon[0], _TOL_LATLON_DEG),
        "BS longitude [deg]": (latlon[1], _TOL_LATLON_DEG),
    }
    for axis, c, b in zip("xyz", p.position_m, bs.position_m, strict=True):
        out[f"camera {axis} [m]"] = (c, _TOL_M)
        out[f"BS {axis} [m]"] = (b, _TOL_M)
    return out


def check_same_site(site_twin: SiteTwin, site: Site, where: str = "the site twin") -> None:
    """Raise :class:`SiteMismatchError` (one line) if ``site``'s BS pose or camera differ from
    the ones the site twin was built for.

    Parameters
    ----------
    site_twin : SiteTwin
    site : Site
        The frame's site.
    where : str
        How the message names the site twin (e.g. its folder).
    """
    t = site_twin.twin
    mine = _site_fields(t.camera, t.bs, t.reference_latlon_deg)
    theirs = _site_fields(site.camera, site.bs, site.bs_latlon_deg)
    diff = []
    for name, (value, _) in theirs.items():
        ours, tol = mine[name]
        if not abs(float(ours) - float(value)) <= tol:
            diff.append(f"{name} {float(ours):.7g} vs {float(value):.7g}")
    if diff:
        raise SiteMismatchError(
            f"{where} was built for site {site_twin.site.name!r}, not for the frame's site "
            f"{site.name!r}: {'; '.join(diff[:4])}{' ...' if len(diff) > 4 else ''} "
            "(build a site twin from this site's frames)"
        )
