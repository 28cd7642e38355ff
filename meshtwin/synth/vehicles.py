"""Vehicle shapes of the synthetic worlds: dimensions drawn per vehicle from class distributions.

Every vehicle the generator places (the UE's car, the traffic's pool of cars, vans, buses and
trucks, the parked cars) gets its own :class:`VehicleShape`. With ``traffic.vehicle_sizes:
"drawn"`` its dimensions are drawn from the distributions below by a generator seeded with
(scenario seed, :data:`VEHICLE_SIZE_STREAM`, the vehicle's name), so a vehicle's shape is a pure
function of the scenario and its name; with ``"fixed"`` every vehicle of a kind is the one box of
the first releases (:func:`fixed_shape`), bit for bit.

The generator's distributions are its own: they are not the twin's class priors
(:data:`meshtwin.constants.VEHICLE_SIZE_M`, the typical sizes its amodal completion uses), so a
twin completing vehicles from priors meets the spread of real streets.

Mesh frame of a shape: x across the vehicle, y along it (its long axis, the street axis), z up,
origin on the ground below the middle of its footprint.

Sources (abbreviated in the constants' comments):

* [OEM-car] Manufacturers' published exterior dimensions, length x width without mirrors x
  height [m]: Toyota Aygo X 3.70 x 1.74 x 1.51, VW Polo VI 4.07 x 1.75 x 1.45, VW Golf 8
  4.28 x 1.79 x 1.46, Toyota RAV4 XA50 4.60 x 1.86 x 1.69, Tesla Model 3 4.69 x 1.85 x 1.44,
  Toyota Camry XV70 4.89 x 1.84 x 1.45, BMW 5 Series G30 4.94 x 1.87 x 1.48, Mercedes-Benz
  S-Class W223 5.18 x 1.95 x 1.50: small to large passenger cars, hatchbacks to SUVs.
* [OEM-van] Panel vans: VW Transporter T6 short wheelbase 4.90 x 1.90 x 1.99, Ford Transit
  Custom 4.97 x 1.99 x 1.92, Mercedes-Benz Sprinter L1H1 5.27 x 2.02 x 2.36 and L2H2 5.93 x
  2.02 x 2.70, Ford Transit L2H2 5.53 x 2.06 x 2.55; a bonnet about 0.6-1.0 m long in front of
  the windscreen.
* [OEM-bus] Single-deck city buses: Mercedes-Benz Citaro K 10.63 m, Citaro 12.14 m, 2.55 m wide,
  3.12 m high (3.3-3.4 m with roof-mounted gas tanks or batteries); MAN Lion's City 10-12;
  North American 35/40/45 ft transit buses (10.7 / 12.2 / 13.7 m, 2.59 m wide, 3.1-3.4 m high,
  e.g. New Flyer Xcelsior).
* [OEM-truck] Rigid box trucks of urban delivery, 7.5-18 t (MAN TGL/TGM, Mercedes-Benz Atego,
  Isuzu N/F series with box bodies): 6.5-10.5 m long, box bodies 2.40-2.55 m wide and
  3.2-4.0 m high overall; day cabs 1.6-2.2 m long, 2.0-2.3 m wide (narrower than the box),
  their roofs 2.5-3.1 m above the ground.
* [EU] Council Directive 96/53/EC, Annex I: widths up to 2.55 m, heights up to 4.00 m, rigid
  vehicles up to 12.00 m, two-axle buses up to 13.50 m; [US] 23 CFR 658.15: width 2.59 m
  (102 in).
* [R73] UN Regulation No. 73 (lateral protection of goods vehicles): side guards whose lower
  edge is at most 0.55 m above the ground.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from meshtwin import geometry as geo3

__all__ = [
    "CAR_CABIN_LENGTH_SHARE",
    "CAR_CABIN_OFFSET_SHARE",
    "CAR_TUMBLEHOME_M",
    "SIZE_RANGES_M",
    "VEHICLE_KINDS",
    "VEHICLE_SIZE_MODES",
    "VEHICLE_SIZE_STREAM",
    "VehicleShape",
    "drawn_shape",
    "fixed_shape",
    "vehicle_shape",
]

#: The vehicle kinds the generator draws (``traffic.kind_weights``' keys).
VEHICLE_KINDS: tuple[str, ...] = ("bus", "car", "truck", "van")

#: Values of ``traffic.vehicle_sizes``: one fixed box per kind (the first releases), or drawn per
#: vehicle.
VEHICLE_SIZE_MODES: tuple[str, ...] = ("fixed", "drawn")

#: Random stream of the vehicle dimensions: seeds are (scenario seed, this, the name's bytes).
#: (The other streams of a scenario: 1 static world, 2 passes, 3 phase errors, 4 ray tracing,
#: 5 render, 6 measurement noise, 8 the UE antenna's mount.)
VEHICLE_SIZE_STREAM: int = 7

# --- Class distributions: each dimension uniform in [min, max] ---------------------------------

#: Overall (length, width, height) ranges [m] per kind, each ``(min, max)``; width without
#: mirrors, and for a truck the box body's (its widest and tallest part). Car [OEM-car]; van
#: [OEM-van]; bus [OEM-bus, EU, US]; truck [OEM-truck, EU].
SIZE_RANGES_M: MappingProxyType[str, tuple[tuple[float, float], ...]] = MappingProxyType(
    {
        "car": ((3.8, 5.2), (1.65, 1.95), (1.40, 1.70)),
        "van": ((4.8, 6.0), (1.90, 2.06), (1.90, 2.75)),
        "bus": ((10.5, 13.7), (2.50, 2.59), (3.00, 3.40)),
        "truck": ((6.5, 10.5), (2.40, 2.55), (3.20, 4.00)),
    }
)

#: Spread of a vehicle's width quantile about its length quantile (quantile units, uniform
#: within +-this, cut to [0, 1]): longer cars are wider (stated reasoning: [OEM-car] widths
#: grow from 1.74-1.75 m at 3.7-4.1 m to 1.87-1.95 m at 4.9-5.2 m), without tying the two
#: together. Heights are drawn independently (a 4.6 m SUV is taller than a 4.9 m saloon).
WIDTH_QUANTILE_SPREAD: float = 0.35

#: A car's body (below the windows) starts this high above the ground [m]: the wheels and the
#: sills, open below for rays (the first releases' value; ground clearances are 0.13-0.22 m).
CAR_BODY_BOTTOM_M: float = 0.25
#: Height of a car's belt line (top of its body, bottom of the windows) as a share of its
#: overall height [-] (stated reasoning: 0.93-1.05 m on 1.45-1.5 m saloons and hatchbacks,
#: about 1.1-1.15 m on 1.65-1.7 m SUVs [OEM-car side views]).
CAR_BELT_SHARE: tuple[float, float] = (0.62, 0.70)
#: How far a car's cabin (its glasshouse and roof) is inset from each side of its body [m]
#: (stated reasoning: the tumblehome, roofs 0.12-0.28 m narrower than the body).
CAR_TUMBLEHOME_M: tuple[float, float] = (0.06, 0.14)
#: A car's cabin length (windscreen base to rear window base) as a share of its length [-]
#: (stated reasoning: 2.0-2.9 m on 3.8-5.2 m cars: shorter than the body, more on saloons).
CAR_CABIN_LENGTH_SHARE: tuple[float, float] = (0.45, 0.58)
#: Where a car's cabin centre sits along it, from its middle, as a share of its length [-]
#: (negative: to the rear, as the bonnet is longer than the boot on most cars).
CAR_CABIN_OFFSET_SHARE: tuple[float, float] = (-0.10, 0.02)
#: The cabin reaches this far down into the body [m] (closed mesh without a gap).
CAR_CABIN_OVERLAP_M: float = 0.05

#: A van's body starts this high above the ground [m] (the first releases' value: wheels).
VAN_BODY_BOTTOM_M: float = 0.3
#: A van's bonnet length in front of the windscreen [m] [OEM-van].
VAN_BONNET_LENGTH_M: tuple[float, float] = (0.6, 1.0)
#: Height of a van's bonnet top above the ground [m] [OEM-van side views].
VAN_BONNET_TOP_M: tuple[float, float] = (1.05, 1.25)

#: A bus body starts this high above the ground [m] (low-floor city buses: floor 0.32-0.36 m).
BUS_BODY_BOTTOM_M: float = 0.3

#: A truck's cab starts this high above the ground [m] (the first releases' value).
TRUCK_CAB_BOTTOM_M: float = 0.35
#: A truck's box body starts this high above the ground [m]: its floor is 1.0-1.3 m high, but
#: the chassis, the wheels and the side guards [R73] close most of the gap below it (the first
#: releases' value).
TRUCK_BOX_BOTTOM_M: float = 0.4
#: Day-cab length [m], width [m] (narrower than the box body) and roof height above the ground
#: [m] [OEM-truck].
TRUCK_CAB_LENGTH_M: tuple[float, float] = (1.6, 2.2)
TRUCK_CAB_WIDTH_M: tuple[float, float] = (2.0, 2.3)
TRUCK_CAB_TOP_M: tuple[float, float] = (2.5, 3.1)
#: Gap between a truck's cab and its box body [m] (stated reasoning: 0.2-0.5 m on box trucks).
TRUCK_CAB_GAP_M: tuple[float, float] = (0.2, 0.5)

# --- The first releases' fixed boxes (``vehicle_sizes: "fixed"``) ------------------------------

#: Body (across, along, height) [m] per kind, one box per kind: the first releases' vehicles,
#: kept so that their scenarios generate bit for bit as before.
FIXED_SIZE_M: MappingProxyType[str, tuple[float, float, float]] = MappingProxyType(
    {
        "car": (1.8, 4.4, 1.5),
        "van": (2.0, 5.2, 2.4),
        "bus": (2.55, 12.0, 3.2),
        "truck": (2.5, 9.0, 3.8),
    }
)

#: A box of a vehicle: extents (across, along, up) [m] and base centre (x, y, z) [m], mesh frame.
Part = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclasses.dataclass(frozen=True)
class VehicleShape:
    """One vehicle's dimensions and its boxes, in its mesh frame (x across, y along, z up).

    Attributes
    ----------
    kind : str
        ``"car"``, ``"van"``, ``"bus"`` or ``"truck"``.
    length_m, width_m, height_m : float
        Overall length (along y), width (across x) and height [m]: the vehicle's true size.
    parts : tuple of ((3,), (3,))
        The boxes: extents (across, along, up) [m] and base centre (x, y, z) [m].
    roof_centre_m : tuple of 3 floats
        Where its roof-top antennas are referenced (x, y, z) [m]: the centre of the cabin's top
        face for a drawn car; for a fixed box, over its middle (the first releases' UE antenna).
    """

    kind: str
    length_m: float
    width_m: float
    height_m: float
    parts: tuple[Part, ...]
    roof_centre_m: tuple[float, float, float]

    @property
    def size_m(self) -> tuple[float, float, float]:
        """(length, width, height) [m], the order of :data:`meshtwin.constants.VEHICLE_SIZE_M`."""
        return (self.length_m, self.width_m, self.height_m)

    def mesh(self, base_centre_m: Sequence[float] = (0.0, 0.0, 0.0)) -> tuple[NDArray, NDArray]:
        """The closed mesh, long axis along y, standing on ``base_centre_m`` (3,) [m].

        Returns
        -------
        vertices : ndarray, shape (8 * num_parts, 3) [m]
        faces : ndarray, shape (12 * num_parts, 3), int
        """
        x, y, z = (float(c) for c in base_centre_m)
        return geo3.merge(
            [geo3.box(list(ext), [x + cx, y + cy, z + cz]) for ext, (cx, cy, cz) in self.parts]
        )


def fixed_shape(kind: str) -> VehicleShape:
    """The first releases' one box of a kind (every vehicle of the kind identical).

    The parts' numbers are those of the first releases' meshes, written out so that their
    scenarios generate bit for bit as before (a car's body from 0.25 to 1.0 m and a 2.4 m cabin
    0.2 m behind its middle; a truck's 2.3 m cab and its box 0.3 m behind it); the roof
    reference of every fixed box is over its middle, where the first releases put the UE
    antenna.
    """
    w, length, h = FIXED_SIZE_M[kind]
    if kind == "car":
        parts: tuple[Part, ...] = (
            ((w, length, 0.75), (0.0, 0.0, 0.25)),
            ((w - 0.2, 2.4, h - 0.95), (0.0, -0.2, 0.95)),
        )
    elif kind == "truck":
        parts = (
            ((w, 2.3, 3.0), (0.0, length / 2 - 1.15, 0.35)),
            ((w, length - 2.6, h - 0.4), (0.0, -1.3, 0.4)),
        )
    else:
        parts = (((w, length, h - 0.3), (0.0, 0.0, 0.3)),)
    return VehicleShape(kind, length, w, h, parts, (0.0, 0.0, h))


def _u(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(r[0], r[1]))


def _at(r: tuple[float, float], q: float) -> float:
    return r[0] + (r[1] - r[0]) * q


def drawn_shape(kind: str, rng: np.random.Generator) -> VehicleShape:
    """A vehicle of ``kind`` with its dimensions drawn from the class distributions.

    Length quantile q ~ U(0, 1); width quantile uniform in [q - s, q + s] cut to [0, 1], with
    s = :data:`WIDTH_QUANTILE_SPREAD`; height uniform in its range; the parts' proportions
    uniform in theirs (module constants). Every dimension stays inside its range.

    Parameters
    ----------
    kind : str
        ``"car"``, ``"van"``, ``"bus"`` or ``"truck"``.
    rng : numpy Generator
        The vehicle's own stream.

    Raises
    ------
    ValueError
        An unknown kind.
    """
    if kind not in SIZE_RANGES_M:
        raise ValueError(
            f"unknown vehicle kind {kind!r}; expected one of {', '.join(VEHICLE_KINDS)}"
        )
    (l_r, w_r, h_r) = SIZE_RANGES_M[kind]
    q = float(rng.uniform())
    length = _at(l_r, q)
    qw = (max(0.0, q - WIDTH_QUANTILE_SPREAD), min(1.0, q + WIDTH_QUANTILE_SPREAD))
    width = _at(w_r, _u(rng, qw))
    height = _u(rng, h_r)
    if kind == "car":
        belt = _u(rng, CAR_BELT_SHARE) * height
        cabin_w = width - 2.0 * _u(rng, CAR_TUMBLEHOME_M)
        cabin_l = _u(rng, CAR_CABIN_LENGTH_SHARE) * length
        cabin_y = _u(rng, CAR_CABIN_OFFSET_SHARE) * length
        cabin_z = belt - CAR_CABIN_OVERLAP_M
        parts: tuple[Part, ...] = (
            ((width, length, belt - CAR_BODY_BOTTOM_M), (0.0, 0.0, CAR_BODY_BOTTOM_M)),
            ((cabin_w, cabin_l, height - cabin_z), (0.0, cabin_y, cabin_z)),
        )
        return VehicleShape(kind, length, width, height, parts, (0.0, cabin_y, height))
    if kind == "van":
        bonnet_l = _u(rng, VAN_BONNET_LENGTH_M)
        bonnet_top = _u(rng, VAN_BONNET_TOP_M)
        body_l = length - bonnet_l
        parts = (
            ((width, body_l, height - VAN_BODY_BOTTOM_M), (0.0, -bonnet_l / 2, VAN_BODY_BOTTOM_M)),
            (
                (width, bonnet_l, bonnet_top - VAN_BODY_BOTTOM_M),
                (0.0, length / 2 - bonnet_l / 2, VAN_BODY_BOTTOM_M),
            ),
        )
        return VehicleShape(kind, length, width, height, parts, (0.0, -bonnet_l / 2, height))
    if kind == "truck":
        cab_l = _u(rng, TRUCK_CAB_LENGTH_M)
        cab_w = _u(rng, TRUCK_CAB_WIDTH_M)
        cab_top = _u(rng, TRUCK_CAB_TOP_M)
        box_l = length - cab_l - _u(rng, TRUCK_CAB_GAP_M)
        parts = (
            (
                (cab_w, cab_l, cab_top - TRUCK_CAB_BOTTOM_M),
                (0.0, length / 2 - cab_l / 2, TRUCK_CAB_BOTTOM_M),
            ),
            (
                (width, box_l, height - TRUCK_BOX_BOTTOM_M),
                (0.0, -length / 2 + box_l / 2, TRUCK_BOX_BOTTOM_M),
            ),
        )
        return VehicleShape(
            kind, length, width, height, parts, (0.0, -length / 2 + box_l / 2, height)
        )
    if kind == "bus":
        parts = (((width, length, height - BUS_BODY_BOTTOM_M), (0.0, 0.0, BUS_BODY_BOTTOM_M)),)
        return VehicleShape(kind, length, width, height, parts, (0.0, 0.0, height))
    raise AssertionError(f"no shape model for {kind!r}")  # pragma: no cover - SIZE_RANGES_M


def vehicle_shape(kind: str, mode: str, seed: int, name: str) -> VehicleShape:
    """The shape of the vehicle ``name`` of a scenario: a pure function of its arguments.

    Parameters
    ----------
    kind : str
        Vehicle kind (:data:`VEHICLE_KINDS`).
    mode : str
        ``traffic.vehicle_sizes``: ``"fixed"`` (:func:`fixed_shape`) or ``"drawn"``.
    seed : int
        The scenario seed.
    name : str
        The vehicle's object name (``ue``, ``car_3``, ``parked_car_1``, ...): its own stream.
    """
    if mode == "fixed":
        return fixed_shape(kind)
    if mode != "drawn":
        raise ValueError(f"vehicle_sizes: expected one of {list(VEHICLE_SIZE_MODES)}, got {mode!r}")
    entropy = [int(seed), VEHICLE_SIZE_STREAM, *name.encode("utf-8")]
    return drawn_shape(kind, np.random.default_rng(np.random.SeedSequence(entropy)))
