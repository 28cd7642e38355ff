"""Calibrate a site from calibration samples: what ``meshtwin calibrate`` runs.

:func:`calibrate_site` estimates, from the samples it is given and nothing else (their GPS
fixes and the earlier fixes of their passes, their measured L2 powers, their images'
perception), the four deployment errors that a nominal site file leaves out
(:mod:`meshtwin.sitecal.estimate` holds the estimators):

1. per sample, the UE's GPS track (the pass's latest fixes up to the sample, fitted at constant
   velocity, :func:`meshtwin.ue_track.fit_track`) and the azimuth of its position in the
   nominal frame, with its rate of change;
2. per sample, the azimuth at which its measured beam powers peak, kept only where the
   profile is that of one dominant direction (a line of sight:
   :func:`~meshtwin.sitecal.estimate.los_similarity_floor`); the array responds to the cone
   angle sin(az) cos(el), so both sides are compared as cone azimuths
   (:func:`~meshtwin.sitecal.estimate.cone_azimuth_deg`: a UE 6 m away and 2.4 m below the
   array at 30 deg looks like one at 27.6 deg);
3. the heading offset and the GPS lag, by a robust fit of (2) against (1) over the samples;
4. the camera yaw, from the azimuth of the UE's car in the image (the vehicle nearest the
   UE's array azimuth) against that array azimuth (from its beam profile where that is a line
   of sight, else from its corrected track);
5. the camera pitch, from the slope of the ground that the nominal camera back-projects;
6. each L2 beam's steering offset and gain against the site's codebook, from the line-of-sight
   samples of (3) at their corrected track azimuths (:func:`meshtwin.sitecal.codebook.
   fit_codebook`).

:func:`calibrated_site` writes the estimates into a copy of the nominal site.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from meshtwin.camera import depth_to_points, pixel_centres, pixel_to_ray, rotation_camera_to_bs
from meshtwin.classes import VEHICLE_CLASSES
from meshtwin.constants import UE_TRACK_FIXES
from meshtwin.sitecal.codebook import fit_codebook
from meshtwin.sitecal.estimate import (
    beam_azimuths_deg,
    cone_azimuth_deg,
    cone_slope,
    fit_camera_yaw,
    fit_ground_pitch,
    fit_heading_and_lag,
    image_azimuths_deg,
    los_similarity_floor,
    robust_mean,
)

__all__ = [
    "MIN_CALIBRATION_SAMPLES",
    "CalibrationInputError",
    "SiteCalibration",
    "calibrate_site",
    "calibrated_site",
]

#: Fewer calibration samples than this are refused: the heading and lag fit has two unknowns and
#: needs samples from more than one pass, and a robust fit of each estimate needs a few inliers.
MIN_CALIBRATION_SAMPLES = 20

#: Fewer samples in a fit's inlier set than this is "no line-of-sight sample" (heading and lag)
#: or "no UE car seen" (camera yaw): the same floor as :data:`MIN_CALIBRATION_SAMPLES` halved,
#: since a fit leaves out up to about half its samples as outliers.
MIN_FIT_SAMPLES = MIN_CALIBRATION_SAMPLES // 2

#: Time step of the numerical azimuth rate [s] (a UE at 20 m/s moves 2 mm).
RATE_STEP_S = 1e-4

#: Ground points farther than this along the boresight are left out of the pitch fit [m]:
#: the street's near half, where a depth error of a few per cent moves a point by centimetres.
GROUND_MAX_RANGE_M = 30.0

#: Image azimuths of vehicles farther than this from the UE's array azimuth are not its car
#: [deg]: twice the largest camera yaw the scenario schema allows
#: (:data:`meshtwin.synth.deployment.MAX_CAMERA_OFFSET_DEG`).
UE_CAR_GATE_DEG = 20.0


class CalibrationInputError(ValueError):
    """The samples cannot calibrate the site (too few, none in line of sight, other sites)."""


@dataclasses.dataclass(frozen=True)
class SiteCalibration:
    """The estimated deployment errors of a site, each with its standard error.

    Attributes
    ----------
    heading_offset_deg, heading_offset_sigma_deg : float
        Installed minus nominal BS heading (compass bearing, clockwise) [deg].
    gps_lag_s, gps_lag_sigma_s : float
        How long a UE fix lags its beam measurement [s].
    camera_yaw_deg, camera_yaw_sigma_deg : float
        The camera's yaw against the array (counter-clockwise) [deg].
    camera_pitch_deg, camera_pitch_sigma_deg : float
        The camera's down-tilt beyond the nominal one [deg].
    samples : int
        Calibration samples given.
    used : dict
        Samples in each fit's inlier set: ``heading_and_lag``, ``camera_yaw``, ``camera_pitch``;
        and ``codebook_beams``, the beams whose errors were fitted.
    beam_steering_offsets_deg, beam_gain_offsets_db : tuple of float
        Per L2 beam, its steering offset [deg] and gain [dB] against the site's codebook (0 for
        a beam not fitted).
    codebook_residual_db, codebook_model_residual_db : float
        RMS residual in dB of the line-of-sight samples' main-lobe powers with the fitted beams
        and with the site's own (the fit's uncertainty, and what it gained).
    codebook_shrinkage : dict
        The factors the fitted offsets and gains were shrunk by (``offsets``, ``gains``; 1: kept
        whole, 0: the site's beams kept), and the RMS of the beams' standard errors
        (``offset_sigma_deg``, ``gain_sigma_db``).
    """

    heading_offset_deg: float
    heading_offset_sigma_deg: float
    gps_lag_s: float
    gps_lag_sigma_s: float
    camera_yaw_deg: float
    camera_yaw_sigma_deg: float
    camera_pitch_deg: float
    camera_pitch_sigma_deg: float
    samples: int
    used: dict
    beam_steering_offsets_deg: tuple = ()
    beam_gain_offsets_db: tuple = ()
    codebook_residual_db: float = float("nan")
    codebook_model_residual_db: float = float("nan")
    codebook_shrinkage: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict:
        """Plain JSON values (a NaN residual, of a fit without beams, as None)."""
        out = dataclasses.asdict(self)
        for key in ("codebook_residual_db", "codebook_model_residual_db"):
            if not np.isfinite(out[key]):
                out[key] = None
        return out


def _track(ds, row: int, num_fixes: int) -> tuple[NDArray, NDArray] | None:
    """The UE's fitted position (ENU, (2,) [m]) at the row's newest fix and its velocity
    ((2,) [m/s]), or None where the pass has too few fixes for a velocity."""
    from meshtwin.gps import latlon_to_enu
    from meshtwin.ue_track import fit_track, pass_fixes

    _, newest, times, kind = pass_fixes(ds, row, num_fixes)
    if not np.all(np.isfinite(newest)):
        return None
    xy = latlon_to_enu(newest[:, 0], newest[:, 1], *ds.site.bs_latlon_deg)[:, :2]
    if kind != "time_stamp":
        return None  # a lag in seconds needs the fixes' times in seconds
    fit = fit_track(xy, times, ds.site.ue_gps_sigma_m)
    if fit.velocity is None:
        return None
    return fit.position_m, fit.velocity


def _azimuth_deg(site, xy: NDArray) -> NDArray:
    pts = np.concatenate([xy, np.zeros((*xy.shape[:-1], 1))], axis=-1)
    return site.bs.azimuth_deg(pts)


def _gps_azimuths(ds, rows: Sequence[int], num_fixes: int) -> tuple[NDArray, NDArray, NDArray]:
    """Per row: the nominal azimuth of its track position [deg], that azimuth's rate [deg/s],
    and the UE antenna's elevation seen from the array (at the site's nominal UE antenna
    height) [deg]; NaN where the pass has no track."""
    site = ds.site
    az = np.full(len(rows), np.nan)
    rate = np.full(len(rows), np.nan)
    elevation = np.full(len(rows), np.nan)
    for k, r in enumerate(rows):
        track = _track(ds, int(r), num_fixes)
        if track is None:
            continue
        p, v = track
        p = p + v * site.ue_gps_lag_s  # a site calibrated before: the estimate is an increment
        a0, a1 = _azimuth_deg(site, np.stack([p, p + v * RATE_STEP_S]))
        az[k] = a0
        rate[k] = (a1 - a0) / RATE_STEP_S
        drop = site.ue_antenna_height_m - site.bs_height_m
        elevation[k] = np.degrees(np.arctan2(drop, np.hypot(*p)))
    return az, rate, elevation


def _ray_azimuths_deg(site) -> NDArray:
    """Azimuth of every pixel's ray in the array frame, (H, W) [deg], as the site's camera
    (its tilt, roll and yaw) places it."""
    k = site.camera.intrinsics
    rays = (
        pixel_to_ray(pixel_centres(k), k)
        @ rotation_camera_to_bs(site.camera_tilt_deg, site.camera_roll_deg).T
    )
    return np.degrees(np.arctan2(rays[..., 1], rays[..., 0])) + site.camera_yaw_deg


def _ground_points_bs(site, perception) -> NDArray:
    """The ground pixels (no instance, a finite depth) back-projected with the nominal camera
    into the BS frame, (n, 3) [m]."""
    depth = np.asarray(perception.depth_m, dtype=np.float64)
    ground = (perception.instance_id == 0) & np.isfinite(depth) & (depth > 0)
    cam = depth_to_points(depth, site.camera.intrinsics, perception.depth_kind)[ground]
    to_bs = rotation_camera_to_bs(site.camera_tilt_deg, site.camera_roll_deg)
    return cam @ to_bs.T + np.asarray(site.camera_offset_bs_m)


def _ue_car_azimuth(perception, ray_az: NDArray, expected_deg: float) -> float:
    """The image azimuth of the vehicle nearest ``expected_deg`` (NaN: none within
    :data:`UE_CAR_GATE_DEG`)."""
    ids = [i.instance_id for i in perception.instances if i.class_name in VEHICLE_CLASSES]
    if not ids:
        return float("nan")
    az = image_azimuths_deg(perception.instance_id, ids, ray_az)
    near = np.abs(az - expected_deg)
    if not np.any(np.isfinite(near)) or np.nanmin(near) > UE_CAR_GATE_DEG:
        return float("nan")
    return float(az[np.nanargmin(near)])


def _image_estimates(ds, rows, array_az, perception, noise, seed):
    """Per row, the image azimuth of the UE's car (NaN: not found, or no array azimuth to look
    near), and the ground pitches of the images that show enough ground."""
    from meshtwin.sample_twin import sample_perception

    site = ds.site
    ray_az = _ray_azimuths_deg(site)
    img_az = np.full(len(rows), np.nan)
    pitches = []
    for k, r in enumerate(rows):
        p = sample_perception(ds, r, perception, noise, seed)
        if np.isfinite(array_az[k]):
            img_az[k] = _ue_car_azimuth(p, ray_az, array_az[k])
        try:
            pitch, _ = fit_ground_pitch(_ground_points_bs(site, p), GROUND_MAX_RANGE_M)
        except ValueError:
            continue
        pitches.append(pitch)
    return img_az, pitches


def calibrate_site(
    ds,
    rows: Sequence[int],
    perception: str = "oracle",
    noise: str = "mild",
    seed: int = 0,
    num_fixes: int = UE_TRACK_FIXES,
) -> SiteCalibration:
    """Estimate a site's deployment errors from calibration samples.

    Parameters
    ----------
    ds : meshtwin.data.Dataset
        A synthetic dataset with its (nominal) site; its sidecars give the perception.
    rows : sequence of int
        The calibration samples' rows (0-based). Only these samples, and the earlier fixes of
        their passes, are read.
    perception : {"oracle", "noisy"}
        Perception of the images (:func:`meshtwin.sample_twin.sample_perception`).
    noise : str
        Noise preset of the noisy perception.
    seed : int
        Run seed of the noisy perception.
    num_fixes : int
        Fixes of a UE track (:data:`meshtwin.constants.UE_TRACK_FIXES`).

    Raises
    ------
    CalibrationInputError
        Too few samples, or too few in line of sight or with the UE's car in view.
    """
    from meshtwin.beams.codebook import pattern_at
    from meshtwin.beams.hardware import beam_widths_deg

    rows = [int(r) for r in rows]
    if len(rows) < MIN_CALIBRATION_SAMPLES:
        raise CalibrationInputError(
            f"{len(rows)} calibration samples; at least {MIN_CALIBRATION_SAMPLES} are needed"
        )
    site = ds.site
    gps_az, rate, elevation = _gps_azimuths(ds, rows, num_fixes)
    span = (-90.0 + 1.0, 90.0 - 1.0)
    gains = lambda a: pattern_at(site.l2, a)  # noqa: E731
    beam_az, similarity = beam_azimuths_deg(ds.powers[rows], gains, span)
    width = np.min(beam_widths_deg(site.l2, site.spacing_wavelengths, site.element_pattern))
    beam_az[~(similarity >= los_similarity_floor(gains, float(width)))] = np.nan
    # the profile peaks at the wave's cone azimuth: compare like with like
    gps_cone = cone_azimuth_deg(gps_az, elevation)
    try:
        hl = fit_heading_and_lag(beam_az, gps_cone, rate, cone_slope(gps_az, elevation))
    except ValueError:
        hl = None
    if hl is None or np.count_nonzero(hl.inliers) < MIN_FIT_SAMPLES:
        raise CalibrationInputError(
            "no line-of-sight sample to fit the heading and the GPS lag to: fewer than "
            f"{MIN_FIT_SAMPLES} of the {len(rows)} samples have a GPS track and a beam profile "
            "that agree (a blocked or missing line of sight, or passes too short for a track)"
        )
    offset, lag = (float(v) for v in hl.values)
    # the UE in the installed array frame: from its beam profile where that is a line of sight
    # (independent of the heading and lag fit), else from its corrected GPS track
    with np.errstate(invalid="ignore"):
        sine = np.sin(np.radians(beam_az)) / np.cos(np.radians(elevation))
        from_beams = np.degrees(np.arcsin(np.where(np.abs(sine) <= 1.0, sine, np.nan)))
    array_az = np.where(np.isfinite(from_beams), from_beams, gps_az + rate * lag + offset)
    img_az, pitches = _image_estimates(ds, rows, array_az, perception, noise, seed)
    seen = np.isfinite(img_az)
    if np.count_nonzero(seen) < MIN_FIT_SAMPLES:
        raise CalibrationInputError(
            f"the UE's car was found in {np.count_nonzero(seen)} of the {len(rows)} images; "
            f"at least {MIN_FIT_SAMPLES} are needed for the camera yaw"
        )
    yaw = fit_camera_yaw(array_az[seen], img_az[seen])
    if len(pitches) < MIN_FIT_SAMPLES:
        raise CalibrationInputError(
            f"{len(pitches)} of the {len(rows)} images show enough ground for the camera pitch; "
            f"at least {MIN_FIT_SAMPLES} are needed"
        )
    pitch = robust_mean(pitches)
    los = hl.inliers & np.isfinite(gps_cone)
    theta = cone_azimuth_deg(gps_az[los] + rate[los] * lag + offset, elevation[los])
    beams = fit_codebook(
        ds.powers[rows][los], theta, site.l2.weights, site.l2.steering_deg, site.spacing_wavelengths
    )
    return SiteCalibration(
        heading_offset_deg=offset,
        heading_offset_sigma_deg=float(hl.sigmas[0]),
        gps_lag_s=lag,
        gps_lag_sigma_s=float(hl.sigmas[1]),
        camera_yaw_deg=float(yaw.values[0]),
        camera_yaw_sigma_deg=float(yaw.sigmas[0]),
        camera_pitch_deg=float(pitch.values[0]),
        camera_pitch_sigma_deg=float(pitch.sigmas[0]),
        samples=len(rows),
        used={
            "heading_and_lag": int(np.count_nonzero(hl.inliers)),
            "camera_yaw": int(np.count_nonzero(yaw.inliers)),
            "camera_pitch": int(np.count_nonzero(pitch.inliers)),
            "codebook_beams": int(np.count_nonzero(beams.fitted)),
        },
        beam_steering_offsets_deg=tuple(float(v) for v in beams.offsets_deg),
        beam_gain_offsets_db=tuple(float(v) for v in beams.gains_db),
        codebook_residual_db=beams.residual_db,
        codebook_model_residual_db=beams.model_residual_db,
        codebook_shrinkage={
            "offsets": beams.offset_shrinkage,
            "gains": beams.gain_shrinkage,
            "offset_sigma_deg": _rms_finite(beams.offset_sigmas_deg),
            "gain_sigma_db": _rms_finite(beams.gain_sigmas_db),
        },
    )


def _rms_finite(x: NDArray) -> float | None:
    v = np.asarray(x)[np.isfinite(x)]
    return float(np.sqrt(np.mean(v**2))) if v.size else None


def calibrated_site(site, calibration: SiteCalibration):
    """A copy of the nominal ``site`` with the estimates: the heading corrected by the offset,
    the camera's yaw and extra down-tilt, the GPS lag, and the L2 beams' steering offsets and
    gains (added to those the site already holds: each estimate is an increment)."""
    beams = {}
    if any(calibration.beam_steering_offsets_deg) or any(calibration.beam_gain_offsets_db):
        n = site.l2_num_beams
        old_offsets = np.asarray(site.l2_steering_offsets_deg or np.zeros(n))
        old_gains = np.asarray(site.l2_gain_offsets_db or np.zeros(n))
        beams = {
            "l2_steering_offsets_deg": tuple(
                float(v) for v in old_offsets + np.asarray(calibration.beam_steering_offsets_deg)
            ),
            "l2_gain_offsets_db": tuple(
                float(v) for v in old_gains + np.asarray(calibration.beam_gain_offsets_db)
            ),
        }
    return dataclasses.replace(
        site,
        bs_heading_deg=float((site.bs_heading_deg + calibration.heading_offset_deg) % 360.0),
        camera_yaw_deg=site.camera_yaw_deg + calibration.camera_yaw_deg,
        camera_tilt_deg=site.camera_tilt_deg + calibration.camera_pitch_deg,
        ue_gps_lag_s=site.ue_gps_lag_s + calibration.gps_lag_s,
        **beams,
    )
