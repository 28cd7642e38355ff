"""Dynamic objects: the UE's car, other vehicles and pedestrians, as a pure function of the sample.

The scenario's samples are split into *passes*: in each pass the UE drives one lane across the
camera's view (over the UE's azimuth range, one way or back) at constant speed,
sampled at ``sample_rate_hz``, while other vehicles drive the other lanes and pedestrians walk
the sidewalks. Every random choice of a pass comes from a generator seeded with
(scenario seed, pass number), so the state of sample ``i`` depends on (scenario, i) only.

Moving objects come from a fixed *pool* of meshes per scenario (the UE car, up to N vehicles of
each kind, M pedestrians), so that a ray-tracing scene can be built once and objects only moved;
unused pool objects are parked below the ground, where no ray reaches them.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin import geometry as geo3
from meshtwin.geometry import SceneObject
from meshtwin.synth.scenario import Scenario, ScenarioError
from meshtwin.synth.world import DYNAMIC_NAME_RE, StaticWorld, site_to_world

__all__ = ["PARK_POSITION_M", "PassPlan", "Placement", "dynamic_pool", "pass_plans", "placements"]

#: Where unused pool objects wait: below the ground under the BS [m] (ENU).
PARK_POSITION_M = np.array([0.0, 0.0, -200.0])

#: Vehicle body sizes (across, along, height) [m] per kind.
_VEHICLE_SIZE = {
    "car": (1.8, 4.4, 1.5),
    "van": (2.0, 5.2, 2.4),
    "bus": (2.55, 12.0, 3.2),
    "truck": (2.5, 9.0, 3.8),
}


def _vehicle_mesh(kind: str) -> tuple[NDArray, NDArray]:
    """Closed mesh of a vehicle at the origin (base centre), long axis along site y."""
    w, length, h = _VEHICLE_SIZE[kind]
    if kind == "car":
        body = geo3.box([w, length, 0.75], [0, 0, 0.25])
        cabin = geo3.box([w - 0.2, 2.4, h - 0.95], [0, -0.2, 0.95])
        parts = [body, cabin]
    elif kind == "truck":
        cab = geo3.box([w, 2.3, 3.0], [0, length / 2 - 1.15, 0.35])
        cargo = geo3.box([w, length - 2.6, h - 0.4], [0, -1.3, 0.4])
        parts = [cab, cargo]
    else:
        parts = [geo3.box([w, length, h - 0.3], [0, 0, 0.3])]
    return geo3.merge(parts)


def _person_mesh() -> tuple[NDArray, NDArray]:
    return geo3.box([0.35, 0.5, 1.75], [0, 0, 0])


@dataclasses.dataclass(frozen=True)
class PoolObject:
    """A movable object of the pool, stored at the origin of the site frame (unrotated)."""

    name: str
    class_name: str
    vertices_site_m: NDArray
    faces: NDArray
    material: str


def dynamic_pool(scenario: Scenario) -> tuple[PoolObject, ...]:
    """The movable objects of a scenario: ``ue``, ``<kind>_<k>`` vehicles, ``person_<k>``.

    These names are the dynamic objects' own (:data:`meshtwin.synth.world.DYNAMIC_NAME_RE`): a
    static world object never has one.
    """
    pool = [PoolObject("ue", "car", *_vehicle_mesh("car"), "metal")]
    hi = scenario.traffic.vehicles_per_pass[1]
    for kind, weight in sorted(scenario.traffic.kind_weights.items()):
        if weight > 0:
            pool += [
                PoolObject(f"{kind}_{k}", kind, *_vehicle_mesh(kind), "metal") for k in range(hi)
            ]
    for k in range(scenario.traffic.pedestrians_per_pass[1]):
        pool.append(PoolObject(f"person_{k}", "person", *_person_mesh(), "body"))
    assert all(DYNAMIC_NAME_RE.fullmatch(p.name) for p in pool), "pool outside its namespace"
    return tuple(pool)


@dataclasses.dataclass(frozen=True)
class Mover:
    """One object moving along site y at constant speed during a pass."""

    name: str
    x_m: float
    y0_m: float
    speed_mps: float  # signed, along site y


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
    """

    seq_index: int
    start: int
    count: int
    ue_lane: int
    movers: tuple[Mover, ...]


def _plan_one(scenario: Scenario, world: StaticWorld, pool, seq: int, start: int) -> PassPlan:
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 2, seq]))
    ue = scenario.ue
    lane = int(rng.choice(ue.lanes))
    x_lane = float(world.lanes_m[lane])
    direction = int(world.lane_directions[lane])
    speed = float(rng.uniform(*ue.speed_mps))
    az_lo, az_hi = ue.azimuth_span_deg
    y_lo, y_hi = (x_lane * np.tan(np.radians(a)) for a in (az_lo, az_hi))
    step = speed / ue.sample_rate_hz
    count = int(np.floor((y_hi - y_lo) / step)) + 1 if y_hi > y_lo else 0
    if count < 1:
        raise ScenarioError(
            f"{scenario.source or scenario.name}: world.lanes_m[{lane}] = {x_lane} m gives the UE "
            "no azimuth span to drive across (ue.azimuth_range_deg / ue.max_azimuth_deg)"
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
    half = world.street_length_m / 2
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
    return PassPlan(seq, start, count, lane, tuple(movers))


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
        where[m.name] = site_to_world(np.array([m.x_m, y, 0.0]), world.heading_deg)
    out = tuple(
        Placement(p.name, where.get(p.name, PARK_POSITION_M), p.name in where) for p in pool
    )
    return out, t


def placed_objects(pool, placement: tuple[Placement, ...], heading_deg: float, first_instance: int):
    """The active pool objects as world-frame :class:`SceneObject` s (for the object list and
    renders). Instance ids are ``first_instance + position in the pool``."""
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
