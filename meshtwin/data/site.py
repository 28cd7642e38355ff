"""The site file: what the DeepSense 6G data does not record about a base station.

Real DeepSense 6G scenarios hold the BS's GPS fix but no heading, no height, no camera
calibration and no beam patterns; a *site file* supplies them. Synthetic scenarios write one
beside their data (``<scenario>/site.json``).

Schema (JSON, ``"format": "meshtwin-site/2"``)::

    {
      "format": "meshtwin-site/2",           # optional; "meshtwin-site/1" is read too
      "name": "scenario31",                  # required
      "bs": {
        "latitude_deg": 33.42031,            # required, WGS-84, in [-90, 90]
        "longitude_deg": -111.92911,         # required, WGS-84, in [-180, 180]
        "height_m": 5.0,                     # required, array centre above the ground, >= 0
        "heading_deg": 90.0                  # required, compass bearing of the boresight
      },
      "camera": {
        "width_px": 960, "height_px": 540,   # image size
        "hfov_deg": 110.0,                   # horizontal field of view, in (0, 180)
        "tilt_deg": 0.0,                     # down-tilt, in [-90, 90]
        "roll_deg": 0.0,                     # roll, clockwise seen from behind the camera
        "yaw_deg": 0.0,                      # optical axis against the boresight, ccw, [-90, 90]
        "lens_distortion": 0.0,              # radial distortion, division model, [-0.5, 0.5]
        "offset_m": [0.0, 0.0, 0.0]          # camera centre in the BS frame (boresight, left, up)
      },
      "array": {
        "num_antennas": 16, "spacing_wavelengths": 0.5,
        "element_pattern": "tr38901",        # or "iso"
        "carrier_frequency_hz": 60e9
      },
      "codebook": {
        "l2": {"model": "deepsense",         # or "3gpp" (see below)
               "num_beams": 64, "span_deg": [-49.0, 35.0],  # default: the model's span
               "spacing": "angle",           # or "sine" (3gpp model only)
               "steering_offsets_deg": [],   # per beam, off the model (a calibrated site)
               "gain_offsets_db": []},       # per beam, off the model (a calibrated site)
        "l1": {"num_beams": 6, "subarray_elements": 4},
        "patterns_file": "patterns.npz"      # optional, relative to the site file
      },
      "ue": {"antenna_height_m": 1.6,        # antenna above the ground
             "gps_sigma_m": 0.5,             # GPS error, one sigma per horizontal axis
             "gps_lag_s": 0.0}               # how long a fix lags its beam measurement, [-1, 1]
    }

Every key but ``name`` and the four ``bs`` keys is optional and defaults to
:mod:`meshtwin.constants` (the values shown). Unknown keys are rejected, named by their dotted
path (``camera.fov``). The L1 codebook spans the same ``span_deg`` as the L2 codebook. With
``patterns_file`` (read by :func:`meshtwin.beams.load_patterns`) the L2 codebook holds the measured
patterns instead of synthetic ones, and the file must hold ``codebook.l2.num_beams`` patterns;
weights are fitted to them (:func:`meshtwin.beams.hardware.fit_weights`) so that the synthetic
generator and the mesh twin form coherent beam powers with the same patterns.

The L2 ``model`` is ``"deepsense"`` (default: beams shaped like the DeepSense testbed's measured
codebook, steering over -49..+35 deg, ``docs/codebook.md``) or ``"3gpp"`` (uniform-weight beams
over -50..+50 deg with the 3GPP element pattern, the codebook of releases before format 2). A
``meshtwin-site/1`` file without ``codebook.l2.model`` means ``"3gpp"``: that was its codebook.

Frames: the world ENU frame's origin is the ground point below the BS, so the BS sits at
(0, 0, height_m); the camera shares the BS heading turned by its ``yaw_deg``, adds its tilt and
roll and sits at the BS position plus ``offset_m`` expressed in the BS frame
(:meth:`meshtwin.camera.Camera.on_bs`). A nominal site (what an operator knows) has
``yaw_deg`` and ``gps_lag_s`` 0; ``meshtwin calibrate`` writes a calibrated site with their
estimates and a corrected heading.

``codebook.l2.steering_offsets_deg`` and ``gain_offsets_db`` (both empty, or one value per L2
beam) turn the model's beams into the hardware's: beam k steered by its offset and scaled by its
gain (:func:`meshtwin.beams.codebook.steered_weights`); ``meshtwin calibrate`` estimates them.

``lens_distortion`` is the coefficient c of the one-parameter division model
(:func:`meshtwin.camera.undistort_division`; negative: barrel). Where it is not 0, every image
and every perception of the site is first moved onto the ideal pinhole grid
(:mod:`meshtwin.perception.undistort`), so that the twin's back-projection holds.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from meshtwin._io import atomic_write, read_json
from meshtwin.beams.codebook import (
    Codebook,
    array_patterns,
    l1_codebook,
    l2_codebook,
    load_patterns,
    steered_weights,
)
from meshtwin.beams.hardware import deepsense_l2_codebook, fit_weights
from meshtwin.camera import BSPose, Camera, CameraIntrinsics
from meshtwin.constants import (
    CAMERA_HFOV_DEG,
    CARRIER_FREQUENCY_HZ,
    CODEBOOK_SPAN_DEG,
    DEEPSENSE_STEERING_SPAN_DEG,
    ELEMENT_SPACING_WAVELENGTHS,
    IMAGE_HEIGHT_PX,
    IMAGE_WIDTH_PX,
    L1_SUBARRAY_ELEMENTS,
    NUM_ANTENNAS,
    NUM_L1_BEAMS,
    NUM_L2_BEAMS,
    UE_ANTENNA_HEIGHT_M,
    UE_GPS_SIGMA_M,
)
from meshtwin.data._site_schema import (
    _KEYS,
    _MISSING,
    _PATTERNS_KEY,
    _check_structure,
    _describe_kind,
    _get,
    _normalise,
)

__all__ = ["SITE_FORMAT", "Site", "load_site", "save_site", "site_from_dict"]

#: Value of the site file's ``format`` key.
SITE_FORMAT = "meshtwin-site/2"

#: Earlier formats still read: format 1 had only the 3GPP codebook.
_OLD_FORMATS = {"meshtwin-site/1": {"codebook.l2.model": "3gpp"}}


# --- Site ---------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Site:
    """A base-station site: GPS fix, pose, camera, array and codebooks.

    The init fields are the site file's parameters (see the module docstring for their keys and
    defaults); :attr:`bs`, :attr:`camera`, :attr:`l2` and :attr:`l1` are built from them on
    construction (``dataclasses.replace`` rebuilds them). Two sites are equal when their parameters
    are.

    Attributes
    ----------
    name : str
        Site (scenario) name.
    bs_latitude_deg, bs_longitude_deg : float
        WGS-84 GPS fix of the BS [deg]; the world ENU frame's origin is the ground below it.
    bs_height_m : float
        Height of the array centre above the ground [m].
    bs_heading_deg : float
        Compass bearing of the boresight [deg], clockwise from north.
    image_width_px, image_height_px : int
        Camera image size [px].
    hfov_deg : float
        Camera horizontal field of view [deg].
    camera_tilt_deg, camera_roll_deg : float
        Camera down-tilt and roll [deg] relative to the BS frame.
    camera_offset_bs_m : tuple of 3 float
        Camera centre relative to the array centre in the BS frame (boresight, left, up) [m].
    num_antennas : int
        ULA size N.
    spacing_wavelengths : float
        Element spacing [wavelengths].
    element_pattern : {"tr38901", "iso"}
        Element pattern multiplied into the synthetic beam patterns.
    carrier_frequency_hz : float
        Carrier frequency [Hz].
    l2_num_beams : int
        Number of L2 beams.
    l2_model : {"deepsense", "3gpp"}
        L2 codebook model (ignored with ``patterns_path``).
    l2_span_deg : tuple of 2 float or None
        Steering directions of the first and last (regular) L2 beam [deg]; also the L1 sectors'
        span. None: the model's span (-49..35 deg for deepsense, -50..50 deg for 3gpp).
    l2_spacing : {"angle", "sine"}
        L2 steering directions equally spaced in angle or in sine.
    l1_num_beams, l1_subarray_elements : int
        Number of L1 beams and active elements of their sub-array.
    patterns_path : Path or None
        Measured L2 beam patterns (absolute path; ``.npz`` or ``.csv``), or None for synthetic
        patterns.
    ue_antenna_height_m : float
        UE antenna height above the ground [m].
    ue_gps_sigma_m : float
        Standard deviation of the UE's GPS fixes per horizontal axis [m] (the receiver's
        accuracy; synthetic sites write their receiver class's specification).
    camera_yaw_deg : float
        Yaw of the camera's optical axis against the array's boresight [deg],
        counter-clockwise seen from above (0: aligned, as a nominal site assumes; a calibrated
        site, ``meshtwin calibrate``, holds its estimate).
    ue_gps_lag_s : float
        How long a UE GPS fix lags behind the beam measurement it is recorded with [s] (0 in a
        nominal site; a calibrated site holds its estimate).
    camera_lens_distortion : float
        The camera lens's radial distortion, the coefficient of the division model
        (dimensionless; 0: a pinhole camera). Images and perceptions are undistorted with it
        before the twin is built.
    l2_steering_offsets_deg, l2_gain_offsets_db : tuple of float
        Per L2 beam, its steering offset [deg] and power gain [dB] off the model (both empty:
        the model itself; else ``l2_num_beams`` values each).
    bs : BSPose
        Derived: position (0, 0, bs_height_m) [m] and heading ``bs_heading_deg``.
    camera : Camera
        Derived: intrinsics from the image size and field of view, pose on the BS.
    l2, l1 : Codebook
        Derived: the narrow and wide codebooks (``l2.patterns`` shape (l2_num_beams, 180)).
    """

    name: str
    bs_latitude_deg: float
    bs_longitude_deg: float
    bs_height_m: float
    bs_heading_deg: float
    image_width_px: int = IMAGE_WIDTH_PX
    image_height_px: int = IMAGE_HEIGHT_PX
    hfov_deg: float = CAMERA_HFOV_DEG
    camera_tilt_deg: float = 0.0
    camera_roll_deg: float = 0.0
    camera_offset_bs_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    num_antennas: int = NUM_ANTENNAS
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS
    element_pattern: str = "tr38901"
    carrier_frequency_hz: float = CARRIER_FREQUENCY_HZ
    l2_num_beams: int = NUM_L2_BEAMS
    l2_model: str = "deepsense"
    l2_span_deg: tuple[float, float] | None = None
    l2_spacing: str = "angle"
    l1_num_beams: int = NUM_L1_BEAMS
    l1_subarray_elements: int = L1_SUBARRAY_ELEMENTS
    patterns_path: Path | None = None
    ue_antenna_height_m: float = UE_ANTENNA_HEIGHT_M
    ue_gps_sigma_m: float = UE_GPS_SIGMA_M
    camera_yaw_deg: float = 0.0
    ue_gps_lag_s: float = 0.0
    camera_lens_distortion: float = 0.0
    l2_steering_offsets_deg: tuple[float, ...] = ()
    l2_gain_offsets_db: tuple[float, ...] = ()
    bs: BSPose = dataclasses.field(init=False, repr=False, compare=False)
    camera: Camera = dataclasses.field(init=False, repr=False, compare=False)
    l2: Codebook = dataclasses.field(init=False, repr=False, compare=False)
    l1: Codebook = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.l2_span_deg is None:
            span = (
                DEEPSENSE_STEERING_SPAN_DEG if self.l2_model == "deepsense" else CODEBOOK_SPAN_DEG
            )
            object.__setattr__(self, "l2_span_deg", span)
        for key in _KEYS:
            value = getattr(self, key.field)
            try:
                norm = _normalise(value, key.kind)
            except (TypeError, ValueError):
                raise ValueError(
                    f"Site.{key.field}: expected {_describe_kind(key.kind)}, got {value!r}"
                ) from None
            if not key.ok(norm):
                raise ValueError(f"Site.{key.field}: expected {key.expected}, got {value!r}")
            object.__setattr__(self, key.field, norm)
        if self.l1_subarray_elements > self.num_antennas:
            raise ValueError(
                f"Site.l1_subarray_elements: expected at most num_antennas={self.num_antennas}, "
                f"got {self.l1_subarray_elements}"
            )
        offsets = (len(self.l2_steering_offsets_deg), len(self.l2_gain_offsets_db))
        if offsets not in ((0, 0), (self.l2_num_beams, self.l2_num_beams)):
            raise ValueError(
                "Site.l2_steering_offsets_deg, l2_gain_offsets_db: expected none or "
                f"l2_num_beams={self.l2_num_beams} values each, got {offsets[0]} and {offsets[1]}"
            )
        if self.patterns_path is not None:
            object.__setattr__(self, "patterns_path", Path(os.path.abspath(self.patterns_path)))
        bs = BSPose(position_m=(0.0, 0.0, self.bs_height_m), heading_deg=self.bs_heading_deg)
        intrinsics = CameraIntrinsics.from_fov(
            self.image_width_px, self.image_height_px, self.hfov_deg
        )
        camera = Camera.on_bs(
            bs,
            intrinsics,
            self.camera_tilt_deg,
            self.camera_roll_deg,
            self.camera_offset_bs_m,
            yaw_deg=self.camera_yaw_deg,
        )
        object.__setattr__(self, "bs", bs)
        object.__setattr__(self, "camera", camera)
        object.__setattr__(self, "l2", self._build_l2())
        object.__setattr__(
            self,
            "l1",
            l1_codebook(
                self.l1_num_beams,
                self.l2_span_deg,
                self.num_antennas,
                self.l1_subarray_elements,
                self.spacing_wavelengths,
                self.element_pattern,
            ),
        )

    def _build_l2(self) -> Codebook:
        model = self._model_l2()
        if not self.l2_steering_offsets_deg:
            return model
        w = steered_weights(
            model.weights,
            model.steering_deg,
            self.l2_steering_offsets_deg,
            self.l2_gain_offsets_db,
            self.num_antennas,
            self.spacing_wavelengths,
        )
        patterns = array_patterns(w, self.spacing_wavelengths, self.element_pattern)
        return Codebook(model.name, model.steering_deg, patterns, w)

    def _model_l2(self) -> Codebook:
        if self.patterns_path is not None:
            return _measured_l2(
                self.patterns_path,
                self.l2_num_beams,
                self.num_antennas,
                self.spacing_wavelengths,
                self.element_pattern,
            )
        if self.l2_model == "deepsense":
            return deepsense_l2_codebook(
                self.l2_num_beams,
                self.l2_span_deg,
                num_antennas=self.num_antennas,
                spacing_wavelengths=self.spacing_wavelengths,
                element_pattern=self.element_pattern,
            )
        return l2_codebook(
            self.l2_num_beams,
            self.l2_span_deg,
            self.num_antennas,
            self.spacing_wavelengths,
            self.l2_spacing,
            self.element_pattern,
        )

    @property
    def bs_latlon_deg(self) -> tuple[float, float]:
        """(latitude, longitude) of the BS [deg]."""
        return (self.bs_latitude_deg, self.bs_longitude_deg)

    def to_dict(self, base_dir: str | os.PathLike[str] | None = None) -> dict[str, Any]:
        """The site as the JSON-ready dict of the site file, every key written out.

        Parameters
        ----------
        base_dir : path-like, optional
            Folder of the site file: ``patterns_file`` is written relative to it. Without it, the
            absolute path is written.
        """
        out: dict[str, Any] = {"format": SITE_FORMAT}
        for key in _KEYS:
            value = getattr(self, key.field)
            if isinstance(value, tuple):
                value = list(value)
            *sections, leaf = key.path.split(".")
            node = out
            for s in sections:
                node = node.setdefault(s, {})
            node[leaf] = value
        if self.patterns_path is not None:
            path = str(self.patterns_path)
            if base_dir is not None:
                path = os.path.relpath(self.patterns_path, os.path.abspath(base_dir))
            out["codebook"]["patterns_file"] = Path(path).as_posix()
        return out


def _measured_l2(
    path: Path, num_beams: int, num_antennas: int, spacing: float, element_pattern: str
) -> Codebook:
    """The L2 codebook of a patterns file, with weights fitted to its patterns (cached by the
    file's content, since the fit takes seconds)."""
    codebook = load_patterns(path, name="L2")
    if codebook.num_beams != num_beams:
        raise ValueError(
            f"{path}: expected {num_beams} beam patterns (codebook.l2.num_beams), "
            f"got {codebook.num_beams}"
        )
    key = (
        hashlib.sha256(np.ascontiguousarray(codebook.patterns).tobytes()).hexdigest(),
        num_antennas,
        spacing,
        element_pattern,
    )
    if key not in _FITTED_WEIGHTS:
        _FITTED_WEIGHTS[key] = fit_weights(
            codebook.patterns, num_antennas, spacing, element_pattern
        )
    weights, _ = _FITTED_WEIGHTS[key]
    return Codebook("L2", codebook.steering_deg, codebook.patterns, weights)


#: Weights fitted to measured patterns in this process: {(sha256, N, d, element): (w, error)}.
_FITTED_WEIGHTS: dict = {}


# --- Parsing ------------------------------------------------------------------------------------


def site_from_dict(
    d: Mapping[str, Any], source: str = "site", base_dir: str | os.PathLike[str] | None = None
) -> Site:
    """Build a :class:`Site` from the site file's dict (see the module docstring).

    Parameters
    ----------
    d : mapping
        The parsed JSON.
    source : str
        Name used in error messages (typically the file name).
    base_dir : path-like, optional
        Folder that a relative ``codebook.patterns_file`` is relative to (the site file's folder);
        the current folder when omitted.

    Raises
    ------
    ValueError
        For a wrong format, an unknown or missing key, a wrong type or an invalid value, naming the
        key's dotted path, what was expected and what was received.
    FileNotFoundError
        When ``codebook.patterns_file`` does not exist.
    """
    _check_structure(d, source)
    fmt = d.get("format", SITE_FORMAT)
    if fmt != SITE_FORMAT and fmt not in _OLD_FORMATS:
        raise ValueError(
            f"{source}: key 'format': expected {SITE_FORMAT!r} (or one of "
            f"{sorted(_OLD_FORMATS)}), got {fmt!r}"
        )
    implied = _OLD_FORMATS.get(fmt, {})
    fields: dict[str, Any] = {}
    for key in _KEYS:
        raw = _get(d, key.path)
        if raw is _MISSING and key.path in implied:
            raw = implied[key.path]
        if raw is _MISSING:
            if key.default is _MISSING:
                raise ValueError(f"{source}: missing required key '{key.path}'")
            continue
        try:
            value = _normalise(raw, key.kind)
        except (TypeError, ValueError):
            raise ValueError(
                f"{source}: key '{key.path}': expected {_describe_kind(key.kind)}, "
                f"got {type(raw).__name__} {raw!r}"
            ) from None
        if not key.ok(value):
            raise ValueError(f"{source}: key '{key.path}': expected {key.expected}, got {raw!r}")
        fields[key.field] = value
    n_ant = fields.get("num_antennas", NUM_ANTENNAS)
    m_sub = fields.get("l1_subarray_elements", L1_SUBARRAY_ELEMENTS)
    if m_sub > n_ant:
        raise ValueError(
            f"{source}: key 'codebook.l1.subarray_elements': expected at most "
            f"array.num_antennas={n_ant}, got {m_sub}"
        )
    n_beams = fields.get("l2_num_beams", NUM_L2_BEAMS)
    for key in ("steering_offsets_deg", "gain_offsets_db"):
        n = len(fields.get(f"l2_{key}", ()))
        if n not in (0, n_beams):
            raise ValueError(
                f"{source}: key 'codebook.l2.{key}': expected none or one value per beam "
                f"(codebook.l2.num_beams={n_beams}), got {n}"
            )
    if len(fields.get("l2_steering_offsets_deg", ())) != len(fields.get("l2_gain_offsets_db", ())):
        raise ValueError(
            f"{source}: keys 'codebook.l2.steering_offsets_deg' and 'gain_offsets_db': give both "
            "or neither"
        )
    patterns = _get(d, _PATTERNS_KEY)
    if patterns is not _MISSING and patterns is not None:
        if not isinstance(patterns, str) or patterns == "":
            raise ValueError(
                f"{source}: key '{_PATTERNS_KEY}': expected a non-empty path string or null, "
                f"got {patterns!r}"
            )
        p = Path(patterns)
        if not p.is_absolute():
            p = Path(base_dir if base_dir is not None else ".") / p
        if not p.is_file():
            raise FileNotFoundError(
                f"{source}: key '{_PATTERNS_KEY}': beam pattern file {str(p)!r} does not exist"
            )
        fields["patterns_path"] = p
    try:
        return Site(**fields)
    except ValueError as err:
        raise ValueError(f"{source}: {err}") from None


def load_site(path: str | os.PathLike[str]) -> Site:
    """Read a site file (JSON, schema in the module docstring).

    Raises
    ------
    FileNotFoundError
        When the file (or its ``patterns_file``) does not exist.
    ValueError
        When it is not valid JSON or does not follow the schema; the message names the file and key.
    """
    p = Path(path)
    d = read_json(p, "site file")
    return site_from_dict(d, source=str(p), base_dir=p.parent)


def save_site(site: Site, path: str | os.PathLike[str]) -> Path:
    """Write a site file atomically; :func:`load_site` gives back an equal :class:`Site`.

    A measured-patterns file is referenced relative to the site file's folder (it is not copied).

    Returns
    -------
    Path
        ``path``.
    """
    if not isinstance(site, Site):
        raise ValueError(f"save_site(site): expected a Site, got {type(site).__name__}")
    p = Path(path)
    text = json.dumps(site.to_dict(base_dir=p.parent), indent=2, allow_nan=False) + "\n"
    with atomic_write(p) as f:
        f.write(text)
    return p
