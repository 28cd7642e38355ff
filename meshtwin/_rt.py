"""Thin adapter around Sionna RT / Mitsuba: scenes from :class:`SceneObject` lists, path tracing
to the BS array, and ray casting for renders. Nothing outside this module touches Sionna objects;
everything that crosses its boundary is NumPy.

Link direction: the UE transmits from one isotropic, vertically polarised element; the BS receives
with its 16-element half-wavelength ULA (3GPP TR 38.901 element pattern, vertical polarisation),
boresight along the BS heading and elements along the BS frame's y axis (Sionna's synthetic
array, whose phase convention equals :func:`meshtwin.beams.steering_vector`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin._paths import (
    DIFFRACTION,
    DIFFUSE,
    INTERACTION_NONE,
    REFRACTION,
    SPECULAR,
    canonical_path_order,
    unique_specular,
)
from meshtwin._sionna import import_sionna_rt
from meshtwin.constants import (
    CARRIER_FREQUENCY_HZ,
    ELEMENT_SPACING_WAVELENGTHS,
    NUM_ANTENNAS,
)
from meshtwin.geometry import SceneObject
from meshtwin.materials import MATERIALS

__all__ = [
    "RTScene",
    "TraceConfig",
    "TracedPaths",
    "build_rt_scene",
    "builtin_scene_path",
    "edit_rt_scene",
    "first_objects",
    "move_objects",
    "path_kind",
    "path_kinds",
    "ray_cast",
    "read_xml_shapes",
    "trace",
]

#: Names of the radio devices (object names must differ from them).
TX_NAME, RX_NAME = "__meshtwin_ue_tx", "__meshtwin_bs_rx"


@dataclasses.dataclass(frozen=True)
class TraceConfig:
    """Which propagation mechanisms the path solver follows.

    Attributes
    ----------
    max_depth : int
        Maximum number of interactions per path.
    samples_per_src : int
        Rays shot from the transmitter (more finds more diffuse paths).
    los, specular, diffuse, refraction, diffraction, edge_diffraction : bool
        Mechanisms (Sionna ``PathSolver`` switches).
    seed : int
        Seed of the ray sampling.
    deterministic : bool
        Use Sionna's deterministic candidate generator (``PathSolver(deterministic=True)``):
        with the canonical path order of :func:`trace`, the same inputs give bit-identical
        paths, whatever the thread count or what the process traced before. Without it the
        solver may return a slightly different path set from run to run.
    """

    max_depth: int = 3
    samples_per_src: int = 300_000
    los: bool = True
    specular: bool = True
    diffuse: bool = True
    refraction: bool = False
    diffraction: bool = True
    edge_diffraction: bool = False
    seed: int = 1
    deterministic: bool = True

    def __post_init__(self) -> None:
        if not 0 <= int(self.max_depth) <= 10:
            raise ValueError(f"max_depth must lie in [0, 10], got {self.max_depth}")
        if int(self.samples_per_src) < 1000:
            raise ValueError(f"samples_per_src must be >= 1000, got {self.samples_per_src}")


@dataclasses.dataclass(frozen=True)
class TracedPaths:
    """Paths from the UE to the BS array and the narrowband per-element channel.

    Attributes
    ----------
    channel : ndarray, shape (num_antennas,), complex128
        Per-element channel h at the carrier (common phase normalised to the first path), as
        amplitude gains (|h_n|^2 is a power gain, dimensionless).
    azimuth_deg : ndarray, shape (num_paths,)
        Arrival azimuth at the BS, from its boresight, counter-clockwise [deg].
    elevation_deg : ndarray, shape (num_paths,)
        Arrival elevation at the BS [deg].
    power : ndarray, shape (num_paths,)
        Path power gain |a_p|^2 at one element (linear, includes the element pattern).
    delay_s : ndarray, shape (num_paths,)
        Propagation delay [s].
    interactions : ndarray, shape (num_paths, max_depth), int
        Interaction bit flags per bounce (:data:`SPECULAR`, :data:`DIFFUSE`, ...), 0 after the end.
    objects : ndarray, shape (num_paths, max_depth), int
        Index into the scene's object list of the object hit at each bounce, -1 for none.
    coefficients : ndarray, shape (num_antennas, num_paths), complex, optional
        Per-element, per-path coefficients (``channel`` is their sum over paths).
    vertices_m : ndarray, shape (num_paths, max_depth, 3), optional
        Interaction points of each path in world ENU [m], in order from the UE (transmitter) to
        the BS; rows where :attr:`interactions` is 0 are padding (no interaction).
    """

    channel: NDArray
    azimuth_deg: NDArray
    elevation_deg: NDArray
    power: NDArray
    delay_s: NDArray
    interactions: NDArray
    objects: NDArray
    coefficients: NDArray | None = None
    vertices_m: NDArray | None = None

    def path_vertices(self) -> tuple[NDArray, ...]:
        """Each path's interaction points, UE to BS: a tuple of (k_i, 3) arrays [m] (k_i = 0 for
        the line of sight); empty arrays for every path when the vertices are unknown."""
        if self.vertices_m is None:
            return tuple(np.zeros((0, 3)) for _ in range(self.num_paths))
        used = self.interactions != INTERACTION_NONE
        return tuple(
            np.asarray(v[u], dtype=np.float64) for v, u in zip(self.vertices_m, used, strict=True)
        )

    @property
    def is_los(self) -> NDArray:
        """True for the line-of-sight path, shape (num_paths,)."""
        return np.all(self.interactions == INTERACTION_NONE, axis=1)

    @property
    def num_paths(self) -> int:
        """Number of paths."""
        return int(self.delay_s.size)


def path_kinds(interactions: NDArray) -> tuple[str, ...]:
    """:func:`path_kind` of every row of :attr:`TracedPaths.interactions` (num_paths, max_depth),
    each distinct row spelled once (a trace has thousands of paths of a few kinds)."""
    flags = np.asarray(interactions)
    if flags.shape[0] == 0 or flags.shape[1] == 0:
        return ("LoS",) * flags.shape[0]
    rows, inverse = np.unique(flags, axis=0, return_inverse=True)
    kinds = [path_kind(r) for r in rows]
    return tuple(kinds[i] for i in inverse.reshape(-1))


def first_objects(objects: NDArray, names: list[str]) -> tuple[str, ...]:
    """Name of the first object each path hits ("" for none): ``objects`` (num_paths, max_depth)
    indices into ``names`` (:attr:`TracedPaths.objects`, -1 for none)."""
    idx = np.asarray(objects)
    if idx.size == 0:
        return ("",) * idx.shape[0]
    hit = idx >= 0
    first = idx[np.arange(len(idx)), hit.argmax(axis=1)]
    table = [*names, ""]
    return tuple(table[int(k)] for k in np.where(hit.any(axis=1), first, -1))


def path_kind(flags) -> str:
    """A path's interactions as letters: R specular, S diffuse, T refraction, D diffraction;
    ``"LoS"`` for none. ``flags``: the path's row of :attr:`TracedPaths.interactions`."""
    letters = {SPECULAR: "R", DIFFUSE: "S", REFRACTION: "T", DIFFRACTION: "D"}
    s = "".join(letters.get(int(f), "?") for f in flags if f != INTERACTION_NONE)
    return s or "LoS"


class RTScene:
    """A Sionna RT scene built from mesh objects, with the UE transmitter and the BS receiver.

    Use :func:`build_rt_scene`; the attributes are for this module's functions.
    """

    def __init__(self, scene, names: list[str], id_to_index: dict[int, int]):
        self.scene = scene
        self.names = names
        self.id_to_index = id_to_index
        # name -> (vertices as built, float64 (n, 3) [m], their bounding-box centre (3,) [m]):
        # where :func:`move_objects` places objects from, so a position never depends on earlier
        # moves (see there)
        self.home: dict[str, tuple[NDArray, NDArray]] = {}
        # object id -> index lookup table, built once (used by every trace and ray cast)
        self._lut = np.full(max(id_to_index, default=0) + 2, -1, dtype=np.int64)
        for k, v in id_to_index.items():
            self._lut[k] = v

    def object_index(self, ids: NDArray) -> NDArray:
        """Map Sionna object ids (any shape) to indices into the object list (-1 for unknown)."""
        lut = self._lut
        ids = np.asarray(ids, dtype=np.int64)
        inside = (ids >= 0) & (ids < lut.size)
        return np.where(inside, lut[np.clip(ids, 0, lut.size - 1)], -1)


def _mi_mesh(mi, obj: SceneObject):
    props = mi.Properties()
    props["face_normals"] = True
    mesh = mi.Mesh(
        obj.name,
        vertex_count=len(obj.vertices_m),
        face_count=len(obj.faces),
        props=props,
        has_vertex_normals=False,
        has_vertex_texcoords=False,
    )
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(obj.vertices_m.astype(np.float32).ravel())
    params["faces"] = mi.UInt(obj.faces.astype(np.uint32).ravel())
    params.update()
    return mesh


def build_rt_scene(
    objects: Sequence[SceneObject],
    frequency_hz: float = CARRIER_FREQUENCY_HZ,
    num_antennas: int = NUM_ANTENNAS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    materials=None,
    class_materials=None,
) -> RTScene:
    """Build a Sionna RT scene (one Sionna object per mesh object, materials from the table).

    Parameters
    ----------
    objects : sequence of SceneObject
        Names must be unique.
    frequency_hz : float
        Carrier [Hz].
    num_antennas, spacing_wavelengths : int, float
        The BS's ULA.
    materials : mapping of name -> RadioMaterialSpec, optional
        Material table the objects' ``material`` names refer to (default
        :data:`meshtwin.materials.MATERIALS`).
    class_materials : mapping of class -> RadioMaterialSpec, optional
        Per-class materials that replace the objects' own (e.g. fitted by calibration).
    """
    names = [o.name for o in objects]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"object names must be unique; repeated: {dup}")
    rt = import_sionna_rt()
    import mitsuba as mi

    scene = rt.Scene()
    scene.frequency = float(frequency_hz)
    table = MATERIALS if materials is None else materials
    per_class = dict(class_materials or {})
    created = {}

    def key(o):
        return f"class-{o.class_name}" if o.class_name in per_class else o.material

    for o in objects:
        k = key(o)
        if k not in created:
            spec = per_class[o.class_name] if o.class_name in per_class else table[o.material]
            created[k] = rt.RadioMaterial(
                f"mat-{k}",
                thickness=spec.thickness_m,
                relative_permittivity=spec.relative_permittivity,
                conductivity=spec.conductivity_s_per_m,
                scattering_coefficient=spec.scattering_coefficient,
                xpd_coefficient=spec.xpd_coefficient,
            )
    if objects:
        scene.edit(
            add=[
                rt.SceneObject(mi_mesh=_mi_mesh(mi, o), name=o.name, radio_material=created[key(o)])
                for o in objects
            ]
        )
    id_to_index = {int(scene.get(n).object_id): i for i, n in enumerate(names)}
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(
        num_rows=1,
        num_cols=int(num_antennas),
        horizontal_spacing=float(spacing_wavelengths),
        vertical_spacing=float(spacing_wavelengths),
        pattern="tr38901",
        polarization="V",
    )
    scene.add(rt.Transmitter(TX_NAME, position=[0.0, 0.0, 1.0]))
    scene.add(rt.Receiver(RX_NAME, position=[0.0, 0.0, 2.0]))
    return RTScene(scene, names, id_to_index)


def _point(mi, xyz: ArrayLike):
    x, y, z = (float(c) for c in np.asarray(xyz, dtype=np.float64))
    return mi.Point3f(x, y, z)


def trace(
    rts: RTScene,
    ue_position_m: ArrayLike,
    bs_position_m: ArrayLike,
    bs_heading_deg: float,
    config: TraceConfig = TraceConfig(),
) -> TracedPaths:
    """Trace UE -> BS and return the paths and the per-element channel.

    Parameters
    ----------
    rts : RTScene
    ue_position_m : array_like, shape (3,)
        UE antenna position in the world frame [m].
    bs_position_m : array_like, shape (3,)
        BS array centre [m].
    bs_heading_deg : float
        Compass bearing of the BS boresight [deg].
    config : TraceConfig
    """
    rt = import_sionna_rt()
    import mitsuba as mi

    yaw = np.radians(90.0 - float(bs_heading_deg))
    tx = rts.scene.get(TX_NAME)
    rx = rts.scene.get(RX_NAME)
    tx.position = _point(mi, ue_position_m)
    rx.position = _point(mi, bs_position_m)
    rx.orientation = mi.Point3f(float(yaw), 0.0, 0.0)
    solver = rt.PathSolver(deterministic=bool(config.deterministic))
    paths = solver(
        rts.scene,
        max_depth=int(config.max_depth),
        max_num_paths_per_src=10**6,
        samples_per_src=int(config.samples_per_src),
        synthetic_array=True,
        los=config.los,
        specular_reflection=config.specular,
        diffuse_reflection=config.diffuse,
        refraction=config.refraction,
        diffraction=config.diffraction,
        edge_diffraction=config.edge_diffraction,
        seed=int(config.seed),
    )
    valid = paths.valid.numpy().reshape(-1).astype(bool)
    a_cir, _ = paths.cir(normalize_delays=True, out_type="numpy")
    coeff = np.asarray(a_cir)[0, :, 0, 0, :, 0].astype(np.complex128)  # (num_antennas, paths)
    coeff = coeff[:, valid]
    tau = paths.tau.numpy().reshape(-1)[valid].astype(np.float64)
    phi = np.degrees(paths.phi_r.numpy().reshape(-1)[valid].astype(np.float64))
    theta = np.degrees(paths.theta_r.numpy().reshape(-1)[valid].astype(np.float64))
    depth = int(config.max_depth)
    inter = paths.interactions.numpy().reshape(max(depth, 1), -1)[:, valid].T.astype(np.int64)
    objs = paths.objects.numpy().reshape(max(depth, 1), -1)[:, valid].T.astype(np.int64)
    verts = _vertices(paths, depth, valid)
    order = canonical_path_order(tau, phi, theta, inter, objs, coeff[0])
    coeff, tau, phi, theta, inter, objs, verts = (
        coeff[:, order],
        tau[order],
        phi[order],
        theta[order],
        inter[order],
        objs[order],
        verts[order],
    )
    keep = unique_specular(tau, phi, theta, inter, np.abs(coeff[0]) ** 2)
    coeff, tau, phi, theta, inter, objs, verts = (
        coeff[:, keep],
        tau[keep],
        phi[keep],
        theta[keep],
        inter[keep],
        objs[keep],
        verts[keep].astype(np.float64),
    )
    obj_index = rts.object_index(objs)
    obj_index[inter == INTERACTION_NONE] = -1
    if depth == 0:
        inter = inter[:, :0]
        obj_index = obj_index[:, :0]
        verts = verts[:, :0]
    azimuth = (phi - np.degrees(yaw) + 180.0) % 360.0 - 180.0
    return TracedPaths(
        channel=coeff.sum(axis=1),
        azimuth_deg=azimuth,
        elevation_deg=90.0 - theta,
        power=np.abs(coeff[0]) ** 2,
        delay_s=tau,
        interactions=inter,
        objects=obj_index,
        coefficients=coeff,
        vertices_m=verts,
    )


def _vertices(paths, depth: int, valid: NDArray) -> NDArray:
    """Sionna's ``paths.vertices`` as (num_valid_paths, max(depth, 1), 3) [m]; zeros when the
    solver gives none (depth 0)."""
    v = np.asarray(paths.vertices.numpy(), dtype=np.float64)
    n = int(valid.size)
    if v.size != max(depth, 1) * n * 3:
        return np.zeros((int(valid.sum()), max(depth, 1), 3))
    return v.reshape(max(depth, 1), n, 3)[:, valid].transpose(1, 0, 2)


def ray_cast(rts: RTScene, origins_m: ArrayLike, directions: ArrayLike):
    """Cast rays against the scene's meshes.

    Parameters
    ----------
    rts : RTScene
    origins_m : array_like, shape (n, 3) or (3,)
        Ray origins [m].
    directions : array_like, shape (n, 3)
        Unit directions.

    Returns
    -------
    distance_m : ndarray, shape (n,)
        Distance to the first hit [m], ``inf`` for a miss.
    object_index : ndarray of int, shape (n,)
        Index into the object list, -1 for a miss.
    normal : ndarray, shape (n, 3)
        Geometric surface normal at the hit (zeros for a miss).
    """
    import_sionna_rt()
    import drjit as dr
    import mitsuba as mi

    d = np.asarray(directions, dtype=np.float32).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(origins_m, dtype=np.float32), d.shape)
    ray = mi.Ray3f(
        mi.Point3f(*[mi.Float(np.ascontiguousarray(o[:, k])) for k in range(3)]),
        mi.Vector3f(*[mi.Float(np.ascontiguousarray(d[:, k])) for k in range(3)]),
    )
    si = rts.scene.mi_scene.ray_intersect(ray)
    hit = si.is_valid().numpy().astype(bool)
    dist = np.where(hit, si.t.numpy().astype(np.float64), np.inf)
    ids = dr.reinterpret_array(mi.UInt32, si.shape).numpy().astype(np.int64)
    index = np.where(hit, rts.object_index(ids), -1)
    n = np.stack([si.n.x.numpy(), si.n.y.numpy(), si.n.z.numpy()], axis=1).astype(np.float64)
    n[~hit] = 0.0
    return dist, index, n


def builtin_scene_path(name: str) -> Path:
    """Path of an XML scene shipped with sionna-rt (e.g. ``simple_street_canyon``)."""
    rt = import_sionna_rt()
    known = sorted(
        n for n, v in vars(rt.scene).items() if isinstance(v, str) and v.endswith(".xml")
    )
    if name not in known:
        raise ValueError(
            f"unknown built-in Sionna scene {name!r}; expected one of {', '.join(known)}"
        )
    return Path(getattr(rt.scene, name))


def read_xml_shapes(path: str | Path) -> list[tuple[str, NDArray, NDArray, tuple[str, ...]]]:
    """Read the meshes of a Sionna RT XML scene.

    Returns
    -------
    list of (name, vertices (n, 3) [m], faces (m, 3) int, material keys)
        The material keys are the ITU type (if any) and the material's name, most specific first.
    """
    rt = import_sionna_rt()
    import drjit as dr
    import mitsuba as mi

    try:
        scene = rt.load_scene(str(path), merge_shapes=False)
    except Exception as err:  # Mitsuba's parser errors are long; keep the first line
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"cannot load XML scene {str(path)!r}: {first}") from None
    out = []
    for name, obj in scene.objects.items():
        v = dr.unravel(mi.Point3f, obj.mi_mesh.vertex_positions_buffer()).numpy().T
        f = dr.unravel(mi.Point3u, obj.mi_mesh.faces_buffer()).numpy().T
        mat = obj.radio_material
        keys = tuple(k for k in (getattr(mat, "itu_type", None), mat.name) if k)
        out.append((name, v.astype(np.float64), f.astype(np.int64), keys))
    return out


def move_objects(rts: RTScene, bbox_centres_m: dict[str, NDArray]) -> None:
    """Translate objects so that their bounding-box centres are at the given ENU points [m].

    Each object is placed from the vertices it was built with (``new = built + (centre -
    built_centre)``, in float64, then rounded once to float32), never from its current ones:
    Sionna's ``SceneObject.position`` setter translates the current float32 vertices by a delta,
    so their rounding errors accumulate over moves and a sample's geometry (hence its paths and
    image) would depend on which samples the same process simulated before it.

    Parameters
    ----------
    rts : RTScene
    bbox_centres_m : dict of name -> ndarray, shape (3,)
    """
    import_sionna_rt()
    import drjit as dr
    import mitsuba as mi

    scene = rts.scene
    params = scene.mi_scene_params
    for name, centre in bbox_centres_m.items():
        key = scene.get(name).mi_mesh.id() + ".vertex_positions"
        if name not in rts.home:
            built = dr.unravel(mi.Point3f, params[key]).numpy().T.astype(np.float64)
            rts.home[name] = (built, (built.min(axis=0) + built.max(axis=0)) / 2)
        built, built_centre = rts.home[name]
        moved = built + (np.asarray(centre, dtype=np.float64) - built_centre)
        params[key] = mi.Float(moved.astype(np.float32).reshape(-1))
    if bbox_centres_m:
        params.update()
        scene.scene_geometry_updated()


def edit_rt_scene(
    rts: RTScene, add: Sequence[SceneObject] = (), remove: Sequence[str] = (), materials=None
) -> RTScene:
    """Add and remove objects of a scene in one edit (no rebuild of the other objects).

    Parameters
    ----------
    rts : RTScene
        From :func:`build_rt_scene` (or an earlier edit); its Sionna scene is edited in place.
    add : sequence of SceneObject
        Objects to add; their names must not be in the scene after ``remove``.
    remove : sequence of str
        Names of objects to remove.
    materials : mapping of name -> RadioMaterialSpec, optional
        Material table of the added objects (default :data:`meshtwin.materials.MATERIALS`); the
        scene's radio material of the same name is reused when it exists.

    Returns
    -------
    RTScene
        The edited scene with its object list (kept objects in their order, then the added ones).
    """
    rt = import_sionna_rt()
    import mitsuba as mi

    gone = set(remove)
    unknown = sorted(gone - set(rts.names))
    if unknown:
        raise ValueError(f"cannot remove objects that are not in the scene: {unknown[:5]}")
    names = [n for n in rts.names if n not in gone] + [o.name for o in add]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"object names must be unique; repeated: {dup[:5]}")
    table = MATERIALS if materials is None else materials
    existing = rts.scene.radio_materials
    created = {}
    for o in add:
        k = o.material
        if k in created:
            continue
        mat = existing.get(f"mat-{k}") or existing.get(k)
        if mat is None:
            spec = table[k]
            mat = rt.RadioMaterial(
                f"mat-{k}",
                thickness=spec.thickness_m,
                relative_permittivity=spec.relative_permittivity,
                conductivity=spec.conductivity_s_per_m,
                scattering_coefficient=spec.scattering_coefficient,
                xpd_coefficient=spec.xpd_coefficient,
            )
        created[k] = mat
    new = [
        rt.SceneObject(mi_mesh=_mi_mesh(mi, o), name=o.name, radio_material=created[o.material])
        for o in add
    ]
    if new or gone:
        rts.scene.edit(add=new or None, remove=sorted(gone) or None)
    id_to_index = {int(rts.scene.get(n).object_id): i for i, n in enumerate(names)}
    return RTScene(rts.scene, names, id_to_index)
