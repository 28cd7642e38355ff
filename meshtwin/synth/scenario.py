"""Scenario files: the description of one synthetic site, parsed strictly.

A scenario is one JSON file in ``scenes/`` (schema in ``scenes/README.md``). Every key is checked:
an unknown key, a wrong type or a value out of range raises :class:`ScenarioError` naming the file,
the dotted key and what was expected. Missing keys take the defaults of the dataclasses below.

Frames: the scenario's *site frame* is the BS frame projected on the ground: x = boresight
(horizontal), y = left, z = up, origin on the ground below the BS. A procedural street runs
across the camera's view at ``world.street_angle_deg`` to the boresight (90: along y); lanes are
given by their distance from the BS across the street (along the boresight at 90 deg).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from pathlib import Path
from typing import Any, Literal

from meshtwin._io import read_json
from meshtwin.classes import CLASSES, VEHICLE_CLASSES
from meshtwin.constants import (
    CAMERA_HFOV_DEG,
    IMAGE_HEIGHT_PX,
    IMAGE_WIDTH_PX,
    L2_CODEBOOK_MODELS,
)
from meshtwin.materials import MATERIALS
from meshtwin.synth._checks import ScenarioError
from meshtwin.synth._checks import check_in as _in
from meshtwin.synth.deployment import DeploymentErrors
from meshtwin.synth.vehicles import (
    CAR_CABIN_LENGTH_SHARE,
    CAR_TUMBLEHOME_M,
    SIZE_RANGES_M,
    VEHICLE_SIZE_MODES,
)

__all__ = [
    "BSSpec",
    "ImageSpec",
    "ProceduralWorld",
    "RadioSpec",
    "Scenario",
    "ScenarioError",
    "TrafficSpec",
    "UESpec",
    "XMLWorld",
    "load_scenario",
    "scenario_from_dict",
]


Range = tuple[float, float]

#: ``world.street_angle_deg`` of a street perpendicular to the boresight [deg] (the default,
#: the first releases' only layout).
STREET_ANGLE_PERPENDICULAR_DEG = 90.0
#: Allowed ``world.street_angle_deg`` [deg]: beyond 45 deg from perpendicular the street runs
#: nearly along the boresight and leaves the view as a line instead of crossing it.
STREET_ANGLE_RANGE_DEG = (45.0, 135.0)
#: The UE's azimuths measured from the street's normal must stay within +-this [deg] (the
#: ``ue.azimuth_range_deg`` bound): at 85 deg a pass is already 11 times the lane's distance long.
MAX_AZIMUTH_FROM_NORMAL_DEG = 85.0
#: Allowed ``ue.antenna_above_roof_m`` [m]: from an antenna on its magnetic base (0.02 m) to a
#: mast (0.5 m).
ANTENNA_ABOVE_ROOF_RANGE_M = (0.02, 0.5)
#: Largest ``ue.antenna_offset_m`` (along, across) [m]: half the smallest drawn car roof's length
#: and width (:mod:`meshtwin.synth.vehicles`: the shortest car's shortest cabin; the narrowest
#: car less the widest tumblehome), so that every mounting point is on the roof.
MAX_ANTENNA_OFFSET_M = (
    math.floor(SIZE_RANGES_M["car"][0][0] * CAR_CABIN_LENGTH_SHARE[0] / 2 * 100) / 100,
    math.floor((SIZE_RANGES_M["car"][1][0] - 2 * CAR_TUMBLEHOME_M[1]) / 2 * 100) / 100,
)


@dataclasses.dataclass(frozen=True)
class BSSpec:
    """The base station: GPS reference, pose and camera mounting."""

    latitude_deg: float
    longitude_deg: float
    height_m: float = 5.0
    heading_deg: float = 90.0
    camera_tilt_deg: float = 5.0
    camera_roll_deg: float = 0.0
    camera_hfov_deg: float = CAMERA_HFOV_DEG
    camera_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.3)

    def check(self, path: str) -> None:
        _in(self.latitude_deg, -90, 90, f"{path}.latitude_deg")
        _in(self.longitude_deg, -180, 180, f"{path}.longitude_deg")
        _in(self.height_m, 1.0, 50.0, f"{path}.height_m")
        _in(self.camera_tilt_deg, -45, 45, f"{path}.camera_tilt_deg")
        _in(self.camera_hfov_deg, 30, 170, f"{path}.camera_hfov_deg")


@dataclasses.dataclass(frozen=True)
class ImageSpec:
    """Camera images: size, lighting and JPEG quality."""

    width_px: int = IMAGE_WIDTH_PX
    height_px: int = IMAGE_HEIGHT_PX
    lighting: Literal["day", "night"] = "day"
    jpeg_quality: int = 90

    def check(self, path: str) -> None:
        _in(self.width_px, 16, 4096, f"{path}.width_px")
        _in(self.height_px, 16, 4096, f"{path}.height_px")
        _in(self.jpeg_quality, 10, 100, f"{path}.jpeg_quality")


@dataclasses.dataclass(frozen=True)
class ProceduralWorld:
    """A street across the view with buildings, trees, poles, signs and parked cars.

    Distances are across the street, from the BS (along the boresight when the street is
    perpendicular to it) unless said otherwise; counts are per street side where it matters.
    ``street_angle_deg`` is the angle alpha between the street axis and the boresight [deg]:
    the street's direction to the left of the view is (cos alpha, sin alpha) in the site frame.
    90 (the first releases) puts the street along site y; another value turns the whole layout
    (street, buildings, trees, poles, parked cars, the traffic's lanes) about the BS's ground
    point by alpha - 90 (counter-clockwise seen from above): below 90 the street's left end lies
    farther along the boresight than its right end, above 90 nearer.
    """

    kind: Literal["procedural"] = "procedural"
    street_angle_deg: float = STREET_ANGLE_PERPENDICULAR_DEG
    street_length_m: float = 160.0
    near_curb_m: float = 6.0
    lane_width_m: float = 3.5
    num_lanes: int = 4
    one_way: bool = False
    sidewalk_width_m: float = 4.0
    num_buildings: int = 8
    building_height_m: Range = (8.0, 25.0)
    building_width_m: Range = (12.0, 30.0)
    building_depth_m: Range = (10.0, 20.0)
    building_setback_m: Range = (0.0, 4.0)
    glass_facade_share: float = 0.4
    facade_material: str = "concrete"
    near_side_buildings: bool = False
    num_trees: int = 6
    tree_height_m: Range = (5.0, 9.0)
    num_poles: int = 6
    pole_height_m: Range = (6.0, 9.0)
    sign_share: float = 0.3
    num_parked_cars: int = 4

    def check(self, path: str) -> None:
        for name in ("street_length_m", "near_curb_m", "lane_width_m", "sidewalk_width_m"):
            _in(getattr(self, name), 0.5, 1000.0, f"{path}.{name}")
        _in(self.num_lanes, 1, 8, f"{path}.num_lanes")
        for name in ("num_buildings", "num_trees", "num_poles", "num_parked_cars"):
            _in(getattr(self, name), 0, 200, f"{path}.{name}")
        for name in ("glass_facade_share", "sign_share"):
            _in(getattr(self, name), 0.0, 1.0, f"{path}.{name}")
        _in(self.street_angle_deg, *STREET_ANGLE_RANGE_DEG, f"{path}.street_angle_deg")
        for f in dataclasses.fields(self):
            if f.type in ("Range", Range):
                lo, hi = getattr(self, f.name)
                if not 0 <= lo <= hi:
                    raise ScenarioError(f"{path}.{f.name}: expected 0 <= min <= max, got {lo, hi}")
        if self.facade_material not in MATERIALS:
            raise ScenarioError(
                f"{path}.facade_material: unknown material {self.facade_material!r}; "
                f"expected one of {', '.join(MATERIALS)}"
            )


@dataclasses.dataclass(frozen=True)
class XMLWorld:
    """An existing Sionna RT / Mitsuba XML scene as the static world.

    ``path`` is a file relative to the scenario file, or ``builtin:<name>`` for a scene that ships
    with sionna-rt (e.g. ``builtin:simple_street_canyon``). ``bs_position_m`` is where the BS
    stands in the XML's frame (x, y on the ground); the XML frame's axes are taken as east and
    north. ``class_map`` maps regular expressions on object names to classes (first match wins,
    else ``default_class``); ``material_map`` maps the XML's material (ITU type or name) to a
    meshtwin material, on top of :data:`meshtwin.materials.ITU_MATERIAL_MAP`.
    ``lanes_m`` are the distances of the traffic lanes along the boresight.
    """

    kind: Literal["xml"] = "xml"
    path: str = ""
    bs_position_m: tuple[float, float] = (0.0, 0.0)
    class_map: dict[str, str] = dataclasses.field(default_factory=dict)
    material_map: dict[str, str] = dataclasses.field(default_factory=dict)
    default_class: str = "building"
    lanes_m: tuple[float, ...] = (10.0, 13.5)
    street_length_m: float = 120.0

    def check(self, path: str) -> None:
        if not self.path:
            raise ScenarioError(f"{path}.path: required for an XML world")
        for pattern, cls in self.class_map.items():
            if cls not in CLASSES or cls == "none":
                raise ScenarioError(f"{path}.class_map[{pattern!r}]: unknown class {cls!r}")
        for key, mat in self.material_map.items():
            if mat not in MATERIALS:
                raise ScenarioError(
                    f"{path}.material_map[{key!r}]: unknown material {mat!r}; "
                    f"expected one of {', '.join(MATERIALS)}"
                )
        if self.default_class not in CLASSES or self.default_class == "none":
            raise ScenarioError(f"{path}.default_class: unknown class {self.default_class!r}")
        if not self.lanes_m:
            raise ScenarioError(f"{path}.lanes_m: at least one lane is needed")
        for i, x in enumerate(self.lanes_m):
            # a lane is a distance in front of the BS along its boresight; one behind it (or at
            # it) gives the UE no azimuth span to drive across
            _in(x, MIN_LANE_M, MAX_LANE_M, f"{path}.lanes_m[{i}]")
        _in(self.street_length_m, 1.0, 5000.0, f"{path}.street_length_m")


@dataclasses.dataclass(frozen=True)
class TrafficSpec:
    """Other road users per pass: how many, of which kinds, how fast.

    ``escort_share`` is the probability that a vehicle drives alongside the UE (starting within
    10 m of it at nearly its speed) instead of anywhere on the street, which is what makes long
    blockages happen. ``vehicle_sizes`` applies to every vehicle of the scenario (the traffic,
    the UE's car, the parked cars): ``"fixed"``, one box per kind (the first releases), or
    ``"drawn"``, each vehicle's own dimensions from the class distributions of
    :mod:`meshtwin.synth.vehicles`.
    """

    vehicles_per_pass: tuple[int, int] = (1, 4)
    kind_weights: dict[str, float] = dataclasses.field(
        default_factory=lambda: {"car": 0.55, "van": 0.2, "bus": 0.12, "truck": 0.13}
    )
    speed_mps: Range = (4.0, 14.0)
    pedestrians_per_pass: tuple[int, int] = (0, 3)
    escort_share: float = 0.3
    vehicle_sizes: str = "fixed"

    def check(self, path: str) -> None:
        _in(self.escort_share, 0.0, 1.0, f"{path}.escort_share")
        if self.vehicle_sizes not in VEHICLE_SIZE_MODES:
            raise ScenarioError(
                f"{path}.vehicle_sizes: expected one of {list(VEHICLE_SIZE_MODES)}, "
                f"got {self.vehicle_sizes!r}"
            )
        lo, hi = self.vehicles_per_pass
        if not 0 <= lo <= hi <= 12:
            raise ScenarioError(f"{path}.vehicles_per_pass: expected 0 <= min <= max <= 12")
        lo, hi = self.pedestrians_per_pass
        if not 0 <= lo <= hi <= 12:
            raise ScenarioError(f"{path}.pedestrians_per_pass: expected 0 <= min <= max <= 12")
        for k, w in self.kind_weights.items():
            if k not in VEHICLE_CLASSES:
                raise ScenarioError(
                    f"{path}.kind_weights: unknown vehicle kind {k!r}; "
                    f"expected one of {', '.join(sorted(VEHICLE_CLASSES))}"
                )
            if w < 0:
                raise ScenarioError(f"{path}.kind_weights[{k!r}]: must be >= 0")
        if sum(self.kind_weights.values()) <= 0:
            raise ScenarioError(f"{path}.kind_weights: at least one weight must be positive")
        _speeds(self.speed_mps, f"{path}.speed_mps")


@dataclasses.dataclass(frozen=True)
class UESpec:
    """The UE: a car driving a lane across the view, about ``sample_rate_hz`` samples per second.

    Each pass covers the UE azimuths (BS frame, counter-clockwise, + is left in the image)
    ``azimuth_range_deg`` = [right end, left end] [deg], or -``max_azimuth_deg`` ..
    +``max_azimuth_deg`` when no range is given.

    The antenna: without ``antenna_above_roof_m`` it stands ``antenna_height_m`` above the
    ground (the first releases); with it, that far above the UE car's roof, so it follows the
    car's drawn height, and ``antenna_height_m`` is only the nominal height written to the site
    file (what a twin assumes). ``antenna_offset_m`` = [along, across] [m]: per pass, the
    antenna's mounting point is drawn uniformly within +-along (the car's long axis) and
    +-across of the roof's centre; the GPS antenna stays at the roof's centre, and the GPS fix
    is its position plus the noise.

    The GPS: each fix errs by ``gps_noise_m`` per axis (the truth, which the twin never sees);
    the site file states the receiver class's specification,
    :data:`~meshtwin.constants.GPS_RECEIVER_SIGMA_M` of ``gps_receiver``.
    """

    lanes: tuple[int, ...] = (0, 1, 2, 3)
    speed_mps: Range = (5.0, 12.0)
    sample_rate_hz: float = 10.0
    max_azimuth_deg: float = 60.0
    azimuth_range_deg: Range | None = None
    antenna_height_m: float = 1.6
    gps_noise_m: float = 0.1
    gps_receiver: Literal["consumer", "dgps"] = "consumer"
    antenna_above_roof_m: float | None = None
    antenna_offset_m: tuple[float, float] = (0.0, 0.0)

    def check(self, path: str) -> None:
        if not self.lanes or min(self.lanes) < 0:
            raise ScenarioError(f"{path}.lanes: expected lane indices >= 0")
        _speeds(self.speed_mps, f"{path}.speed_mps")
        _in(self.sample_rate_hz, 0.1, 100.0, f"{path}.sample_rate_hz")
        _in(self.max_azimuth_deg, 5.0, 85.0, f"{path}.max_azimuth_deg")
        if self.azimuth_range_deg is not None:
            lo, hi = self.azimuth_range_deg
            if not -85.0 <= lo < hi <= 85.0:
                raise ScenarioError(
                    f"{path}.azimuth_range_deg: expected [min, max] with -85 <= min < max <= 85 "
                    f"deg, got {list(self.azimuth_range_deg)}"
                )
        _in(self.antenna_height_m, 0.5, 5.0, f"{path}.antenna_height_m")
        _in(self.gps_noise_m, 0.0, 20.0, f"{path}.gps_noise_m")
        if self.antenna_above_roof_m is not None:
            _in(
                self.antenna_above_roof_m,
                *ANTENNA_ABOVE_ROOF_RANGE_M,
                f"{path}.antenna_above_roof_m",
            )
        along, across = self.antenna_offset_m
        _in(along, 0.0, MAX_ANTENNA_OFFSET_M[0], f"{path}.antenna_offset_m[0] (along, m)")
        _in(across, 0.0, MAX_ANTENNA_OFFSET_M[1], f"{path}.antenna_offset_m[1] (across, m)")

    @property
    def azimuth_span_deg(self) -> tuple[float, float]:
        """(right end, left end) of a pass [deg]."""
        if self.azimuth_range_deg is not None:
            return (float(self.azimuth_range_deg[0]), float(self.azimuth_range_deg[1]))
        return (-float(self.max_azimuth_deg), float(self.max_azimuth_deg))


@dataclasses.dataclass(frozen=True)
class RadioSpec:
    """Ray tracing of the ground truth and the measurement model.

    Beam power y_k = mean over ``snapshots`` of |w_k^H (sqrt(P_tx) g h + n)|^2 [mW], with
    g = exp(j phi) the per-element hardware phase errors (``phase_error_deg`` standard deviation,
    fixed per scenario) and n complex white noise of power kTB F per element. With
    ``subcarriers`` M > 1 the detector also averages over M frequencies spread over
    ``bandwidth_hz`` (a wideband power measurement: multipath fading that a narrowband channel
    shows at one frequency averages out over the band); M = 1 is the narrowband model of the first
    release. ``codebook`` is the
    BS's L2 codebook model (``"deepsense"``: shaped like the testbed's measured codebook;
    ``"3gpp"``: uniform-weight beams with the 3GPP element pattern; see ``docs/codebook.md``).
    """

    codebook: str = "deepsense"
    max_depth: int = 3
    samples_per_src: int = 300_000
    diffuse: bool = True
    diffraction: bool = True
    refraction: bool = False
    tx_power_dbm: float = 20.0
    bandwidth_hz: float = 100e6
    noise_figure_db: float = 7.0
    snapshots: int = 8
    subcarriers: int = 1
    phase_error_deg: float = 5.0

    def check(self, path: str) -> None:
        if self.codebook not in L2_CODEBOOK_MODELS:
            raise ScenarioError(
                f"{path}.codebook: expected one of {list(L2_CODEBOOK_MODELS)}, "
                f"got {self.codebook!r}"
            )
        _in(self.max_depth, 0, 6, f"{path}.max_depth")
        _in(self.samples_per_src, 1000, 10_000_000, f"{path}.samples_per_src")
        _in(self.tx_power_dbm, -30.0, 60.0, f"{path}.tx_power_dbm")
        _in(self.noise_figure_db, 0.0, 30.0, f"{path}.noise_figure_db")
        _in(self.bandwidth_hz, 1e3, 1e10, f"{path}.bandwidth_hz")
        _in(self.snapshots, 1, 1000, f"{path}.snapshots")
        _in(self.subcarriers, 1, 1024, f"{path}.subcarriers")
        _in(self.phase_error_deg, 0.0, 180.0, f"{path}.phase_error_deg")


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One synthetic site (see ``scenes/README.md``)."""

    name: str
    bs: BSSpec
    world: ProceduralWorld | XMLWorld
    description: str = ""
    seen: bool = True
    seed: int = 0
    num_samples: int = 200
    image: ImageSpec = ImageSpec()
    traffic: TrafficSpec = TrafficSpec()
    ue: UESpec = UESpec()
    radio: RadioSpec = RadioSpec()
    errors: DeploymentErrors = DeploymentErrors()
    source: str = ""

    def check(self, path: str) -> None:
        if not self.name or not self.name.replace("_", "").replace("-", "").isalnum():
            raise ScenarioError(f"{path}.name: expected letters, digits, '_' or '-'")
        _in(self.num_samples, 1, 1_000_000, f"{path}.num_samples")
        _in(self.seed, 0, 2**63 - 1, f"{path}.seed")
        if isinstance(self.world, ProceduralWorld):
            bad = [lane for lane in self.ue.lanes if lane >= self.world.num_lanes]
            if bad:
                raise ScenarioError(
                    f"{path}.ue.lanes: lane {bad[0]} does not exist "
                    f"(world.num_lanes = {self.world.num_lanes})"
                )
            # the pass's azimuths, measured from the street's normal, must stay in front of it
            turn = self.world.street_angle_deg - STREET_ANGLE_PERPENDICULAR_DEG
            lo, hi = (a - turn for a in self.ue.azimuth_span_deg)
            if not -MAX_AZIMUTH_FROM_NORMAL_DEG <= lo < hi <= MAX_AZIMUTH_FROM_NORMAL_DEG:
                raise ScenarioError(
                    f"{path}.world.street_angle_deg: {self.world.street_angle_deg} deg turns the "
                    f"UE's azimuth span {list(self.ue.azimuth_span_deg)} deg to "
                    f"[{lo:g}, {hi:g}] deg from the street's normal; expected within "
                    f"+-{MAX_AZIMUTH_FROM_NORMAL_DEG} deg (a narrower ue.azimuth_range_deg or an "
                    "angle nearer 90)"
                )
        else:
            bad = [lane for lane in self.ue.lanes if lane >= len(self.world.lanes_m)]
            if bad:
                raise ScenarioError(
                    f"{path}.ue.lanes: lane {bad[0]} does not exist "
                    f"(world.lanes_m has {len(self.world.lanes_m)})"
                )

        lowest = ANTENNA_ABOVE_ROOF_RANGE_M[0] + SIZE_RANGES_M["car"][2][1]
        if (
            self.traffic.vehicle_sizes == "drawn"
            and self.ue.antenna_above_roof_m is None
            and self.ue.antenna_height_m < lowest
        ):
            raise ScenarioError(
                f"{path}.ue.antenna_height_m: {self.ue.antenna_height_m} m is inside or on the "
                f"roof of a drawn car (up to {SIZE_RANGES_M['car'][2][1]} m high with "
                'traffic.vehicle_sizes "drawn"); expected >= '
                f"{lowest:g} m, or set ue.antenna_above_roof_m (the antenna then follows the roof)"
            )

    def with_overrides(self, **changes: Any) -> Scenario:
        """A copy with top-level fields or ``image_*`` fields replaced (used by the CLI)."""
        image = {k[6:]: v for k, v in changes.items() if k.startswith("image_")}
        top = {k: v for k, v in changes.items() if not k.startswith("image_")}
        out = dataclasses.replace(self, **top)
        if image:
            out = dataclasses.replace(out, image=dataclasses.replace(out.image, **image))
        out.check(out.source or out.name)
        out.image.check(f"{out.source or out.name}: image")
        return out


#: Bounds of an XML world's lane distances in front of the BS [m].
MIN_LANE_M, MAX_LANE_M = 1.0, 500.0
#: Upper bound of a road user's speed [m/s] (250 km/h).
MAX_SPEED_MPS = 70.0


def _speeds(speeds: tuple[float, float], key: str) -> None:
    lo, hi = speeds
    if not 0 < lo <= hi <= MAX_SPEED_MPS:
        raise ScenarioError(
            f"{key}: expected 0 < min <= max <= {MAX_SPEED_MPS} m/s, got {list(speeds)}"
        )


def _convert(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is Literal:
        if value not in args:
            raise ScenarioError(f"{key}: expected one of {list(args)}, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ScenarioError(f"{key}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{key}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ScenarioError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{key}: expected a list of {len(args)} values, got {value!r}")
        return tuple(
            _convert(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if origin is dict:
        if not isinstance(value, dict):
            raise ScenarioError(f"{key}: expected an object, got {value!r}")
        return {
            _convert(k, args[0], f"{key} key"): _convert(v, args[1], f"{key}[{k!r}]")
            for k, v in value.items()
        }
    if dataclasses.is_dataclass(tp):
        return _from_dict(tp, value, key)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        if value is None:
            return None
        (inner,) = (a for a in args if a is not type(None))
        return _convert(value, inner, key)
    if origin in (typing.Union, types.UnionType):
        if not isinstance(value, dict) or "kind" not in value:
            kinds = [typing.get_args(typing.get_type_hints(a)["kind"])[0] for a in args]
            raise ScenarioError(f"{key}: expected an object with 'kind' in {kinds}")
        for a in args:
            if value["kind"] == typing.get_args(typing.get_type_hints(a)["kind"])[0]:
                return _from_dict(a, value, key)
        kinds = [typing.get_args(typing.get_type_hints(a)["kind"])[0] for a in args]
        raise ScenarioError(f"{key}.kind: expected one of {kinds}, got {value['kind']!r}")
    raise TypeError(f"unsupported schema type {tp!r}")  # pragma: no cover - programming error


def _from_dict(cls: type, data: Any, key: str):
    if not isinstance(data, dict):
        raise ScenarioError(f"{key}: expected an object, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ScenarioError(
            f"{key}: unknown key {unknown[0]!r}; expected one of {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, f in fields.items():
        sub = f"{key}.{name}" if key else name
        if name in data:
            kwargs[name] = _convert(data[name], hints[name], sub)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ScenarioError(f"{sub}: required key is missing")
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if check is not None:
        check(key)
    return obj


def scenario_from_dict(data: dict, source: str = "<scenario>") -> Scenario:
    """Parse a scenario from a dict (the parsed JSON), strictly.

    Raises
    ------
    ScenarioError
        Naming ``source`` and the dotted key of the first problem.
    """
    try:
        scenario = _from_dict(Scenario, data, "")
    except ScenarioError as err:
        raise ScenarioError(f"{source}: {str(err).lstrip('.')}") from None
    return dataclasses.replace(scenario, source=source)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario JSON file."""
    p = Path(path)
    try:
        data = read_json(p, "scenario file")
    except FileNotFoundError:
        raise
    except ValueError as err:
        raise ScenarioError(str(err)) from None
    return scenario_from_dict(data, source=str(p))
