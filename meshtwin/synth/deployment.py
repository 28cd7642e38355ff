"""Real-deployment errors of a synthetic site: how the installed hardware differs from what its
operator knows.

The site file that the generator writes beside the data (``site.json``, :func:`site_for`) holds
only the nominal site: the planned BS heading, the nominal camera mounting, the codebook model
and the GPS receiver's specified sigma. The generator itself simulates the installed site,
which differs from it by the errors of the scenario's ``errors`` section
(:class:`DeploymentErrors`, magnitudes and their sources in ``scenes/README.md``):

* **BS heading**: the installed boresight is the nominal heading plus an offset (the whole BS,
  array and camera, turned by it);
* **camera against array**: the camera's optical axis is turned by a yaw and a pitch against
  the array's boresight (positive yaw: counter-clockwise seen from above, like an azimuth;
  positive pitch: more down-tilt);
* **lens distortion**: the renders carry an uncorrected radial distortion, the one-parameter
  division model :func:`meshtwin.camera.undistort_division`;
* **GPS time offset**: a fix is the GPS antenna's position ``lag`` seconds before its beam
  measurement (a fixed lag per scenario plus a per-fix jitter), at the UE's constant speed;
* **hardware codebook against its model**: each true beam is the model beam steered by a
  per-beam offset and scaled by a per-beam gain ripple (:func:`installed_weights`).

The values of one world are drawn from the scenario's seed (:func:`draw_truth`), so that the
evaluation worlds (other seeds) hold other offsets than the development worlds. They are written
into a ground-truth sidecar of the dataset (:data:`TRUTH_FILE`, :func:`write_truth`), which only
the ceiling, the true-world reference and diagnostic rows read; the twin never does.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin._io import atomic_write, read_json
from meshtwin.constants import MAX_LENS_DISTORTION
from meshtwin.synth._checks import ScenarioError, check_in

__all__ = [
    "TRUTH_FILE",
    "DeploymentErrors",
    "DeploymentTruth",
    "draw_truth",
    "fix_lag_s",
    "fix_position",
    "installed_camera",
    "installed_heading_deg",
    "installed_weights",
    "read_truth",
    "write_truth",
]

#: The ground-truth sidecar of a dataset's deployment errors, relative to the dataset folder
#: (beside the per-sample sidecars of ``ground_truth/``).
TRUTH_FILE = "ground_truth/deployment.json"

#: Schema bounds of the ``errors`` keys: wide enough for any installation a user may want to
#: model, narrow enough to catch a unit slip (radians for degrees, milliseconds for seconds).
MAX_HEADING_OFFSET_DEG = 20.0
MAX_CAMERA_OFFSET_DEG = 10.0
MAX_GPS_LAG_S = 1.0
MAX_BEAM_STEERING_SIGMA_DEG = 5.0
MAX_BEAM_GAIN_RIPPLE_DB = 6.0

#: Entry of the scenario seed's SeedSequence that draws the deployment errors (the generator's
#: other draws use 1-6, the vehicle sizes 7, the antenna mounts 8, the lag jitter 10).
_TRUTH_STREAM = 9


@dataclasses.dataclass(frozen=True)
class DeploymentErrors:
    """The ``errors`` section of a scenario: the magnitudes of the deployment errors.

    Every default is 0 (no error), so scenario files without the section load as before.

    Attributes
    ----------
    bs_heading_max_deg : float
        The installed heading is the nominal one plus an offset drawn uniformly in +-this [deg].
    camera_yaw_max_deg, camera_pitch_max_deg : float
        The camera's yaw and pitch against the array, each drawn uniformly in +-this [deg].
    lens_distortion : float
        Division-model coefficient of the renders (dimensionless, on image coordinates
        normalised by the focal length; negative: barrel distortion).
    gps_lag_s : (float, float)
        The fixed lag of the GPS fixes behind their beam measurements is drawn uniformly in
        [min, max] [s].
    gps_lag_jitter_s : float
        Standard deviation of each fix's lag about the fixed one [s].
    beam_steering_sigma_deg : float
        Standard deviation of each true beam's steering offset from its model beam [deg].
    beam_gain_ripple_db : float
        Standard deviation of each true beam's gain about its model beam's [dB].
    """

    bs_heading_max_deg: float = 0.0
    camera_yaw_max_deg: float = 0.0
    camera_pitch_max_deg: float = 0.0
    lens_distortion: float = 0.0
    gps_lag_s: tuple[float, float] = (0.0, 0.0)
    gps_lag_jitter_s: float = 0.0
    beam_steering_sigma_deg: float = 0.0
    beam_gain_ripple_db: float = 0.0

    def check(self, path: str) -> None:
        check_in(self.bs_heading_max_deg, 0.0, MAX_HEADING_OFFSET_DEG, f"{path}.bs_heading_max_deg")
        for key in ("camera_yaw_max_deg", "camera_pitch_max_deg"):
            check_in(getattr(self, key), 0.0, MAX_CAMERA_OFFSET_DEG, f"{path}.{key}")
        check_in(
            self.lens_distortion,
            -MAX_LENS_DISTORTION,
            MAX_LENS_DISTORTION,
            f"{path}.lens_distortion",
        )
        lo, hi = self.gps_lag_s
        if not 0.0 <= lo <= hi <= MAX_GPS_LAG_S:
            raise ScenarioError(
                f"{path}.gps_lag_s: expected [min, max] with 0 <= min <= max <= {MAX_GPS_LAG_S} s, "
                f"got {list(self.gps_lag_s)}"
            )
        check_in(self.gps_lag_jitter_s, 0.0, MAX_GPS_LAG_S, f"{path}.gps_lag_jitter_s")
        check_in(
            self.beam_steering_sigma_deg,
            0.0,
            MAX_BEAM_STEERING_SIGMA_DEG,
            f"{path}.beam_steering_sigma_deg",
        )
        check_in(
            self.beam_gain_ripple_db, 0.0, MAX_BEAM_GAIN_RIPPLE_DB, f"{path}.beam_gain_ripple_db"
        )


@dataclasses.dataclass(frozen=True, eq=False)
class DeploymentTruth:
    """The deployment errors of one synthetic world (drawn by :func:`draw_truth`; compared by
    :meth:`to_dict`, as its arrays have no truth value).

    Attributes
    ----------
    heading_offset_deg : float
        Installed minus nominal BS heading [deg] (a compass bearing: clockwise).
    camera_yaw_deg, camera_pitch_deg : float
        The camera's yaw (counter-clockwise) and pitch (down) against the array [deg].
    lens_distortion : float
        Division-model coefficient of the renders.
    gps_lag_s : float
        Fixed lag of the GPS fixes behind their beam measurements [s].
    gps_lag_jitter_s : float
        Standard deviation of each fix's lag about it [s].
    beam_steering_offset_deg : ndarray, shape (num_beams,)
        Each true L2 beam's steering offset from its model beam [deg], counter-clockwise.
    beam_gain_db : ndarray, shape (num_beams,)
        Each true L2 beam's gain relative to its model beam's [dB].
    """

    heading_offset_deg: float = 0.0
    camera_yaw_deg: float = 0.0
    camera_pitch_deg: float = 0.0
    lens_distortion: float = 0.0
    gps_lag_s: float = 0.0
    gps_lag_jitter_s: float = 0.0
    beam_steering_offset_deg: NDArray = dataclasses.field(default_factory=lambda: np.zeros(0))
    beam_gain_db: NDArray = dataclasses.field(default_factory=lambda: np.zeros(0))

    def to_dict(self) -> dict:
        """The JSON content of the sidecar."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["beam_steering_offset_deg"] = [float(v) for v in self.beam_steering_offset_deg]
        out["beam_gain_db"] = [float(v) for v in self.beam_gain_db]
        return {k: (float(v) if isinstance(v, float) else v) for k, v in out.items()}

    @classmethod
    def from_dict(cls, data: dict, source: str = "deployment truth") -> DeploymentTruth:
        """Read :meth:`to_dict`'s content back; a clear error for a malformed one."""
        names = {f.name for f in dataclasses.fields(cls)}
        if not isinstance(data, dict) or set(data) != names:
            got = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise ValueError(f"{source}: expected the keys {sorted(names)}, got {got}")
        kw = {}
        for name in names:
            arr = np.asarray(data[name], dtype=np.float64)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{source}: {name} must be finite, got {data[name]!r}")
            kw[name] = arr if name.startswith("beam_") else float(arr)
        return cls(**kw)


def draw_truth(errors: DeploymentErrors, seed: int, num_beams: int) -> DeploymentTruth:
    """The deployment errors of the world with scenario seed ``seed`` (a pure function).

    Parameters
    ----------
    errors : DeploymentErrors
        The magnitudes.
    seed : int
        The scenario's seed.
    num_beams : int
        Beams of the L2 codebook.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _TRUTH_STREAM]))
    # every draw is made whatever the magnitudes, so a magnitude changes only its own error
    u = rng.uniform(-1.0, 1.0, 3)
    lag = rng.uniform(0.0, 1.0)
    steer = rng.normal(0.0, 1.0, num_beams)
    gain = rng.normal(0.0, 1.0, num_beams)
    lo, hi = errors.gps_lag_s
    return DeploymentTruth(
        heading_offset_deg=float(u[0] * errors.bs_heading_max_deg),
        camera_yaw_deg=float(u[1] * errors.camera_yaw_max_deg),
        camera_pitch_deg=float(u[2] * errors.camera_pitch_max_deg),
        lens_distortion=float(errors.lens_distortion),
        gps_lag_s=float(lo + lag * (hi - lo)),
        gps_lag_jitter_s=float(errors.gps_lag_jitter_s),
        beam_steering_offset_deg=steer * errors.beam_steering_sigma_deg,
        beam_gain_db=gain * errors.beam_gain_ripple_db,
    )


def installed_weights(
    weights: ArrayLike,
    steering_deg: ArrayLike,
    truth: DeploymentTruth,
    num_antennas: int,
    spacing_wavelengths: float,
) -> NDArray:
    """The true combining weights of a hardware codebook whose model is ``weights``.

    Beam k is steered from ``steering_deg[k]`` to ``steering_deg[k] + offset_k`` and its power
    scaled by ``10 ** (gain_k / 10)`` (:func:`meshtwin.beams.codebook.steered_weights`).

    Parameters
    ----------
    weights : array_like, shape (num_beams, num_antennas), complex
        The model codebook's weights.
    steering_deg : array_like, shape (num_beams,)
        The model beams' steering angles [deg].
    truth : DeploymentTruth
        Its ``beam_steering_offset_deg`` and ``beam_gain_db`` (empty: no codebook error).
    num_antennas : int
    spacing_wavelengths : float

    Returns
    -------
    ndarray, shape (num_beams, num_antennas), complex
    """
    from meshtwin.beams.codebook import steered_weights

    w = np.asarray(weights, dtype=np.complex128)
    if truth.beam_steering_offset_deg.size == 0:
        return w
    return steered_weights(  # which checks the offsets and gains against the codebook's beams
        w,
        steering_deg,
        truth.beam_steering_offset_deg,
        truth.beam_gain_db,
        num_antennas,
        spacing_wavelengths,
    )


def installed_heading_deg(nominal_heading_deg: float, truth: DeploymentTruth) -> float:
    """The installed BS heading: the nominal one plus the offset (compass bearing) [deg]."""
    return float((nominal_heading_deg + truth.heading_offset_deg) % 360.0)


def installed_camera(site, truth: DeploymentTruth):
    """The camera as installed: on the BS at its installed heading, at the site's nominal
    mounting point (BS frame), turned by the camera's yaw and pitch against the array.

    Parameters
    ----------
    site : meshtwin.data.Site
        The nominal site.
    truth : DeploymentTruth

    Returns
    -------
    meshtwin.camera.Camera
    """
    from meshtwin.camera import BSPose, Camera

    bs = BSPose(site.bs.position_m, installed_heading_deg(site.bs_heading_deg, truth))
    return Camera.on_bs(
        bs,
        site.camera.intrinsics,
        site.camera_tilt_deg + truth.camera_pitch_deg,
        site.camera_roll_deg,
        site.camera_offset_bs_m,
        yaw_deg=site.camera_yaw_deg + truth.camera_yaw_deg,
    )


#: Entry of the scenario seed's SeedSequence that draws each fix's lag jitter (with the sample).
_JITTER_STREAM = 10


def fix_lag_s(truth: DeploymentTruth, seed: int, index: int) -> float:
    """Sample ``index``'s fix lag behind its beam measurement: the fixed lag plus the jitter
    drawn for it (a pure function of the scenario seed and the sample) [s]."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _JITTER_STREAM, int(index)]))
    return float(truth.gps_lag_s + rng.normal(0.0, 1.0) * truth.gps_lag_jitter_s)


def fix_position(
    position_m: ArrayLike, velocity_mps: ArrayLike, truth: DeploymentTruth, seed: int, index: int
) -> NDArray:
    """Where an antenna moving at ``velocity_mps`` (3,) [m/s], at ``position_m`` (3,) [m] at
    the beam measurement, was when sample ``index``'s GPS fix was taken (:func:`fix_lag_s`
    earlier). Without lag the position itself."""
    p = np.asarray(position_m, dtype=np.float64)
    if truth.gps_lag_s == 0.0 and truth.gps_lag_jitter_s == 0.0:
        return p
    return p - fix_lag_s(truth, seed, index) * np.asarray(velocity_mps, dtype=np.float64)


def write_truth(root: str | Path, truth: DeploymentTruth) -> Path:
    """Write the sidecar :data:`TRUTH_FILE` into the dataset folder ``root`` (atomically)."""
    path = Path(root) / TRUTH_FILE
    with atomic_write(path) as fh:
        json.dump(truth.to_dict(), fh, indent=1)
    return path


def read_truth(root: str | Path) -> DeploymentTruth | None:
    """The dataset's deployment errors, or None for a dataset without the sidecar (one written
    before it existed, or a real one)."""
    path = Path(root) / TRUTH_FILE
    if not path.is_file():
        return None
    return DeploymentTruth.from_dict(read_json(path, "deployment truth"), str(path))
