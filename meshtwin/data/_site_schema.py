"""The site file's key table and structure checks (the schema of :mod:`meshtwin.data.site`).

One :class:`_Key` entry per JSON key, shared by the file parser
(:func:`meshtwin.data.site.site_from_dict`) and :class:`meshtwin.data.site.Site`'s own checks;
:func:`_normalise` coerces a value to its key's canonical type and :func:`_check_structure` rejects
unknown keys and non-object sections.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from meshtwin.beams.array import ELEMENT_PATTERNS
from meshtwin.constants import (
    CAMERA_HFOV_DEG,
    CARRIER_FREQUENCY_HZ,
    ELEMENT_SPACING_WAVELENGTHS,
    IMAGE_HEIGHT_PX,
    IMAGE_WIDTH_PX,
    L1_SUBARRAY_ELEMENTS,
    L2_CODEBOOK_MODELS,
    MAX_BEAM_GAIN_OFFSET_DB,
    MAX_BEAM_OFFSET_DEG,
    MAX_LENS_DISTORTION,
    NUM_ANTENNAS,
    NUM_L1_BEAMS,
    NUM_L2_BEAMS,
    UE_ANTENNA_HEIGHT_M,
    UE_GPS_SIGMA_M,
)

__all__: list[str] = []


# --- Key table ----------------------------------------------------------------------------------

_MISSING = object()


@dataclasses.dataclass(frozen=True)
class _Key:
    """One key of the site file.

    ``path`` is the dotted JSON path, ``field`` the :class:`Site` attribute, ``kind`` the JSON type
    (``"str"``, ``"int"``, ``"number"``, ``"numbers"`` (a list of any length), ``"numbers2"``,
    ``"numbers3"``), ``ok`` the value check on the normalised value and ``expected`` its
    description for error messages.
    """

    path: str
    field: str
    kind: str
    ok: Callable[[Any], bool]
    expected: str
    default: Any = _MISSING


def _finite(x: float) -> bool:
    return math.isfinite(x)


_KEYS: tuple[_Key, ...] = (
    _Key("name", "name", "str", lambda v: v != "", "a non-empty string"),
    _Key(
        "bs.latitude_deg",
        "bs_latitude_deg",
        "number",
        lambda v: _finite(v) and -90.0 <= v <= 90.0,
        "a latitude in [-90, 90] deg",
    ),
    _Key(
        "bs.longitude_deg",
        "bs_longitude_deg",
        "number",
        lambda v: _finite(v) and -180.0 <= v <= 180.0,
        "a longitude in [-180, 180] deg",
    ),
    _Key(
        "bs.height_m",
        "bs_height_m",
        "number",
        lambda v: _finite(v) and v >= 0.0,
        "a finite height >= 0 m",
    ),
    _Key("bs.heading_deg", "bs_heading_deg", "number", _finite, "a finite compass bearing [deg]"),
    _Key(
        "camera.width_px",
        "image_width_px",
        "int",
        lambda v: v > 0,
        "a positive integer [px]",
        IMAGE_WIDTH_PX,
    ),
    _Key(
        "camera.height_px",
        "image_height_px",
        "int",
        lambda v: v > 0,
        "a positive integer [px]",
        IMAGE_HEIGHT_PX,
    ),
    _Key(
        "camera.hfov_deg",
        "hfov_deg",
        "number",
        lambda v: _finite(v) and 0.0 < v < 180.0,
        "a field of view in (0, 180) deg",
        CAMERA_HFOV_DEG,
    ),
    _Key(
        "camera.tilt_deg",
        "camera_tilt_deg",
        "number",
        lambda v: _finite(v) and -90.0 <= v <= 90.0,
        "a down-tilt in [-90, 90] deg",
        0.0,
    ),
    _Key("camera.roll_deg", "camera_roll_deg", "number", _finite, "a finite roll [deg]", 0.0),
    _Key(
        "camera.yaw_deg",
        "camera_yaw_deg",
        "number",
        lambda v: _finite(v) and -90.0 <= v <= 90.0,
        "a yaw against the array in [-90, 90] deg",
        0.0,
    ),
    _Key(
        "camera.lens_distortion",
        "camera_lens_distortion",
        "number",
        lambda v: _finite(v) and abs(v) <= MAX_LENS_DISTORTION,
        f"a division-model coefficient in [-{MAX_LENS_DISTORTION:g}, {MAX_LENS_DISTORTION:g}]",
        0.0,
    ),
    _Key(
        "camera.offset_m",
        "camera_offset_bs_m",
        "numbers3",
        lambda v: all(_finite(x) for x in v),
        "3 finite numbers [m] (boresight, left, up)",
        (0.0, 0.0, 0.0),
    ),
    _Key(
        "array.num_antennas",
        "num_antennas",
        "int",
        lambda v: v > 0,
        "a positive integer",
        NUM_ANTENNAS,
    ),
    _Key(
        "array.spacing_wavelengths",
        "spacing_wavelengths",
        "number",
        lambda v: _finite(v) and v > 0.0,
        "a positive spacing [wavelengths]",
        ELEMENT_SPACING_WAVELENGTHS,
    ),
    _Key(
        "array.element_pattern",
        "element_pattern",
        "str",
        lambda v: v in ELEMENT_PATTERNS,
        f"one of {list(ELEMENT_PATTERNS)}",
        "tr38901",
    ),
    _Key(
        "array.carrier_frequency_hz",
        "carrier_frequency_hz",
        "number",
        lambda v: _finite(v) and v > 0.0,
        "a positive frequency [Hz]",
        CARRIER_FREQUENCY_HZ,
    ),
    _Key(
        "codebook.l2.num_beams",
        "l2_num_beams",
        "int",
        lambda v: v > 0,
        "a positive integer",
        NUM_L2_BEAMS,
    ),
    _Key(
        "codebook.l2.model",
        "l2_model",
        "str",
        lambda v: v in L2_CODEBOOK_MODELS,
        f"one of {list(L2_CODEBOOK_MODELS)}",
        "deepsense",
    ),
    _Key(
        "codebook.l2.span_deg",
        "l2_span_deg",
        "numbers2",
        lambda v: all(_finite(x) for x in v) and -90.0 < v[0] < v[1] < 90.0,
        "[min, max] with -90 < min < max < 90 deg",
        None,  # the model's own span (Site.__post_init__)
    ),
    _Key(
        "codebook.l2.spacing",
        "l2_spacing",
        "str",
        lambda v: v in ("angle", "sine"),
        "one of ['angle', 'sine']",
        "angle",
    ),
    _Key(
        "codebook.l2.steering_offsets_deg",
        "l2_steering_offsets_deg",
        "numbers",
        lambda v: all(_finite(x) and abs(x) <= MAX_BEAM_OFFSET_DEG for x in v),
        f"a list of steering offsets in [-{MAX_BEAM_OFFSET_DEG:g}, {MAX_BEAM_OFFSET_DEG:g}] deg, "
        "one per L2 beam (or none)",
        (),
    ),
    _Key(
        "codebook.l2.gain_offsets_db",
        "l2_gain_offsets_db",
        "numbers",
        lambda v: all(_finite(x) and abs(x) <= MAX_BEAM_GAIN_OFFSET_DB for x in v),
        f"a list of gains in [-{MAX_BEAM_GAIN_OFFSET_DB:g}, {MAX_BEAM_GAIN_OFFSET_DB:g}] dB, "
        "one per L2 beam (or none)",
        (),
    ),
    _Key(
        "codebook.l1.num_beams",
        "l1_num_beams",
        "int",
        lambda v: v > 0,
        "a positive integer",
        NUM_L1_BEAMS,
    ),
    _Key(
        "codebook.l1.subarray_elements",
        "l1_subarray_elements",
        "int",
        lambda v: v > 0,
        "a positive integer (at most array.num_antennas)",
        L1_SUBARRAY_ELEMENTS,
    ),
    _Key(
        "ue.antenna_height_m",
        "ue_antenna_height_m",
        "number",
        lambda v: _finite(v) and v >= 0.0,
        "a finite height >= 0 m",
        UE_ANTENNA_HEIGHT_M,
    ),
    _Key(
        "ue.gps_sigma_m",
        "ue_gps_sigma_m",
        "number",
        lambda v: _finite(v) and v >= 0.0,
        "a finite standard deviation >= 0 m",
        UE_GPS_SIGMA_M,
    ),
    _Key(
        "ue.gps_lag_s",
        "ue_gps_lag_s",
        "number",
        lambda v: _finite(v) and abs(v) <= 1.0,
        "a lag in [-1, 1] s",
        0.0,
    ),
)

#: ``codebook.patterns_file`` is handled apart: it is a path, relative to the site file.
_PATTERNS_KEY = "codebook.patterns_file"
_TOP_KEYS = ("format", "name", "bs", "camera", "array", "codebook", "ue")
_SECTIONS = ("bs", "camera", "array", "codebook", "codebook.l2", "codebook.l1", "ue")


def _normalise(value: Any, kind: str) -> Any:
    """Coerce a Python value to the key's canonical type; raise TypeError/ValueError if it can't."""
    if kind == "str":
        if not isinstance(value, str):
            raise TypeError
        return value
    if isinstance(value, (bool, np.bool_)):
        raise TypeError
    if kind == "int":
        if isinstance(value, (int, np.integer)):
            return int(value)
        raise TypeError
    if kind == "number":
        if isinstance(value, (int, float, np.integer, np.floating)):
            return float(value)
        raise TypeError
    if kind == "numbers":
        if isinstance(value, (str, bytes, Mapping)):
            raise TypeError
        return tuple(_normalise(x, "number") for x in value)
    size = 2 if kind == "numbers2" else 3
    if isinstance(value, (str, bytes)):
        raise TypeError
    seq = tuple(value)
    if len(seq) != size:
        raise TypeError
    return tuple(_normalise(x, "number") for x in seq)


def _describe_kind(kind: str) -> str:
    return {
        "str": "a string",
        "int": "an integer",
        "number": "a number",
        "numbers": "a list of numbers",
        "numbers2": "a list of 2 numbers",
        "numbers3": "a list of 3 numbers",
    }[kind]


# --- Structure ----------------------------------------------------------------------------------


def _get(d: Mapping[str, Any], path: str) -> Any:
    node: Any = d
    for part in path.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _check_structure(d: Any, source: str) -> None:
    """Sections are dicts and hold only known keys."""
    if not isinstance(d, Mapping):
        raise ValueError(
            f"{source}: expected a JSON object at the top level, got {type(d).__name__}"
        )
    known: dict[str, set[str]] = {"": set(_TOP_KEYS)}
    for key in (*_KEYS, _Key(_PATTERNS_KEY, "", "str", bool, "")):
        *sections, leaf = key.path.split(".")
        known.setdefault(".".join(sections), set()).add(leaf)
    for sec in _SECTIONS:
        parent, _, leaf = sec.rpartition(".")
        known.setdefault(parent, set()).add(leaf)
    for sec_path in ("", *_SECTIONS):
        node = d if sec_path == "" else _get(d, sec_path)
        if node is _MISSING:
            continue
        if not isinstance(node, Mapping):
            raise ValueError(
                f"{source}: key '{sec_path}': expected an object (JSON dict), "
                f"got {type(node).__name__} {node!r}"
            )
        for k in node:
            if k not in known[sec_path]:
                full = f"{sec_path}.{k}" if sec_path else str(k)
                expected = ", ".join(
                    f"'{sec_path}.{e}'" if sec_path else f"'{e}'" for e in sorted(known[sec_path])
                )
                raise ValueError(f"{source}: unknown key '{full}'; expected one of {expected}")
