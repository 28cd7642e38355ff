"""The digital twin of one camera image, and its exports.

A :class:`DigitalTwin` holds every detected object (class, points, the paper's point reflector,
a mesh and a radio material), the ground, the camera, the BS pose and the UE position. It exports
to a folder that users can open elsewhere:

=========================  =====================================================================
``twin.json``              everything but the heavy arrays (format ``meshtwin-twin/1``)
``points.npz``             each object's back-projected points, ``obj_<id>`` (n, 3) float32 [m]
``meshes/<name>.ply``      one binary PLY per object mesh, and ``ground.ply``; an amodally
                           completed object also keeps its visible-surface mesh in
                           ``meshes/<name>.visible.ply``
``twin.glb``               one node per object, coloured by class (any glTF viewer)
``sionna/scene.xml``       a Sionna RT scene (+ ``sionna/meshes/*.ply``) that
                           ``sionna.rt.load_scene(path, merge_shapes=False)`` loads with the
                           object names and radio materials intact
=========================  =====================================================================

:meth:`DigitalTwin.load` reads a saved folder back. Coordinates are world ENU [m] (origin on the
ground below the BS); the UE's own object is exported but flagged (``is_ue``) and left out of
:meth:`DigitalTwin.radio_objects`, since the UE transmits from it. The UE body, a car-sized box
below the UE antenna that stands for the UE's vehicle (``ue_body``, see
:mod:`meshtwin.reconstruct.completion`), is part of the radio scene.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from meshtwin._io import atomic_write, make_temp_dir, read_json, read_npz, require_file, swap_in
from meshtwin.camera import BSPose, Camera, CameraIntrinsics, CameraPose
from meshtwin.classes import CLASS_COLOURS
from meshtwin.geometry import SceneObject
from meshtwin.materials import MATERIALS
from meshtwin.reconstruct.meshing import ReconstructedMesh

__all__ = ["TWIN_FORMAT", "DigitalTwin", "PointReflector", "TwinObject", "TwinWarning"]

#: Value of ``twin.json``'s ``format`` key.
TWIN_FORMAT = "meshtwin-twin/1"


class TwinWarning(UserWarning):
    """Something about the twin a user should know (no objects, UE not seen, skipped meshes)."""


@dataclasses.dataclass(frozen=True)
class PointReflector:
    """The paper's point reflector.

    Attributes
    ----------
    position_m : ndarray, shape (3,)
        Mean 3-D position of the object's pixels, ENU [m].
    azimuth_deg : float
        Azimuth from the BS boresight [deg], counter-clockwise.
    reflectance : float
        gamma of its class (linear).
    """

    position_m: NDArray
    azimuth_deg: float
    reflectance: float

    def __post_init__(self) -> None:
        pos = np.asarray(self.position_m, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise ValueError(
                f"point reflector position_m: expected 3 finite ENU coordinates [m], got "
                f"{np.asarray(self.position_m).tolist()}"
            )
        if not np.isfinite(float(self.azimuth_deg)):
            raise ValueError(
                f"point reflector azimuth_deg: expected a finite angle, got {self.azimuth_deg!r}"
            )
        gamma = float(self.reflectance)
        if not (np.isfinite(gamma) and gamma >= 0.0):
            raise ValueError(
                f"point reflector reflectance: expected a finite value >= 0 (linear), got "
                f"{self.reflectance!r}"
            )
        object.__setattr__(self, "position_m", pos)


@dataclasses.dataclass(frozen=True)
class TwinObject:
    """One object of the twin.

    Attributes
    ----------
    object_id : int
        Instance id from perception.
    name : str
        ``<class>_<id>``; the mesh file and Sionna object name.
    class_name : str
    score : float
        Perception confidence.
    material : str
        Key of :data:`meshtwin.materials.MATERIALS`.
    points_m : ndarray, shape (n, 3), float32
        Back-projected pixels, ENU [m].
    reflector : PointReflector or None
        None for classes that are not point reflectors, and for the UE.
    mesh : ReconstructedMesh or None
        None when the object was too small to mesh. The amodal mesh when the object was
        completed.
    is_ue : bool
        The object perception matched to the UE's GPS fix (left out of the radio scene).
    ue_body : bool
        The UE body: a car box below the UE antenna added from priors (no points; kept in the
        radio scene).
    visible_mesh : ReconstructedMesh or None
        The visible-surface mesh of an amodally completed object; None otherwise.
    """

    object_id: int
    name: str
    class_name: str
    score: float
    material: str
    points_m: NDArray
    reflector: PointReflector | None
    mesh: Any
    is_ue: bool = False
    ue_body: bool = False
    visible_mesh: Any = None


def _mesh_entry(mesh, file: str) -> dict | None:
    """A mesh's entry in ``twin.json`` (None without a mesh)."""
    if mesh is None:
        return None
    return {"file": file, "method": mesh.method, "num_faces": len(mesh.faces)}


@dataclasses.dataclass(frozen=True)
class DigitalTwin:
    """The twin of one image. See the module docstring for the exports.

    Attributes
    ----------
    objects : tuple of TwinObject
    ground : ReconstructedMesh
        The ground plane z = 0.
    camera : Camera
    bs : BSPose
    reference_latlon_deg : ndarray, shape (2,)
        GPS of the world origin [deg].
    ue_position_m : ndarray, shape (3,)
        UE antenna from its GPS fix and the antenna height, ENU [m].
    ue_seen : bool
        True when an object was matched to the GPS fix inside the camera's view.
    ue_object_id : int or None
    info : dict
        Provenance, timings, skipped meshes, warnings.
    """

    objects: tuple[TwinObject, ...]
    ground: Any
    camera: Camera
    bs: BSPose
    reference_latlon_deg: NDArray
    ue_position_m: NDArray
    ue_seen: bool
    ue_object_id: int | None
    info: dict

    # --- views --------------------------------------------------------------------------------

    def reflectors(self) -> tuple[NDArray, NDArray]:
        """Point reflectors in the BS frame: positions (n, 3) [m] and reflectances (n,)."""
        refl = [o.reflector for o in self.objects if o.reflector is not None]
        if not refl:
            return np.zeros((0, 3)), np.zeros(0)
        pos = np.stack([r.position_m for r in refl])
        return self.bs.world_to_bs(pos), np.array([r.reflectance for r in refl])

    def ue_position_bs(self) -> NDArray:
        """UE antenna in the BS frame, shape (3,) [m]."""
        return self.bs.world_to_bs(self.ue_position_m[None])[0]

    def radio_objects(self, include_ue: bool = False) -> list[SceneObject]:
        """The meshes a ray tracer sees: every meshed object (not the UE's; the UE body is one of
        them) and the ground."""
        out = [
            SceneObject("ground", self.ground.vertices_m, self.ground.faces, "ground", "asphalt", 1)
        ]
        for o in self.objects:
            if o.mesh is None or (o.is_ue and not include_ue):
                continue
            out.append(
                SceneObject(
                    o.name,
                    o.mesh.vertices_m,
                    o.mesh.faces,
                    o.class_name,
                    o.material,
                    o.object_id + 1,
                    is_ue=o.is_ue or o.ue_body,
                )
            )
        return out

    def summary(self) -> dict:
        """Objects per class, triangles, and the timings recorded while building."""
        per_class: dict[str, int] = {}
        for o in self.objects:
            per_class[o.class_name] = per_class.get(o.class_name, 0) + 1
        return {
            "objects": len(self.objects),
            "objects_per_class": dict(sorted(per_class.items())),
            "reflectors": int(sum(o.reflector is not None for o in self.objects)),
            "meshes": int(sum(o.mesh is not None for o in self.objects)),
            "triangles": int(sum(len(o.mesh.faces) for o in self.objects if o.mesh is not None)),
            "skipped_meshes": len(self.info.get("skipped_meshes", [])),
            "ue_seen": self.ue_seen,
            "timings_s": self.info.get("timings_s", {}),
        }

    # --- export -------------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """The content of ``twin.json``."""
        k, p = self.camera.intrinsics, self.camera.pose
        objects = []
        for o in self.objects:
            objects.append(
                {
                    "object_id": o.object_id,
                    "name": o.name,
                    "class": o.class_name,
                    "score": o.score,
                    "material": o.material,
                    "is_ue": o.is_ue,
                    "ue_body": o.ue_body,
                    "num_points": len(o.points_m),
                    "reflector": None
                    if o.reflector is None
                    else {
                        "position_m": o.reflector.position_m.tolist(),
                        "azimuth_deg": o.reflector.azimuth_deg,
                        "reflectance": o.reflector.reflectance,
                    },
                    "mesh": _mesh_entry(o.mesh, f"meshes/{o.name}.ply"),
                    "visible_mesh": _mesh_entry(o.visible_mesh, f"meshes/{o.name}.visible.ply"),
                }
            )
        return {
            "format": TWIN_FORMAT,
            "camera": {
                "width_px": k.width_px,
                "height_px": k.height_px,
                "fx_px": k.fx_px,
                "fy_px": k.fy_px,
                "cx_px": k.cx_px,
                "cy_px": k.cy_px,
                "position_m": p.position_m.tolist(),
                "heading_deg": p.heading_deg,
                "tilt_deg": p.tilt_deg,
                "roll_deg": p.roll_deg,
            },
            "bs": {"position_m": self.bs.position_m.tolist(), "heading_deg": self.bs.heading_deg},
            "reference_latlon_deg": self.reference_latlon_deg.tolist(),
            "ue": {
                "position_m": self.ue_position_m.tolist(),
                "seen": self.ue_seen,
                "object_id": self.ue_object_id,
            },
            "ground": {"file": "meshes/ground.ply", "method": self.ground.method},
            "materials": {
                name: {
                    "relative_permittivity": m.relative_permittivity,
                    "conductivity_s_per_m": m.conductivity_s_per_m,
                    "scattering_coefficient": m.scattering_coefficient,
                    "source": m.source,
                }
                for name, m in MATERIALS.items()
                if name in {o.material for o in self.objects} | {"asphalt"}
            },
            "objects": objects,
            "info": self.info,
        }

    def save(self, folder: str | os.PathLike[str]) -> Path:
        """Write every export into ``folder`` (never half-written; only the twin's own files are
        replaced, any other file in an existing ``folder`` is kept)."""
        final = Path(folder)
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = make_temp_dir(f".{final.name}.", final.parent)
        try:
            self._write(tmp)
            swap_in(tmp, final)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return final

    def _write(self, root: Path) -> None:
        (root / "meshes").mkdir()
        (root / "sionna" / "meshes").mkdir(parents=True)
        with atomic_write(root / "twin.json") as f:
            json.dump(self.to_dict(), f, indent=1, default=_json_default)
        with atomic_write(root / "points.npz", "wb") as f:
            np.savez_compressed(f, **{f"obj_{o.object_id}": o.points_m for o in self.objects})
        scene = trimesh.Scene()
        meshes = [("ground", "ground", self.ground)] + [
            (o.name, o.class_name, o.mesh) for o in self.objects if o.mesh is not None
        ]
        for name, cls, mesh in meshes:
            tm = trimesh.Trimesh(mesh.vertices_m, mesh.faces, process=False)
            tm.export(root / "meshes" / f"{name}.ply", encoding="binary")
            colour = (np.array([*CLASS_COLOURS[cls], 1.0]) * 255).astype(np.uint8)
            tm.visual.face_colors = np.tile(colour, (len(mesh.faces), 1))
            scene.add_geometry(tm, node_name=name, geom_name=name)
        for o in self.objects:
            if o.visible_mesh is not None:
                trimesh.Trimesh(
                    o.visible_mesh.vertices_m, o.visible_mesh.faces, process=False
                ).export(root / "meshes" / f"{o.name}.visible.ply", encoding="binary")
        scene.export(root / "twin.glb")
        self._write_sionna(root / "sionna")

    def _write_sionna(self, folder: Path) -> None:
        objects = self.radio_objects()
        used = sorted({o.material for o in objects})
        xml = ['<scene version="2.1.0">']
        for name in used:
            m = MATERIALS[name]
            xml += [
                f'  <bsdf type="radio-material" id="{_sionna_material_id(name)}">',
                f'    <float name="relative_permittivity" value="{m.relative_permittivity!r}"/>',
                f'    <float name="conductivity" value="{m.conductivity_s_per_m!r}"/>',
                f'    <float name="scattering_coefficient" value="{m.scattering_coefficient!r}"/>',
                f'    <float name="xpd_coefficient" value="{m.xpd_coefficient!r}"/>',
                f'    <float name="thickness" value="{m.thickness_m!r}"/>',
                "  </bsdf>",
            ]
        for o in objects:
            trimesh.Trimesh(o.vertices_m, o.faces, process=False).export(
                folder / "meshes" / f"{o.name}.ply", encoding="binary"
            )
            xml += [
                f'  <shape type="ply" id="{o.name}">',
                f'    <string name="filename" value="meshes/{o.name}.ply"/>',
                '    <boolean name="face_normals" value="true"/>',
                f'    <ref id="{_sionna_material_id(o.material)}" name="bsdf"/>',
                "  </shape>",
            ]
        xml.append("</scene>")
        with atomic_write(folder / "scene.xml") as f:
            f.write("\n".join(xml) + "\n")

    @classmethod
    def load(cls, folder: str | os.PathLike[str]) -> DigitalTwin:
        """Read a twin written by :meth:`save`.

        Raises
        ------
        FileNotFoundError
            ``folder`` holds no ``twin.json``, or a file it names is missing.
        ValueError
            A file is unreadable (not UTF-8, not JSON, a damaged ``points.npz`` or PLY) or
            ``twin.json`` does not follow the twin format; the message names the file.
        """
        root = Path(folder)
        path = root / "twin.json"
        if root.exists() and not root.is_dir():
            raise ValueError(f"{root}: is a file, expected a twin folder (with twin.json)")
        if not path.exists():
            raise FileNotFoundError(f"{root}: not a saved twin (no twin.json)")
        d = _twin_dict(path)
        try:
            return cls._from_dict(d, root, read_npz(root / "points.npz", "twin points file"))
        except (KeyError, TypeError, IndexError, AttributeError) as err:
            raise ValueError(
                f"{path}: not a valid {TWIN_FORMAT} file ({type(err).__name__}: {err})"
            ) from None

    @classmethod
    def _from_dict(cls, d: dict, root: Path, points: dict) -> DigitalTwin:
        """The twin of a ``twin.json`` dict whose files lie in ``root``."""

        def mesh(entry):
            return _load_mesh(root / entry["file"], entry["method"])

        objects = []
        for o in d["objects"]:
            r = o["reflector"]
            if r is not None:
                try:
                    PointReflector(
                        np.array(r["position_m"], dtype=np.float64),
                        float(r["azimuth_deg"]),
                        float(r["reflectance"]),
                    )
                except ValueError as err:
                    raise ValueError(
                        f"{root / 'twin.json'}: object {o.get('name')!r}: {err}"
                    ) from None
            objects.append(
                TwinObject(
                    object_id=o["object_id"],
                    name=o["name"],
                    class_name=o["class"],
                    score=o["score"],
                    material=o["material"],
                    points_m=_object_points(points, o["object_id"], root),
                    reflector=None
                    if r is None
                    else PointReflector(
                        np.array(r["position_m"]), r["azimuth_deg"], r["reflectance"]
                    ),
                    mesh=None if o["mesh"] is None else mesh(o["mesh"]),
                    is_ue=o["is_ue"],
                    ue_body=o.get("ue_body", False),
                    visible_mesh=None if o.get("visible_mesh") is None else mesh(o["visible_mesh"]),
                )
            )
        c = d["camera"]
        camera = Camera(
            CameraIntrinsics(
                c["width_px"], c["height_px"], c["fx_px"], c["fy_px"], c["cx_px"], c["cy_px"]
            ),
            CameraPose(np.array(c["position_m"]), c["heading_deg"], c["tilt_deg"], c["roll_deg"]),
        )
        ue = np.array(d["ue"]["position_m"], dtype=np.float64)
        # all NaN: no UE (a site twin's static part); anything else must be a position
        if ue.shape != (3,) or not (np.all(np.isfinite(ue)) or np.all(np.isnan(ue))):
            raise ValueError(
                f"{root / 'twin.json'}: ue.position_m: expected 3 finite ENU coordinates [m] "
                f"(or all NaN for no UE), got {ue.tolist()}"
            )
        return cls(
            objects=tuple(objects),
            ground=mesh(d["ground"]),
            camera=camera,
            bs=BSPose(np.array(d["bs"]["position_m"]), d["bs"]["heading_deg"]),
            reference_latlon_deg=np.array(d["reference_latlon_deg"]),
            ue_position_m=np.array(d["ue"]["position_m"]),
            ue_seen=d["ue"]["seen"],
            ue_object_id=d["ue"]["object_id"],
            info=d["info"],
        )


#: Keys every ``twin.json`` has.
_TWIN_KEYS = ("format", "camera", "bs", "reference_latlon_deg", "ue", "ground", "objects", "info")


def _twin_dict(path: Path) -> dict:
    """The content of a ``twin.json``, checked to be a twin's object with every key."""
    d = read_json(path, "twin file")
    if not isinstance(d, dict):
        raise ValueError(f"{path}: expected a JSON object (a saved twin), got {type(d).__name__}")
    if d.get("format") != TWIN_FORMAT:
        raise ValueError(f"{path}: expected format {TWIN_FORMAT!r}, got {d.get('format')!r}")
    missing = [k for k in _TWIN_KEYS if k not in d]
    if missing:
        raise ValueError(f"{path}: missing key(s) {missing} of a saved twin")
    if not isinstance(d["objects"], list):
        got = type(d["objects"]).__name__
        raise ValueError(f"{path}: key 'objects': expected a list, got {got}")
    return d


def _load_mesh(path: Path, method: str) -> ReconstructedMesh:
    """A twin's PLY mesh; a damaged or non-PLY file raises a ValueError naming it."""
    require_file(path, "twin mesh file")
    try:
        tm = trimesh.load(path, process=False, force="mesh")
        vertices = np.asarray(tm.vertices, dtype=np.float64)
        faces = np.asarray(tm.faces, dtype=np.int64)
    except (ValueError, TypeError, KeyError, IndexError, AttributeError, EOFError) as err:
        raise ValueError(f"{path}: not a readable PLY mesh ({err})") from None
    if vertices.ndim != 2 or vertices.shape[1:] != (3,) or not np.all(np.isfinite(vertices)):
        raise ValueError(f"{path}: expected finite vertices of shape (n, 3)")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"{path}: a face refers to a vertex that does not exist")
    return ReconstructedMesh(vertices, faces, method)


def _object_points(points: dict, object_id: int, root: Path) -> np.ndarray:
    """The back-projected points of object ``object_id`` from the twin's ``points.npz``."""
    key = f"obj_{object_id}"
    if key not in points:
        raise ValueError(f"{root / 'points.npz'}: no points of object {object_id} ({key!r})")
    return points[key]


def _sionna_material_id(name: str) -> str:
    # Sionna strips a "mat-" prefix and refuses custom materials named like ITU ones
    # ("concrete", "glass", ...), so the id carries a prefix of its own.
    return f"meshtwin-{name}"


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
