"""Sionna RT on the mesh twin: the twin's meshes, materials and ground as a radio scene.

The UE transmits from its GPS position (antenna height from the site file); the BS receives with
its 16-element array at its pose (:mod:`meshtwin._rt`). Beam powers are |w_k^H h|^2 of the
coherent per-element channel; the profile is the path powers at their exact arrival azimuths
convolved with the receiver response s(alpha)
(:func:`meshtwin.propagation.base.profile_from_paths`), so that both simulators feed Eq. 2 and
the adaptation alike. A :class:`MeshSimulator` builds the scene once and reuses it for every UE
position.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike

from meshtwin import _rt
from meshtwin.beams.codebook import Codebook
from meshtwin.geometry import point_in_mesh
from meshtwin.propagation.base import SimulationResult, profile_from_paths
from meshtwin.propagation.wideband import wideband_channel

__all__ = ["MESH_TRACE_DEFAULTS", "MeshSimConfig", "MeshSimulator", "UEInsideMeshError"]


class UEInsideMeshError(ValueError):
    """The UE antenna lies inside a closed mesh of the twin (no path could leave it)."""


#: The mesh mode's path-solver settings that differ from :class:`meshtwin._rt.TraceConfig`'s
#: defaults (fewer bounces and rays per UE).
MESH_TRACE_DEFAULTS = MappingProxyType({"max_depth": 2, "samples_per_src": 200_000})


def _default_trace() -> _rt.TraceConfig:
    return _rt.TraceConfig(**MESH_TRACE_DEFAULTS)


@dataclasses.dataclass(frozen=True)
class MeshSimConfig:
    """Settings of the mesh-mode simulator.

    Build one with :meth:`of` (the mesh mode's defaults, some fields overridden) or from a whole
    :class:`meshtwin._rt.TraceConfig`. Note that ``MeshSimConfig(trace=TraceConfig(max_depth=1))``
    takes TraceConfig's own defaults for the other fields (300 000 rays), not the mesh mode's.

    Attributes
    ----------
    trace : meshtwin._rt.TraceConfig
        Propagation mechanisms, interactions per path, rays shot from the UE and seed of the path
        solver. Default: TraceConfig with :data:`MESH_TRACE_DEFAULTS` (2 interactions, 200 000
        rays; line of sight, specular and diffuse reflection and diffraction on, refraction and
        edge diffraction off; seed 1).
    subcarriers : int
        Beam powers are the mean of |w^H h(f_m)|^2 over this many frequencies spread over
        ``bandwidth_hz`` (:func:`meshtwin.propagation.wideband.wideband_channel`), as a wideband
        power detector measures them; 1 (default): |w^H h|^2 at the carrier.
    bandwidth_hz : float
        The receiver's measured bandwidth [Hz].

    Examples
    --------
    >>> MeshSimConfig.of(max_depth=1, diffuse=False).trace.samples_per_src
    200000
    >>> MeshSimConfig() == MeshSimConfig.of()
    True
    """

    trace: _rt.TraceConfig = dataclasses.field(default_factory=_default_trace)
    subcarriers: int = 1
    bandwidth_hz: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.subcarriers, bool) or int(self.subcarriers) < 1:
            raise ValueError(f"MeshSimConfig.subcarriers: expected >= 1, got {self.subcarriers!r}")
        if self.subcarriers > 1 and not (np.isfinite(self.bandwidth_hz) and self.bandwidth_hz > 0):
            raise ValueError(
                "MeshSimConfig.bandwidth_hz: expected a positive bandwidth [Hz] with "
                f"subcarriers > 1, got {self.bandwidth_hz!r}"
            )

    @classmethod
    def of(cls, subcarriers: int = 1, bandwidth_hz: float = 0.0, **trace_fields) -> MeshSimConfig:
        """The mesh mode's defaults with some :class:`meshtwin._rt.TraceConfig` fields replaced.

        Parameters
        ----------
        subcarriers : int
            Frequencies across ``bandwidth_hz`` the beam powers are averaged over (1: the
            narrowband coherent power at the carrier).
        bandwidth_hz : float
            The receiver's measured bandwidth [Hz] (with ``subcarriers`` > 1).
        **trace_fields
            TraceConfig fields (``max_depth``, ``samples_per_src``, ``diffuse``, ``diffraction``,
            ``refraction``, ``seed``, ...).
        """
        trace = _rt.TraceConfig(**{**MESH_TRACE_DEFAULTS, **trace_fields})
        return cls(trace=trace, subcarriers=int(subcarriers), bandwidth_hz=float(bandwidth_hz))


class MeshSimulator:
    """Sionna RT simulation of one twin, reusing the scene across UE positions.

    Parameters
    ----------
    twin : DigitalTwin
    l2, l1 : Codebook
        Codebooks with weights (beam powers |w^H h|^2).
    config : MeshSimConfig
    class_materials : dict of class -> RadioMaterialSpec, optional
        Per-class materials replacing the twin's (e.g. from material calibration).
    class_gain_db : dict of class -> float, optional
        Gain [dB] applied to every path per bounce on an object of the class.
    """

    def __init__(
        self,
        twin,
        l2: Codebook,
        l1: Codebook,
        config: MeshSimConfig | None = None,
        class_materials: dict | None = None,
        class_gain_db: dict | None = None,
    ):
        if l2.weights is None or l1.weights is None:
            raise ValueError("the mesh mode needs codebooks with weights (not only patterns)")
        self.twin = twin
        self.l2, self.l1 = l2, l1
        self.config = config or MeshSimConfig()
        self.objects = twin.radio_objects()
        self.rts = _rt.build_rt_scene(
            self.objects, num_antennas=l2.weights.shape[1], class_materials=class_materials
        )
        gains = class_gain_db or {}
        self.object_gain = np.array(
            [10 ** (gains.get(o.class_name, 0.0) / 20) for o in self.objects] + [1.0]
        )

    def check_ue(self, ue_position_m: ArrayLike) -> None:
        """Raise :class:`UEInsideMeshError` if the UE antenna is inside a closed mesh."""
        p = np.asarray(ue_position_m, dtype=np.float64)
        for o in self.objects:
            lo, hi = o.bounds_m
            if np.all(p >= lo) and np.all(p <= hi) and point_in_mesh(p, o.vertices_m, o.faces):
                raise UEInsideMeshError(
                    f"the UE antenna at {np.round(p, 2).tolist()} m lies inside the mesh of "
                    f"{o.name!r}; check the UE's GPS fix and antenna height, or rebuild the twin "
                    "without closed solids (--solid off)"
                )

    def simulate(self, ue_position_m: ArrayLike | None = None) -> SimulationResult:
        """Trace UE -> BS for one UE position (ENU [m], default the twin's)."""
        ue = self.twin.ue_position_m if ue_position_m is None else np.asarray(ue_position_m, float)
        self.check_ue(ue)
        paths = _rt.trace(
            self.rts, ue, self.twin.bs.position_m, self.twin.bs.heading_deg, self.config.trace
        )
        names = [o.name for o in self.objects]
        first = (
            [next((names[int(k)] for k in row if k >= 0), "") for row in paths.objects]
            if paths.num_paths
            else []
        )
        # per-path amplitude gain: product over bounces of the gains of the objects hit
        path_gain = (
            np.prod(self.object_gain[np.where(paths.objects >= 0, paths.objects, -1)], axis=1)
            if paths.num_paths
            else np.ones(0)
        )
        if self.config.subcarriers > 1 and paths.num_paths:
            h = wideband_channel(
                paths.coefficients * path_gain[None, :],
                paths.delay_s,
                self.config.bandwidth_hz,
                self.config.subcarriers,
            )  # (subcarriers, num_antennas)
        else:
            h = (paths.coefficients @ path_gain)[None]
        power = paths.power * path_gain**2
        return SimulationResult(
            profile=profile_from_paths(paths.azimuth_deg, power),
            l2_powers=self.l2.beam_powers(h).mean(axis=0),
            l1_powers=self.l1.beam_powers(h).mean(axis=0),
            path_azimuth_deg=paths.azimuth_deg,
            path_power=power,
            path_delay_s=paths.delay_s,
            path_kind=tuple(_rt.path_kind(f) for f in paths.interactions),
            path_object=tuple(first),
            mode="mesh",
            path_vertices_m=paths.path_vertices(),
        )
