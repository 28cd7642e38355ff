"""Sionna RT on the mesh twin: the twin's meshes, materials and ground as a radio scene.

The UE transmits from its GPS position (antenna height from the site file); the BS receives with
its 16-element array at its pose (:mod:`meshtwin._rt`). Beam powers are |w_k^H h|^2 of the
coherent per-element channel, or the sum of the paths' own beam powers (the expectation over
unknown path phases, :attr:`MeshSimConfig.combining`); the profile is the path powers at their
exact arrival azimuths convolved with the receiver response s(alpha)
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
from meshtwin.constants import ELEMENT_SPACING_WAVELENGTHS, NUM_ANTENNAS, WAVELENGTH_M
from meshtwin.geometry import point_in_mesh
from meshtwin.propagation.base import SimulationResult, profile_from_paths
from meshtwin.propagation.wideband import wideband_channel

__all__ = [
    "COMBINING_MODES",
    "MESH_FALLBACKS",
    "MESH_TRACE_DEFAULTS",
    "MeshSimConfig",
    "MeshSimulator",
    "UEInsideMeshError",
    "beam_powers_of_paths",
    "simulate_or_why",
]

#: How the mesh mode adds paths up in a beam (:attr:`MeshSimConfig.combining`).
COMBINING_MODES = ("coherent", "incoherent")


#: The BS array's far-field (Fraunhofer) distance 2 D^2 / lambda [m], D its aperture: nearer,
#: the arrivals are not plane waves and the traced powers mean nothing (0.56 m for 16 elements
#: at half a wavelength, 60 GHz).
MIN_UE_BS_DISTANCE_M: float = float(
    2.0 * ((NUM_ANTENNAS - 1) * ELEMENT_SPACING_WAVELENGTHS * WAVELENGTH_M) ** 2 / WAVELENGTH_M
)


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
    combining : {"coherent", "incoherent"}
        How the paths add up in a beam. ``"coherent"`` (default): |w^H h|^2 of the summed
        per-element channel, the physics of one exactly known geometry. ``"incoherent"``: the sum
        over paths of each path's own beam power, sum_p |w^H c_p|^2, which is the expected
        coherent beam power when the paths' relative phases are unknown (independent and uniform):
        the right estimate for a reconstructed twin, whose geometry is off by decimetres, a
        hundred wavelengths at 60 GHz, so that its predicted relative phases carry no information
        (:data:`COMBINING_MODES`). ``subcarriers`` plays no role then.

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
    combining: str = "coherent"

    def __post_init__(self) -> None:
        if self.combining not in COMBINING_MODES:
            raise ValueError(
                f"MeshSimConfig.combining: expected one of {', '.join(COMBINING_MODES)}, got "
                f"{self.combining!r}"
            )
        if isinstance(self.subcarriers, bool) or int(self.subcarriers) < 1:
            raise ValueError(f"MeshSimConfig.subcarriers: expected >= 1, got {self.subcarriers!r}")
        if self.subcarriers > 1 and not (np.isfinite(self.bandwidth_hz) and self.bandwidth_hz > 0):
            raise ValueError(
                "MeshSimConfig.bandwidth_hz: expected a positive bandwidth [Hz] with "
                f"subcarriers > 1, got {self.bandwidth_hz!r}"
            )

    @classmethod
    def of(
        cls,
        subcarriers: int = 1,
        bandwidth_hz: float = 0.0,
        combining: str = "coherent",
        **trace_fields,
    ) -> MeshSimConfig:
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
        return cls(
            trace=trace,
            subcarriers=int(subcarriers),
            bandwidth_hz=float(bandwidth_hz),
            combining=combining,
        )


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
        """Refuse a UE antenna the mesh mode cannot trace from, as the point mode does.

        Raises
        ------
        ValueError
            The position is not 3 finite coordinates, lies on or below the ground (z <= 0;
            the world frame's origin is on the ground below the BS), or nearer to the BS
            array than its far-field (Fraunhofer) distance :data:`MIN_UE_BS_DISTANCE_M`, where
            plane-wave arrivals do not hold.
        UEInsideMeshError
            The UE antenna is inside a closed mesh.
        """
        p = np.asarray(ue_position_m, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(
                f"UE position: expected 3 finite ENU coordinates [m], got {p.tolist()}"
            )
        if p[2] <= 0.0:
            raise ValueError(
                f"the UE antenna at {np.round(p, 2).tolist()} m is on or below the ground (z <= 0)"
            )
        gap = float(np.linalg.norm(p - np.asarray(self.twin.bs.position_m, dtype=np.float64)))
        if gap < MIN_UE_BS_DISTANCE_M:
            raise ValueError(
                f"the UE antenna is {gap:.3f} m from the BS array, nearer than its far-field "
                f"distance {MIN_UE_BS_DISTANCE_M:.2f} m: the mesh mode traces plane waves"
            )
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
        first = _rt.first_objects(paths.objects, [o.name for o in self.objects])
        # per-path amplitude gain: product over bounces of the gains of the objects hit
        path_gain = (
            np.prod(self.object_gain[np.where(paths.objects >= 0, paths.objects, -1)], axis=1)
            if paths.num_paths
            else np.ones(0)
        )
        coefficients = paths.coefficients * path_gain[None, :]
        power = paths.power * path_gain**2
        cfg = self.config
        return SimulationResult(
            profile=profile_from_paths(paths.azimuth_deg, power),
            l2_powers=beam_powers_of_paths(self.l2, coefficients, paths.delay_s, cfg),
            l1_powers=beam_powers_of_paths(self.l1, coefficients, paths.delay_s, cfg),
            path_azimuth_deg=paths.azimuth_deg,
            path_power=power,
            path_delay_s=paths.delay_s,
            path_kind=_rt.path_kinds(paths.interactions),
            path_object=first,
            mode="mesh",
            path_vertices_m=paths.path_vertices(),
            path_coefficients=coefficients,
        )


#: Why the mesh mode cannot serve a twin (:func:`simulate_or_why`): the UE antenna inside a
#: closed mesh, or no path found.
MESH_FALLBACKS = ("ue_inside_mesh", "no_paths")


def simulate_or_why(simulator: MeshSimulator) -> tuple[SimulationResult | None, str | None]:
    """``simulator.simulate()`` where the mesh mode can serve the twin, else ``(None, why)``
    with ``why`` one of :data:`MESH_FALLBACKS`: the rule every caller that falls back to the
    point mode (or skips the twin) applies."""
    try:
        res = simulator.simulate()
    except UEInsideMeshError:
        return None, "ue_inside_mesh"
    if res.num_paths == 0:
        return None, "no_paths"
    return res, None


def beam_powers_of_paths(
    codebook: Codebook, coefficients: ArrayLike, delay_s: ArrayLike, config: MeshSimConfig
) -> np.ndarray:
    """Beam powers of a set of paths, combined as ``config.combining`` says.

    Parameters
    ----------
    codebook : Codebook
        With weights.
    coefficients : array_like, shape (num_antennas, num_paths), complex
        Per-element, per-path coefficients at the carrier.
    delay_s : array_like, shape (num_paths,)
        Path delays [s].
    config : MeshSimConfig
        ``combining``; ``subcarriers`` and ``bandwidth_hz`` of the coherent mode.

    Returns
    -------
    ndarray, shape (num_beams,)
        Linear power (the coherent mode's mean over the subcarriers; the incoherent mode's sum
        over paths of |w^H c_p|^2). Zeros without paths.

    Examples
    --------
    Two equal paths from one direction in opposite phase cancel coherently; incoherently their
    powers add:

    >>> from meshtwin.beams import l2_codebook, steering_vector
    >>> l2 = l2_codebook()
    >>> a = steering_vector(l2.steering_deg[5])[:, None]
    >>> c = np.hstack([a, -a])
    >>> coh = MeshSimConfig()
    >>> inc = MeshSimConfig(combining="incoherent")
    >>> float(beam_powers_of_paths(l2, c, np.zeros(2), coh)[5])
    0.0
    >>> float(beam_powers_of_paths(l2, c, np.zeros(2), inc)[5])
    32.0
    """
    c = np.asarray(coefficients)
    if c.ndim != 2 or c.shape[0] != codebook.weights.shape[1]:
        raise ValueError(
            f"coefficients: expected shape ({codebook.weights.shape[1]}, num_paths), got {c.shape}"
        )
    if c.shape[1] == 0:
        return np.zeros(codebook.weights.shape[0])
    if config.combining == "incoherent":
        return codebook.beam_powers(c.T).sum(axis=0)
    if config.subcarriers > 1:
        h = wideband_channel(c, delay_s, config.bandwidth_hz, config.subcarriers)
    else:
        h = c.sum(axis=1)[None]
    return codebook.beam_powers(h).mean(axis=0)
