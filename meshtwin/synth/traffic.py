"""Dynamic objects: the UE's car, other vehicles and pedestrians, as a pure function of the sample.

The scenario's samples are split into *passes*: in each pass the UE drives one lane across the
camera's view (over the UE's azimuth range, one way or back) at constant speed,
sampled at ``sample_rate_hz``, while other vehicles drive the other lanes and pedestrians walk
the sidewalks. Every random choice of a pass comes from a generator seeded with
(scenario seed, pass number), so the state of sample ``i`` depends on (scenario, i) only.

Moving objects come from a fixed *pool* of meshes per scenario (the UE car, up to N vehicles of
each kind, M pedestrians), so that a ray-tracing scene can be built once and objects only moved;
unused pool objects are parked below the ground, where no ray reaches them. Each vehicle of the
pool has its own shape (:func:`meshtwin.synth.vehicles.vehicle_shape`: drawn from the scenario
seed and its name with ``traffic.vehicle_sizes: "drawn"``).

Positions are planned in the street frame (:mod:`meshtwin.synth.world`: x across the street,
y along it), which ``world.street_angle_deg`` turns against the site frame; the UE's azimuth
span is in the BS frame and is turned into the street frame for each pass.

The planner keeps no distances between vehicles: a vehicle sharing a lane starts half a street
from the other, escorts drive another lane than the UE's, and vehicles of one lane at different
speeds may pass through each other; no vehicle length enters the plan (each pool object's mesh,
and the object lists' boxes, are its own).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin import geometry as geo3
from meshtwin.geometry import SceneObject
from meshtwin.synth.scenario import STREET_ANGLE_PERPENDICULAR_DEG, Scenario, ScenarioError
from meshtwin.synth.vehicles import VehicleShape, vehicle_shape
from meshtwin.synth.world import DYNAMIC_NAME_RE, StaticWorld, site_to_world

__all__ = [
    "ANTENNA_MOUNT_STREAM",
    "PARK_POSITION_M",
    "PassPlan",
    "Placement",
    "dynamic_pool",
    "pass_plans",
    "placements",
    "ue_antennas",
]

#: Where unused pool objects wait: below the ground under the BS [m] (ENU).
PARK_POSITION_M = np.array([0.0, 0.0, -200.0])

#: Random stream of the UE antenna's mounting point per pass: seeds (scenario seed, this, pass).
ANTENNA_MOUNT_STREAM: int = 8

#: A pedestrian's box (across, along, height) [m] (stated reasoning: shoulder width, stride,
#: the adult mean height of about 1.75 m).
PERSON_SIZE_M: tuple[float, float, float] = (0.35, 0.5, 1.75)


def _person_mesh() -> tuple[NDArray, NDArray]:
    return geo3.box(list(PERSON_SIZE_M), [0, 0, 0])


@dataclasses.dataclass(frozen=True)
class PoolObject:
    """A movable object of the pool, stored at the origin of the street frame (unrotated).

    Attributes
    ----------
    name, class_name, material : str
    vertices_site_m : ndarray, shape (num_vertices, 3)
        Mesh in the street frame, standing on the origin [m] (long axis along y).
    faces : ndarray, shape (num_faces, 3), int
    shape : VehicleShape or None
        A vehicle's true dimensions and roof (None for a pedestrian).
    """

    name: str
    class_name: str
    vertices_site_m: NDArray
    faces: NDArray
    material: str
    shape: VehicleShape | None = None


def _vehicle(name: str, kind: str, scenario: Scenario) -> PoolObject:
    shape = vehicle_shape(kind, scenario.traffic.vehicle_sizes, scenario.seed, name)
    return PoolObject(name, kind, *shape.mesh(), "metal", shape)


def dynamic_pool(scenario: Scenario) -> tuple[PoolObject, ...]:
    """The movable objects of a scenario: ``ue``, ``<kind>_<k>`` vehicles, ``person_<k>``.

    These names are the dynamic objects' own (:data:`meshtwin.synth.world.DYNAMIC_NAME_RE`): a
    static world object never has one.
    """
    pool = [_vehicle("ue", "car", scenario)]
    hi = scenario.traffic.vehicles_per_pass[1]
    for kind, weight in sorted(scenario.traffic.kind_weights.items()):
        if weight > 0:
            pool += [_vehicle(f"{kind}_{k}", kind, scenario) for k in range(hi)]
    for k in range(scenario.traffic.pedestrians_per_pass[1]):
        pool.append(PoolObject(f"person_{k}", "person", *_person_mesh(), "body"))
    assert all(DYNAMIC_NAME_RE.fullmatch(p.name) for p in pool), "pool outside its namespace"
    return tuple(pool)


@dataclasses.dataclass(frozen=True)
class Mover:
    """One object moving along the street (street-frame y) at constant speed during a pass.

    ``x_m`` is its distance across the street, ``y0_m`` its start along it [m], ``speed_mps``
    its signed speed along street-frame y [m/s].
    """

    name: str
    x_m: float
    y0_m: float
    speed_mps: float


@dataclasses.dataclass(frozen=True)
class PassPlan:
    """One pass of the UE across the view.

    Attributes
    ----------
    seq_index : int
        Pass number (1-based, as DeepSense's ``seq_index``).
    start : int
        First sample index (0-based) of the pass.
    count : int
        Number of samples of the pass.
    ue_lane : int
    movers : tuple of Mover
        The UE first, then other vehicles and pedestrians.
    ue_antenna_offset_m : tuple of 2 floats
        The UE antenna's mounting point during the pass relative to its roof's centre:
        (along the car's long axis, towards street-frame +y; across it, towards +x) [m]
        (``ue.antenna_offset_m``).
    """

    seq_index: int
    start: int
    count: int
    ue_lane: int
    movers: tuple[Mover, ...]
    ue_antenna_offset_m: tuple[float, float] = (0.0, 0.0)


def _plan_one(scenario: Scenario, world: StaticWorld, pool, seq: int, start: int) -> PassPlan:
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 2, seq]))
    ue = scenario.ue
    lane = int(rng.choice(ue.lanes))
    x_lane = float(world.lanes_m[lane])
    direction = int(world.lane_directions[lane])
    speed = float(rng.uniform(*ue.speed_mps))
    # BS-frame azimuths -> street frame: a point (x, y) of the street frame lies at azimuth
    # atan2(y, x) + turn in the BS frame
    turn = world.street_angle_deg - STREET_ANGLE_PERPENDICULAR_DEG
    az_lo, az_hi = (a - turn for a in ue.azimuth_span_deg)
    y_lo, y_hi = (x_lane * np.tan(np.radians(a)) for a in (az_lo, az_hi))
    step = speed / ue.sample_rate_hz
    count = int(np.floor((y_hi - y_lo) / step)) + 1 if y_hi > y_lo else 0
    if count < 1:
        raise ScenarioError(
            f"{scenario.source or scenario.name}: world.lanes_m[{lane}] = {x_lane} m gives the UE "
            "no azimuth span to drive across (ue.azimuth_range_deg / ue.max_azimuth_deg)"
        )
    half = world.street_length_m / 2
    if max(abs(y_lo), abs(y_hi)) > half:
        raise ScenarioError(
            f"{scenario.source or scenario.name}: world.street_length_m: the UE's pass on lane "
            f"{lane} runs from {y_lo:.1f} to {y_hi:.1f} m along the street, beyond its "
            f"{world.street_length_m:g} m (ue.azimuth_range_deg, world.street_angle_deg); "
            "expected a longer street or a narrower azimuth span"
        )
    count = min(count, scenario.num_samples - start)
    movers = [Mover("ue", x_lane, y_lo if direction > 0 else y_hi, direction * speed)]

    t_lo, t_hi = scenario.traffic.vehicles_per_pass
    n_vehicles = int(rng.integers(t_lo, t_hi + 1))
    kinds = sorted(k for k, w in scenario.traffic.kind_weights.items() if w > 0)
    weights = np.array([scenario.traffic.kind_weights[k] for k in kinds])
    used = {k: 0 for k in kinds}
    other_lanes = [j for j in range(world.lanes_m.size) if j != lane] or [lane]
    rng.shuffle(other_lanes)
    for v in range(n_vehicles):
        kind = str(rng.choice(kinds, p=weights / weights.sum()))
        if used[kind] >= t_hi:
            continue
        j = other_lanes[v % len(other_lanes)]
        sharing = v // len(other_lanes)
        same_way = [k for k in other_lanes if world.lane_directions[k] == direction]
        if same_way and sharing == 0 and rng.random() < scenario.traffic.escort_share:
            # alongside the UE: a lane of its direction, nearly its speed, close to it
            j = int(rng.choice(same_way))
            vspeed = max(0.5, speed + float(rng.uniform(-1.0, 1.0)))
            y0 = movers[0].y0_m + float(rng.uniform(-10.0, 10.0))
        else:
            vspeed = float(rng.uniform(*scenario.traffic.speed_mps))
            y0 = float(rng.uniform(-0.6 * half, 0.6 * half)) + sharing * half
        vdir = int(world.lane_directions[j])
        movers.append(Mover(f"{kind}_{used[kind]}", float(world.lanes_m[j]), y0, vdir * vspeed))
        used[kind] += 1
    p_lo, p_hi = scenario.traffic.pedestrians_per_pass
    for k in range(int(rng.integers(p_lo, p_hi + 1))):
        x = float(rng.choice(world.sidewalks_m)) + float(rng.uniform(-1.0, 1.0))
        y0 = float(rng.uniform(-0.5 * half, 0.5 * half))
        movers.append(Mover(f"person_{k}", x, y0, float(rng.choice([-1, 1]) * rng.uniform(1, 1.8))))
    names = {p.name for p in pool}
    assert all(m.name in names for m in movers), "pool and plan disagree"
    return PassPlan(seq, start, count, lane, tuple(movers), _antenna_offset(scenario, seq))


def _antenna_offset(scenario: Scenario, seq: int) -> tuple[float, float]:
    """The UE antenna's mounting point of pass ``seq``: (along, across) [m] from the roof's
    centre, uniform within +-``ue.antenna_offset_m`` (its own stream; zero without a spread)."""
    spread = np.asarray(scenario.ue.antenna_offset_m, dtype=np.float64)
    if not np.any(spread > 0):
        return (0.0, 0.0)
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, ANTENNA_MOUNT_STREAM, seq]))
    along, across = rng.uniform(-spread, spread)
    return (float(along), float(across))


def pass_plans(scenario: Scenario, world: StaticWorld, pool) -> tuple[PassPlan, ...]:
    """All passes of a scenario, covering samples 0 .. num_samples - 1 in order."""
    plans, start, seq = [], 0, 1
    while start < scenario.num_samples:
        if seq > scenario.num_samples:  # every pass covers >= 1 sample: never reached
            raise ScenarioError(
                f"{scenario.source or scenario.name}: num_samples: the traffic planner made "
                f"{seq - 1} passes without covering {scenario.num_samples} samples"
            )
        plan = _plan_one(scenario, world, pool, seq, start)
        plans.append(plan)
        start += plan.count
        seq += 1
    return tuple(plans)


@dataclasses.dataclass(frozen=True)
class Placement:
    """Where one pool object is in one sample."""

    name: str
    base_centre_m: NDArray  # (3,) ENU [m]; PARK_POSITION_M when unused
    active: bool


def plan_for_sample(plans: tuple[PassPlan, ...], index: int) -> tuple[PassPlan, int]:
    """The pass of sample ``index`` and the sample's position within it."""
    for plan in plans:
        if plan.start <= index < plan.start + plan.count:
            return plan, index - plan.start
    raise ValueError(
        f"sample index {index} is outside the scenario (0..{plans[-1].start + plans[-1].count - 1})"
    )


def placements(
    scenario: Scenario, world: StaticWorld, pool, plans, index: int
) -> tuple[tuple[Placement, ...], float]:
    """Positions of every pool object in sample ``index`` and the sample's time in its pass [s]."""
    plan, k = plan_for_sample(plans, index)
    t = k / scenario.ue.sample_rate_hz
    half = world.street_length_m / 2
    where = {}
    for m in plan.movers:
        y = m.y0_m + m.speed_mps * t
        if m.name != "ue":  # other road users wrap around the street
            y = (y + half) % (2 * half) - half
        where[m.name] = site_to_world(np.array([m.x_m, y, 0.0]), world.street_heading_deg)
    out = tuple(
        Placement(p.name, where.get(p.name, PARK_POSITION_M), p.name in where) for p in pool
    )
    return out, t


def ue_antennas(
    scenario: Scenario, world: StaticWorld, pool, plan: PassPlan, placement: tuple[Placement, ...]
) -> tuple[NDArray, NDArray]:
    """The UE's true radio antenna and its GPS antenna in one sample, ENU [m].

    The radio antenna stands at the pass's mounting point (:attr:`PassPlan.ue_antenna_offset_m`
    from the roof's centre), ``ue.antenna_above_roof_m`` above the UE car's roof, or
    ``ue.antenna_height_m`` above the ground without it (the first releases). The GPS antenna is
    at the roof's centre, at the same height; the GPS fix is its position plus the noise.

    Parameters
    ----------
    scenario : Scenario
    world : StaticWorld
    pool : tuple of PoolObject
    plan : PassPlan
        The sample's pass.
    placement : tuple of Placement
        The sample's placements (:func:`placements`).

    Returns
    -------
    antenna_m, gps_antenna_m : ndarray, shape (3,)
    """
    ue = next(p for p in pool if p.name == "ue")
    base = next(pl.base_centre_m for pl in placement if pl.name == "ue")
    roof_x, roof_y, roof_z = ue.shape.roof_centre_m
    ue_spec = scenario.ue
    if ue_spec.antenna_above_roof_m is None:
        height = ue_spec.antenna_height_m
    else:
        height = roof_z + ue_spec.antenna_above_roof_m
    along, across = plan.ue_antenna_offset_m
    heading = world.street_heading_deg
    up = np.array([0.0, 0.0, height])
    gps = base + site_to_world(np.array([roof_x, roof_y, 0.0]), heading) + up
    antenna = base + site_to_world(np.array([roof_x + across, roof_y + along, 0.0]), heading) + up
    return antenna, gps


def placed_objects(pool, placement: tuple[Placement, ...], heading_deg: float, first_instance: int):
    """The active pool objects as world-frame :class:`SceneObject` s (for the object list and
    renders). Instance ids are ``first_instance + position in the pool``; ``heading_deg`` is the
    street frame's (:attr:`StaticWorld.street_heading_deg`)."""
    out = []
    for k, (p, pl) in enumerate(zip(pool, placement, strict=True)):
        if not pl.active:
            continue
        v = site_to_world(p.vertices_site_m, heading_deg) + pl.base_centre_m
        out.append(
            SceneObject(
                p.name,
                v,
                p.faces,
                p.class_name,
                p.material,
                first_instance + k,
                is_ue=p.name == "ue",
            )
        )
    return out
