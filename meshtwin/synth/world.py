"""Static worlds: procedural streets, or an existing Sionna/Mitsuba XML scene.

Both produce a :class:`StaticWorld`: mesh objects in the world ENU frame (origin on the ground
below the BS) plus the street geometry the traffic needs, expressed in the *site frame* (the BS
frame on the ground: x = boresight, y = left, z = up).
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin import geometry as geo3
from meshtwin.camera import rotation_bs_to_world
from meshtwin.classes import VEHICLE_CLASSES
from meshtwin.geometry import SceneObject
from meshtwin.materials import ITU_MATERIAL_MAP
from meshtwin.synth.scenario import ProceduralWorld, Scenario, ScenarioError, XMLWorld

__all__ = ["StaticWorld", "build_static_world", "procedural_world", "site_to_world", "xml_world"]


@dataclasses.dataclass(frozen=True)
class StaticWorld:
    """The static part of a synthetic site.

    Attributes
    ----------
    objects : tuple of SceneObject
        In the world ENU frame.
    lanes_m : ndarray, shape (num_lanes,)
        Lane centres: distance along the boresight (site x) [m], nearest first.
    lane_directions : ndarray, shape (num_lanes,), int
        +1 where traffic moves towards site +y (to the left of the image), -1 otherwise.
    street_length_m : float
        Length of the street along site y, centred on the boresight [m].
    sidewalks_m : ndarray, shape (num_sidewalks,)
        Sidewalk centre lines (site x) [m], where pedestrians walk.
    lamps_m : ndarray, shape (num_lamps, 3)
        Lamp positions in ENU [m] (light sources of night renders).
    heading_deg : float
        BS heading that relates the site frame to ENU.
    """

    objects: tuple[SceneObject, ...]
    lanes_m: NDArray
    lane_directions: NDArray
    street_length_m: float
    sidewalks_m: NDArray
    lamps_m: NDArray
    heading_deg: float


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


def procedural_world(spec: ProceduralWorld, heading_deg: float, rng: np.random.Generator):
    """Generate a street world: ground, sidewalks, buildings, trees, poles, signs, parked cars.

    Layout along the boresight (site x): the BS's sidewalk ends at ``near_curb_m``; then
    ``num_lanes`` lanes; a 2.5 m parking strip; the far sidewalk; then the buildings.
    """
    b = _Builder(heading_deg)
    half = spec.street_length_m / 2.0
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

    # trees on both sidewalks
    sides = [spec.near_curb_m - spec.sidewalk_width_m / 2, (walk_lo + walk_hi) / 2]
    for j in range(spec.num_trees):
        x = sides[j % 2] + float(rng.uniform(-0.8, 0.8))
        yt = float(rng.uniform(-half * 0.8, half * 0.8))
        if j % 2 == 0 and abs(yt) < 10.0:  # keep the BS's own sidewalk clear in front of it
            yt = float(np.copysign(10.0 + abs(yt), yt if yt != 0 else 1.0))
        height = _uniform(rng, spec.tree_height_m)
        trunk_h = 0.4 * height
        inst = b.add(
            f"tree_{j}_trunk", geo3.cylinder(0.18, trunk_h + 0.5, [x, yt, 0.0], 10), "tree", "wood"
        )
        r = 0.32 * height
        crown = geo3.icosphere(r, [x, yt, trunk_h + r * 0.9], 1, scale=(1.0, 1.0, 0.9))
        b.add(f"tree_{j}_crown", crown, "tree", "vegetation", instance=inst)

    # poles / lamp posts at the curbs, some with a sign
    lamps = []
    for j in range(spec.num_poles):
        near = j % 2 == 0
        x = spec.near_curb_m - 0.5 if near else walk_lo + 0.4
        yp = float(rng.uniform(-half * 0.8, half * 0.8))
        if near and abs(yp) < 6.0:  # nothing on the BS's own curb right in front of it
            yp = float(np.copysign(6.0 + abs(yp), yp if yp != 0 else 1.0))
        height = _uniform(rng, spec.pole_height_m)
        arm_dir = 1.0 if near else -1.0
        post = geo3.cylinder(0.12, height, [x, yp, 0.0], 10)
        arm = geo3.box([1.6, 0.12, 0.12], [x + arm_dir * 0.8, yp, height - 0.25])
        b.add(f"pole_{j}", geo3.merge([post, arm]), "pole", "metal")
        lamps.append([x + arm_dir * 1.5, yp, height - 0.3])
        if rng.random() < spec.sign_share:
            sign = geo3.box([0.06, 0.8, 0.8], [x + arm_dir * 0.15, yp, 2.2])
            b.add(f"sign_{j}", sign, "sign", "metal")

    # parked cars in the parking strip
    for j in range(spec.num_parked_cars):
        yc = float(rng.uniform(-half * 0.7, half * 0.7))
        mesh = geo3.merge(_car_parts([parking_x, yc, 0.0]))
        b.add(f"parked_car_{j}", mesh, "car", "metal")

    lane_dirs = np.where(np.arange(spec.num_lanes) < spec.num_lanes / 2, 1, -1)
    if spec.one_way:
        lane_dirs = np.ones(spec.num_lanes, dtype=int)
    return StaticWorld(
        objects=tuple(b.objects),
        lanes_m=lanes,
        lane_directions=lane_dirs,
        street_length_m=float(spec.street_length_m),
        sidewalks_m=np.array(sides),
        lamps_m=site_to_world(np.array(lamps).reshape(-1, 3), heading_deg),
        heading_deg=float(heading_deg),
    )


def _car_parts(base_centre):
    """A car of two boxes (body and cabin), 4.4 x 1.8 x 1.5 m, long axis along site y."""
    x, y, z = base_centre
    body = geo3.box([1.8, 4.4, 0.75], [x, y, z + 0.25])
    cabin = geo3.box([1.6, 2.4, 0.55], [x, y - 0.2, z + 0.95])
    return [body, cabin]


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
        return procedural_world(scenario.world, scenario.bs.heading_deg, rng)
    scenario_dir = Path(scenario.source).parent if scenario.source else Path.cwd()
    return xml_world(scenario.world, scenario.bs.heading_deg, scenario_dir)
