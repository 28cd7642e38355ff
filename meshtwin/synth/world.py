"""Static worlds: procedural streets, or an existing Sionna/Mitsuba XML scene.

Both produce a :class:`StaticWorld`: mesh objects in the world ENU frame (origin on the ground
below the BS) plus the street geometry the traffic needs, expressed in the *street frame*: x
across the street (away from the BS), y along it, z up, origin on the ground below the BS. The
street frame is the *site frame* (the BS frame on the ground: x = boresight, y = left, z = up)
turned about the vertical by ``street_angle_deg - 90`` (:func:`street_heading_deg`); at the
default 90 deg the two are the same.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin import geometry as geo3
from meshtwin.camera import rotation_bs_to_world
from meshtwin.classes import VEHICLE_CLASSES
from meshtwin.geometry import SceneObject
from meshtwin.materials import ITU_MATERIAL_MAP
from meshtwin.synth.scenario import (
    STREET_ANGLE_PERPENDICULAR_DEG,
    ProceduralWorld,
    Scenario,
    ScenarioError,
    XMLWorld,
)
from meshtwin.synth.vehicles import vehicle_shape

__all__ = [
    "StaticWorld",
    "build_static_world",
    "procedural_world",
    "site_to_world",
    "street_heading_deg",
    "xml_world",
]

#: Half-length of the BS's own sidewalk kept free of trees in front of it [m], about where the
#: boresight crosses that sidewalk.
TREE_CLEARANCE_M = 10.0
#: Half-length of the BS's own curb kept free of poles in front of it [m].
POLE_CLEARANCE_M = 6.0
#: Least gap between two parked cars of drawn sizes, bumper to bumper [m] (stated reasoning:
#: parallel parking needs about 0.5-1 m in front of and behind a car).
PARKED_GAP_M = 0.6
#: Draws per parked car before a parking strip counts as full.
PARKING_TRIES = 200


def street_heading_deg(heading_deg: float, street_angle_deg: float) -> float:
    """Compass bearing of the street frame's x axis (across the street, away from the BS) [deg].

    The street frame is the site frame turned counter-clockwise (seen from above) by
    ``street_angle_deg - 90``, which lowers the bearing by as much: its y axis, the street's
    direction to the left of the view, then makes ``street_angle_deg`` with the boresight.
    Points of the street frame go to ENU with :func:`site_to_world` at this heading.
    """
    return float(heading_deg) - (float(street_angle_deg) - STREET_ANGLE_PERPENDICULAR_DEG)


@dataclasses.dataclass(frozen=True)
class StaticWorld:
    """The static part of a synthetic site.

    Attributes
    ----------
    objects : tuple of SceneObject
        In the world ENU frame.
    lanes_m : ndarray, shape (num_lanes,)
        Lane centres: distance from the BS across the street (street-frame x) [m], nearest
        first.
    lane_directions : ndarray, shape (num_lanes,), int
        +1 where traffic moves towards street-frame +y (to the left of the image), -1 otherwise.
    street_length_m : float
        Length of the street along street-frame y, centred on the BS's foot point [m].
    sidewalks_m : ndarray, shape (num_sidewalks,)
        Sidewalk centre lines (street-frame x) [m], where pedestrians walk.
    lamps_m : ndarray, shape (num_lamps, 3)
        Lamp positions in ENU [m] (light sources of night renders).
    heading_deg : float
        BS heading that relates the site frame to ENU [deg].
    street_angle_deg : float
        Angle between the street axis and the boresight [deg] (90: street frame = site frame).
    vehicle_sizes_m : mapping of str to (3,) tuple
        True (length, width, height) [m] of the world's vehicles (the parked cars) by name.
    """

    objects: tuple[SceneObject, ...]
    lanes_m: NDArray
    lane_directions: NDArray
    street_length_m: float
    sidewalks_m: NDArray
    lamps_m: NDArray
    heading_deg: float
    street_angle_deg: float = STREET_ANGLE_PERPENDICULAR_DEG
    vehicle_sizes_m: Mapping[str, tuple[float, float, float]] = dataclasses.field(
        default_factory=dict
    )

    @property
    def street_heading_deg(self) -> float:
        """Bearing of the street frame's x axis [deg] (:func:`street_heading_deg`)."""
        return street_heading_deg(self.heading_deg, self.street_angle_deg)


def site_to_world(points_site: NDArray, heading_deg: float) -> NDArray:
    """Site-frame points (..., 3) [m] -> ENU (..., 3) [m] (a rotation about the vertical axis)."""
    return np.asarray(points_site, dtype=np.float64) @ rotation_bs_to_world(heading_deg).T


class _Builder:
    """Collects mesh objects in the site frame and converts them to ENU."""

    def __init__(self, heading_deg: float):
        self.heading_deg = heading_deg
        self.objects: list[SceneObject] = []
        self.next_instance = 1

    def new_instance(self) -> int:
        self.next_instance += 1
        return self.next_instance - 1

    def add(self, name, mesh, class_name, material, instance=None) -> int:
        v, f = mesh
        inst = self.new_instance() if instance is None else instance
        self.objects.append(
            SceneObject(name, site_to_world(v, self.heading_deg), f, class_name, material, inst)
        )
        return inst


def _uniform(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _add_trees(b: _Builder, spec: ProceduralWorld, rng, sides: list[float], turn: float) -> None:
    """Trees on both sidewalks (street-frame x ``sides`` [m]), none right in front of the BS."""
    half = spec.street_length_m / 2.0
    for j in range(spec.num_trees):
        x = sides[j % 2] + float(rng.uniform(-0.8, 0.8))
        yt = float(rng.uniform(-half * 0.8, half * 0.8))
        y_front = -x * np.tan(turn) if turn else 0.0
        if j % 2 == 0 and abs(yt - y_front) < TREE_CLEARANCE_M:  # the BS's sidewalk in front
            d = yt - y_front
            yt = float(y_front + np.copysign(TREE_CLEARANCE_M + abs(d), d if d != 0 else 1.0))
        height = _uniform(rng, spec.tree_height_m)
        trunk_h = 0.4 * height
        inst = b.add(
            f"tree_{j}_trunk", geo3.cylinder(0.18, trunk_h + 0.5, [x, yt, 0.0], 10), "tree", "wood"
        )
        r = 0.32 * height
        crown = geo3.icosphere(r, [x, yt, trunk_h + r * 0.9], 1, scale=(1.0, 1.0, 0.9))
        b.add(f"tree_{j}_crown", crown, "tree", "vegetation", instance=inst)


def _add_poles(b: _Builder, spec: ProceduralWorld, rng, walk_lo: float, turn: float) -> list:
    """Poles and lamp posts at the curbs, some with a sign; returns the lamps' positions
    (street frame [m])."""
    half = spec.street_length_m / 2.0
    lamps = []
    for j in range(spec.num_poles):
        near = j % 2 == 0
        x = spec.near_curb_m - 0.5 if near else walk_lo + 0.4
        yp = float(rng.uniform(-half * 0.8, half * 0.8))
        y_front = -x * np.tan(turn) if turn else 0.0
        if near and abs(yp - y_front) < POLE_CLEARANCE_M:  # the BS's own curb in front of it
            d = yp - y_front
            yp = float(y_front + np.copysign(POLE_CLEARANCE_M + abs(d), d if d != 0 else 1.0))
        height = _uniform(rng, spec.pole_height_m)
        arm_dir = 1.0 if near else -1.0
        post = geo3.cylinder(0.12, height, [x, yp, 0.0], 10)
        arm = geo3.box([1.6, 0.12, 0.12], [x + arm_dir * 0.8, yp, height - 0.25])
        b.add(f"pole_{j}", geo3.merge([post, arm]), "pole", "metal")
        lamps.append([x + arm_dir * 1.5, yp, height - 0.3])
        if rng.random() < spec.sign_share:
            sign = geo3.box([0.06, 0.8, 0.8], [x + arm_dir * 0.15, yp, 2.2])
            b.add(f"sign_{j}", sign, "sign", "metal")

    return lamps


def _add_parked_cars(
    b: _Builder, spec: ProceduralWorld, rng, parking_x: float, vehicle_sizes: str, seed: int
) -> dict:
    """Parked cars in the parking strip; returns {name: (length, width, height) [m]}."""
    half = spec.street_length_m / 2.0
    parked: list[tuple[float, float]] = []  # (centre y, length) of the cars placed
    sizes = {}
    for j in range(spec.num_parked_cars):
        name = f"parked_car_{j}"
        shape = vehicle_shape("car", vehicle_sizes, seed, name)
        yc = float(rng.uniform(-half * 0.7, half * 0.7))
        if vehicle_sizes != "fixed":  # the first releases' fixed cars may overlap: kept so
            tries = 1
            while any(
                abs(yc - y) < (shape.length_m + length) / 2 + PARKED_GAP_M for y, length in parked
            ):
                if tries >= PARKING_TRIES:
                    raise ScenarioError(
                        f"world.num_parked_cars: {spec.num_parked_cars} cars do not fit the "
                        f"parking strip ({0.7 * spec.street_length_m:g} m of "
                        "world.street_length_m); expected fewer"
                    )
                yc = float(rng.uniform(-half * 0.7, half * 0.7))
                tries += 1
            parked.append((yc, shape.length_m))
        b.add(name, shape.mesh([parking_x, yc, 0.0]), "car", "metal")
        sizes[name] = shape.size_m

    return sizes


def procedural_world(
    spec: ProceduralWorld,
    heading_deg: float,
    rng: np.random.Generator,
    vehicle_sizes: str = "fixed",
    seed: int = 0,
):
    """Generate a street world: ground, sidewalks, buildings, trees, poles, signs, parked cars.

    Layout across the street (street-frame x, from the BS): the BS's sidewalk ends at
    ``near_curb_m``; then ``num_lanes`` lanes; a 2.5 m parking strip; the far sidewalk; then the
    buildings. The layout is built in the street frame and turned into ENU at
    :func:`street_heading_deg`.

    Parameters
    ----------
    spec : ProceduralWorld
    heading_deg : float
        BS heading [deg].
    rng : numpy Generator
        The layout's draws.
    vehicle_sizes : str
        ``traffic.vehicle_sizes``: the parked cars' shapes (:func:`meshtwin.synth.vehicles.
        vehicle_shape`, each from its own stream); drawn cars are also kept
        :data:`PARKED_GAP_M` apart, bumper to bumper.
    seed : int
        The scenario seed (the drawn cars' streams).
    """
    b = _Builder(street_heading_deg(heading_deg, spec.street_angle_deg))
    half = spec.street_length_m / 2.0
    # where the boresight crosses a line of the street frame at distance x: y = -x tan(turn)
    turn = np.radians(spec.street_angle_deg - STREET_ANGLE_PERPENDICULAR_DEG)
    lanes = spec.near_curb_m + spec.lane_width_m * (np.arange(spec.num_lanes) + 0.5)
    far_curb = spec.near_curb_m + spec.lane_width_m * spec.num_lanes
    parking_x = far_curb + 1.25
    walk_lo, walk_hi = far_curb + 2.5, far_curb + 2.5 + spec.sidewalk_width_m
    far_edge = walk_hi + spec.building_setback_m[1] + spec.building_depth_m[1] + 30.0

    ground = geo3.quad(
        [
            [-40.0, -half - 20, 0],
            [far_edge, -half - 20, 0],
            [far_edge, half + 20, 0],
            [-40.0, half + 20, 0],
        ]
    )
    b.add("ground", ground, "ground", "asphalt")
    curb_h = 0.15
    near_walk = geo3.box(
        [spec.sidewalk_width_m, spec.street_length_m + 40, curb_h],
        [spec.near_curb_m - spec.sidewalk_width_m / 2, 0, 0],
    )
    b.add("sidewalk_near", near_walk, "ground", "concrete")
    far_walk = geo3.box(
        [spec.sidewalk_width_m, spec.street_length_m + 40, curb_h], [(walk_lo + walk_hi) / 2, 0, 0]
    )
    b.add("sidewalk_far", far_walk, "ground", "concrete")

    # buildings along the far side, left to right, with random widths and gaps
    y = -half
    k = 0
    while y < half and k < spec.num_buildings:
        width = _uniform(rng, spec.building_width_m)
        depth = _uniform(rng, spec.building_depth_m)
        height = _uniform(rng, spec.building_height_m)
        x0 = walk_hi + _uniform(rng, spec.building_setback_m)
        yc = y + width / 2
        inst = b.add(
            f"building_{k}",
            geo3.box([depth, width, height], [x0 + depth / 2, yc, 0]),
            "building",
            spec.facade_material,
        )
        if rng.random() < spec.glass_facade_share and height > 5:
            glass = geo3.box([0.2, width * 0.9, height - 3.5], [x0 - 0.1, yc, 3.0])
            b.add(f"building_{k}_glass", glass, "building", "glass", instance=inst)
        y += width + float(rng.uniform(1.0, 8.0))
        k += 1
    if spec.near_side_buildings:
        for j, yc in enumerate(np.linspace(-half * 0.6, half * 0.6, 3)):
            height = _uniform(rng, spec.building_height_m)
            x1 = spec.near_curb_m - spec.sidewalk_width_m - 3.0
            box = geo3.box([12.0, 20.0, height], [x1 - 6.0, float(yc), 0])
            b.add(f"building_near_{j}", box, "building", spec.facade_material)

    sides = [spec.near_curb_m - spec.sidewalk_width_m / 2, (walk_lo + walk_hi) / 2]
    _add_trees(b, spec, rng, sides, turn)
    lamps = _add_poles(b, spec, rng, walk_lo, turn)
    sizes = _add_parked_cars(b, spec, rng, parking_x, vehicle_sizes, seed)

    lane_dirs = np.where(np.arange(spec.num_lanes) < spec.num_lanes / 2, 1, -1)
    if spec.one_way:
        lane_dirs = np.ones(spec.num_lanes, dtype=int)
    return StaticWorld(
        objects=tuple(b.objects),
        lanes_m=lanes,
        lane_directions=lane_dirs,
        street_length_m=float(spec.street_length_m),
        sidewalks_m=np.array(sides),
        lamps_m=site_to_world(np.array(lamps).reshape(-1, 3), b.heading_deg),
        heading_deg=float(heading_deg),
        street_angle_deg=float(spec.street_angle_deg),
        vehicle_sizes_m=sizes,
    )


#: The names the dynamic objects own (:func:`meshtwin.synth.traffic.dynamic_pool`): ``ue``,
#: ``<vehicle kind>_<k>`` and ``person_<k>``. No static object may have one.
DYNAMIC_NAME_RE = re.compile(r"ue|(?:{}|person)_\d+".format("|".join(sorted(VEHICLE_CLASSES))))

#: Prefix of a static XML object renamed out of the dynamic objects' namespace.
STATIC_RENAME_PREFIX = "world_"


def static_names(names: list[str]) -> list[str]:
    """The names of an XML world's objects in the scene: unchanged, except a name the dynamic
    objects own (:data:`DYNAMIC_NAME_RE`, e.g. an XML object ``car_1``), which becomes
    ``world_<name>`` (with more ``world_`` prefixes while that is taken)."""
    taken = set(names)
    out = []
    for name in names:
        if DYNAMIC_NAME_RE.fullmatch(name):
            new = STATIC_RENAME_PREFIX + name
            while new in taken:
                new = STATIC_RENAME_PREFIX + new
            taken.add(new)
            name = new
        out.append(name)
    return out


def xml_world(spec: XMLWorld, heading_deg: float, scenario_dir: Path) -> StaticWorld:
    """Import an XML scene: meshes, class from the object name, material from the XML material.

    The XML frame is taken as east/north/up; it is translated so that the BS position
    ``spec.bs_position_m`` becomes the origin. Materials that Sionna cannot evaluate at 60 GHz
    (brick, marble) are replaced through :data:`meshtwin.materials.ITU_MATERIAL_MAP` and the
    scenario's ``material_map``. Classes are matched on the XML's own object names; an object
    named like a dynamic object (``car_1``, ``ue``, ...) is renamed ``world_<name>`` in the scene
    (:func:`static_names`), so the traffic's objects keep their own names.
    """
    from meshtwin import _rt

    path = resolve_xml_path(spec.path, scenario_dir)
    shapes = _rt.read_xml_shapes(path)
    scene_names = static_names([shape[0] for shape in shapes])
    material_map = {**ITU_MATERIAL_MAP, **spec.material_map}
    patterns = [(re.compile(p), c) for p, c in spec.class_map.items()]
    offset = np.array([spec.bs_position_m[0], spec.bs_position_m[1], 0.0])
    objects = []
    for k, (name, vertices, faces, material_keys) in enumerate(shapes):
        cls = next((c for p, c in patterns if p.search(name)), spec.default_class)
        mat = next((material_map[m] for m in material_keys if m in material_map), None)
        if mat is None:
            raise ScenarioError(
                f"{path}: object {name!r} has material {material_keys[0]!r}, which meshtwin "
                f"cannot use at 60 GHz; map it in world.material_map to one of "
                f"{', '.join(sorted(set(ITU_MATERIAL_MAP.values())))}"
            )
        objects.append(SceneObject(scene_names[k], vertices - offset, faces, cls, mat, k + 1))
    _check_bs_inside(objects, spec, path)
    lanes = np.asarray(spec.lanes_m, dtype=np.float64)
    return StaticWorld(
        objects=tuple(objects),
        lanes_m=lanes,
        lane_directions=np.where(np.arange(lanes.size) < lanes.size / 2, 1, -1),
        street_length_m=float(spec.street_length_m),
        sidewalks_m=np.array([max(lanes.min() - 4.0, 1.0), lanes.max() + 4.0]),
        lamps_m=np.zeros((0, 3)),
        heading_deg=float(heading_deg),
    )


#: The BS of an XML world must stand within this distance [m] of the world's footprint (its
#: objects' horizontal bounding box): farther, its camera and array see none of the world, which
#: was a misplaced ``world.bs_position_m``, not a scene.
BS_MAX_OUTSIDE_XML_M = 100.0


def _check_bs_inside(objects: list, spec: XMLWorld, path: Path) -> None:
    """Refuse an XML world whose BS (the origin after the shift) lies far outside it."""
    if not objects:
        raise ScenarioError(f"{path}: the XML scene has no objects")
    lo = np.min([o.vertices_m[:, :2].min(axis=0) for o in objects], axis=0)
    hi = np.max([o.vertices_m[:, :2].max(axis=0) for o in objects], axis=0)
    outside = float(np.linalg.norm(np.maximum(np.maximum(lo, -hi), 0.0)))
    if outside > BS_MAX_OUTSIDE_XML_M:
        (e0, n0), (e1, n1) = lo + spec.bs_position_m, hi + spec.bs_position_m
        raise ScenarioError(
            f"world.bs_position_m: the BS at {list(spec.bs_position_m)} lies {outside:.0f} m "
            f"outside the XML scene {path.name} (its objects span east {e0:.0f}..{e1:.0f} m, "
            f"north {n0:.0f}..{n1:.0f} m); expected a position within "
            f"{BS_MAX_OUTSIDE_XML_M:g} m of it"
        )


def resolve_xml_path(path: str, scenario_dir: Path) -> Path:
    """``builtin:<name>`` -> the XML shipped with sionna-rt; otherwise relative to the scenario."""
    if path.startswith("builtin:"):
        from meshtwin._rt import builtin_scene_path

        return builtin_scene_path(path[len("builtin:") :])
    p = Path(path)
    p = p if p.is_absolute() else scenario_dir / p
    if not p.is_file():
        raise ScenarioError(f"world.path: XML scene {str(p)!r} does not exist")
    return p


def build_static_world(scenario: Scenario) -> StaticWorld:
    """The static world of a scenario (deterministic in ``scenario.seed``)."""
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 1]))
    if isinstance(scenario.world, ProceduralWorld):
        return procedural_world(
            scenario.world,
            scenario.bs.heading_deg,
            rng,
            scenario.traffic.vehicle_sizes,
            scenario.seed,
        )
    scenario_dir = Path(scenario.source).parent if scenario.source else Path.cwd()
    return xml_world(scenario.world, scenario.bs.heading_deg, scenario_dir)
