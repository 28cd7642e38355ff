"""Site calibration estimators: small pure functions on arrays.

Each recovers one deployment error of a site (:mod:`meshtwin.synth.deployment` names them) from
what calibration samples hold: GPS fixes, measured L2 beam powers, and the camera's perception.

* :func:`beam_azimuths_deg`: the UE's azimuth in the installed array frame, per sample, from its
  measured L2 powers matched against the codebook model's patterns;
* :func:`fit_heading_and_lag`: the BS heading offset and the GPS time lag together, by robust
  least squares of those azimuths against the GPS fixes' azimuths in the nominal frame and
  their rates (a lag moves a sample's azimuth by its rate times the lag, a heading offset moves
  every azimuth alike; passes in both directions tell them apart);
* :func:`image_azimuths_deg` and :func:`fit_camera_yaw`: the camera's yaw against the array,
  from the azimuths of the vehicles in the image against the UE's array azimuth;
* :func:`fit_ground_pitch`: the camera's pitch error, from the slope of the ground that the
  nominal camera back-projects.

Angles: azimuths counter-clockwise from the boresight [deg] (``docs/conventions.md``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LineFit",
    "beam_azimuths_deg",
    "cone_azimuth_deg",
    "cone_slope",
    "fit_camera_yaw",
    "fit_ground_pitch",
    "fit_heading_and_lag",
    "image_azimuths_deg",
    "los_similarity_floor",
    "robust_mean",
]

#: Step of the azimuth grid on which a measured profile is matched to the patterns [deg]: a
#: tenth of the finest accuracy the calibration is asked for (0.5 deg).
AZIMUTH_STEP_DEG = 0.05

#: A sample whose residual exceeds this many robust standard deviations (1.4826 MAD) is left
#: out of a fit, the usual cut for Gaussian inliers (a 3-sigma gate keeps 99.7 % of them): a
#: blocked line of sight or a reflection-dominated profile gives an azimuth far from the UE's.
OUTLIER_SIGMAS = 3.0

#: Rounds of :func:`fit_heading_and_lag`'s reweighting (the inlier set is stable after 3-4).
ROBUST_ROUNDS = 6

#: The MAD of Gaussian residuals times this is their standard deviation.
MAD_TO_SIGMA = 1.4826


@dataclasses.dataclass(frozen=True)
class LineFit:
    """A robust least-squares fit.

    Attributes
    ----------
    values : ndarray, shape (p,)
        The estimates.
    sigmas : ndarray, shape (p,)
        Their standard errors (from the inliers' residual spread).
    inliers : ndarray of bool, shape (n,)
        The samples the final fit used.
    residual_sigma : float
        Standard deviation of the inliers' residuals.
    """

    values: NDArray
    sigmas: NDArray
    inliers: NDArray
    residual_sigma: float


def beam_azimuths_deg(
    powers: ArrayLike, patterns_at, span_deg: tuple[float, float]
) -> tuple[NDArray, NDArray]:
    """The azimuth that best explains each measured L2 profile, and how well it does.

    The match is the cosine similarity between a sample's linear beam powers and the model
    patterns' gains at an azimuth, over a grid of :data:`AZIMUTH_STEP_DEG` across the span: a
    single plane wave from azimuth a gives powers proportional to the patterns at a (similarity
    1), whatever its power.

    Parameters
    ----------
    powers : array_like, shape (n, num_beams)
        Measured linear beam powers (any unit; NaN: missing beam, left out of the match).
    patterns_at : callable
        ``patterns_at(azimuth_deg (g,)) -> (g, num_beams)`` linear gains of the model beams
        (:func:`meshtwin.beams.codebook.pattern_at` bound to the codebook).
    span_deg : (float, float)
        Azimuth interval searched [deg].

    Returns
    -------
    azimuth_deg : ndarray, shape (n,)
    similarity : ndarray, shape (n,)
        In [0, 1]; NaN for a sample without a finite positive power.
    """
    y = np.asarray(powers, dtype=np.float64)
    if y.ndim != 2:
        raise ValueError(f"beam_azimuths_deg: powers must be (n, num_beams), got {y.shape}")
    grid = np.arange(span_deg[0], span_deg[1] + AZIMUTH_STEP_DEG / 2, AZIMUTH_STEP_DEG)
    gains = np.asarray(patterns_at(grid), dtype=np.float64)  # (g, num_beams)
    y = np.where(np.isfinite(y) & (y > 0), y, 0.0)
    norm_y = np.linalg.norm(y, axis=1)
    norm_g = np.linalg.norm(gains, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sim = (y @ gains.T) / (norm_y[:, None] * norm_g[None, :])
    sim = np.where(np.isfinite(sim), sim, -np.inf)
    best = np.argmax(sim, axis=1)
    out_sim = sim[np.arange(y.shape[0]), best]
    return grid[best], np.where(norm_y > 0, out_sim, np.nan)


def los_similarity_floor(patterns_at, width_deg: float) -> float:
    """The least similarity a line-of-sight profile may have: that of two plane waves half the
    codebook's narrowest half-power beamwidth apart, at the boresight (0.75 for the default
    DeepSense-like codebook). A profile less similar than that to every plane wave holds no
    single dominant direction (a blocked line of sight, or noise: a flat profile scores about
    0.5).

    Parameters
    ----------
    patterns_at : callable
        As for :func:`beam_azimuths_deg`.
    width_deg : float
        The narrowest beam's half-power width [deg].
    """
    a, b = np.asarray(patterns_at(np.array([0.0, width_deg / 2])), dtype=np.float64)
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def _robust_lstsq(design: NDArray, target: NDArray) -> LineFit:
    """Least squares of ``target`` (n,) on ``design`` (n, p), leaving out the samples farther
    than :data:`OUTLIER_SIGMAS` robust sigmas from the fit, over :data:`ROBUST_ROUNDS`."""
    p = design.shape[1]
    keep = np.isfinite(target) & np.all(np.isfinite(design), axis=1)
    if np.count_nonzero(keep) <= p:
        raise ValueError(f"a fit of {p} values needs more than {p} usable samples")
    # start from the median offset (robust to half the samples being outliers)
    coef = np.zeros(p)
    coef[0] = np.median(target[keep] - design[keep, 1:] @ coef[1:])
    for _ in range(ROBUST_ROUNDS):
        resid = target - design @ coef
        mad = np.median(np.abs(resid[keep] - np.median(resid[keep])))
        sigma = max(MAD_TO_SIGMA * mad, 1e-9)
        new = np.isfinite(target) & (np.abs(resid) <= OUTLIER_SIGMAS * sigma)
        if np.count_nonzero(new) <= p:
            break
        keep = new
        coef, *_ = np.linalg.lstsq(design[keep], target[keep], rcond=None)
    resid = target[keep] - design[keep] @ coef
    dof = max(int(np.count_nonzero(keep)) - p, 1)
    res_sigma = float(np.sqrt(np.sum(resid**2) / dof))
    cov = np.linalg.pinv(design[keep].T @ design[keep]) * res_sigma**2
    return LineFit(coef, np.sqrt(np.diag(cov)), keep, res_sigma)


def cone_azimuth_deg(azimuth_deg: ArrayLike, elevation_deg: ArrayLike) -> NDArray:
    """The azimuth at which a horizontal-cut beam pattern sees a wave from (azimuth,
    elevation): a linear array along the BS frame's y axis responds to sin(az) cos(el) alone,
    so a wave from below the array's height looks like one from asin(sin(az) cos(el)), nearer
    the boresight [deg]."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.degrees(np.arcsin(np.clip(np.sin(a) * np.cos(e), -1.0, 1.0)))


def cone_slope(azimuth_deg: ArrayLike, elevation_deg: ArrayLike) -> NDArray:
    """d :func:`cone_azimuth_deg` / d azimuth (dimensionless; 1 at elevation 0)."""
    a, e = np.radians(azimuth_deg), np.radians(elevation_deg)
    s = np.sin(a) * np.cos(e)
    return np.cos(a) * np.cos(e) / np.sqrt(np.maximum(1.0 - s * s, 1e-12))


def fit_heading_and_lag(
    beam_azimuth_deg: ArrayLike,
    gps_azimuth_deg: ArrayLike,
    gps_azimuth_rate_dps: ArrayLike,
    slope: ArrayLike | None = None,
) -> LineFit:
    """The BS heading offset and the GPS lag from per-sample azimuths.

    Model: ``beam = gps + slope * (offset + rate * lag)``, with ``beam`` the azimuth at which
    the UE's measured beam profile peaks (:func:`beam_azimuths_deg`), ``gps`` the same for its
    GPS track position in the nominal frame, ``rate`` the track's true azimuth rate of change
    (the fix is the position ``lag`` seconds before the measurement) and ``slope`` how fast
    ``beam`` moves with the true azimuth (:func:`cone_slope`: 1 where the UE is at the array's
    height). The installed heading is the nominal one plus ``offset`` (a compass bearing turns
    clockwise, an azimuth counter-clockwise, and the nominal azimuth of a point is its
    installed one minus the offset).

    Parameters
    ----------
    beam_azimuth_deg, gps_azimuth_deg : array_like, shape (n,)
        [deg]; NaN leaves a sample out.
    gps_azimuth_rate_dps : array_like, shape (n,)
        [deg/s].
    slope : array_like, shape (n,), optional
        Default 1.

    Returns
    -------
    LineFit
        ``values = (offset_deg, lag_s)``.
    """
    beam = np.asarray(beam_azimuth_deg, dtype=np.float64)
    gps = np.asarray(gps_azimuth_deg, dtype=np.float64)
    rate = np.asarray(gps_azimuth_rate_dps, dtype=np.float64)
    gain = np.ones_like(rate) if slope is None else np.asarray(slope, dtype=np.float64)
    if not beam.shape == gps.shape == rate.shape == gain.shape or beam.ndim != 1:
        raise ValueError("fit_heading_and_lag: expected arrays of the same shape (n,)")
    design = np.stack([gain, gain * rate], axis=1)
    return _robust_lstsq(design, beam - gps)


def image_azimuths_deg(
    instance_id: ArrayLike, ids: ArrayLike, ray_azimuth_deg: ArrayLike
) -> NDArray:
    """The azimuth of each instance in the camera's own frame: the middle of the azimuths its
    mask spans (its 5th and 95th percentiles, robust to a stray pixel).

    Parameters
    ----------
    instance_id : array_like, shape (H, W), int
        Instance of each pixel.
    ids : array_like, shape (m,)
        The instances wanted.
    ray_azimuth_deg : array_like, shape (H, W)
        Azimuth of each pixel's ray in the frame of a camera with no yaw [deg].

    Returns
    -------
    ndarray, shape (m,)
        NaN for an instance without a pixel.
    """
    inst = np.asarray(instance_id)
    az = np.asarray(ray_azimuth_deg, dtype=np.float64)
    out = np.full(len(ids), np.nan)
    for k, i in enumerate(np.asarray(ids).reshape(-1)):
        values = az[inst == i]
        if values.size:
            lo, hi = np.percentile(values, [5.0, 95.0])
            out[k] = (lo + hi) / 2
    return out


def fit_camera_yaw(array_azimuth_deg: ArrayLike, image_azimuth_deg: ArrayLike) -> LineFit:
    """The camera's yaw against the array: the robust mean of ``array - image`` over the
    samples, each the UE's azimuth in the installed array frame minus that of its car in the
    camera's own frame (a camera turned counter-clockwise by the yaw sees a point at its array
    azimuth minus the yaw).

    Returns
    -------
    LineFit
        ``values = (yaw_deg,)``.
    """
    a = np.asarray(array_azimuth_deg, dtype=np.float64)
    b = np.asarray(image_azimuth_deg, dtype=np.float64)
    return robust_mean(a - b)


def robust_mean(values: ArrayLike) -> LineFit:
    """The mean of ``values`` (n,) without those farther than :data:`OUTLIER_SIGMAS` robust
    sigmas from it (:func:`_robust_lstsq` on a constant). ``values = (mean,)``."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    return _robust_lstsq(np.ones((v.size, 1)), v)


def fit_ground_pitch(points_bs_m: ArrayLike, max_range_m: float) -> tuple[float, float]:
    """The pitch error of a camera from the ground that it back-projects.

    The points are the ground pixels back-projected with the nominal camera into the BS frame
    (x boresight, z up). A camera pitched down by a further ``delta`` than believed sees the
    ground rising along the boresight with slope ``tan(delta)``; the fitted plane
    ``z = a x + b y + c`` gives ``delta = atan(a)``.

    Parameters
    ----------
    points_bs_m : array_like, shape (n, 3)
        Ground points in the nominal BS frame [m]; NaN rows are left out.
    max_range_m : float
        Only points nearer than this along the boresight are fitted (the far ground's depth
        errors grow with the range squared).

    Returns
    -------
    pitch_deg, sigma_deg : float
        The extra down-tilt and its standard error [deg].
    """
    p = np.asarray(points_bs_m, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1) & (p[:, 0] > 0) & (p[:, 0] < max_range_m)]
    if p.shape[0] < 10:
        raise ValueError(f"fit_ground_pitch: {p.shape[0]} ground points; at least 10 are needed")
    design = np.stack([p[:, 0], p[:, 1], np.ones(p.shape[0])], axis=1)
    fit = _robust_lstsq(design[:, [2, 0, 1]], p[:, 2])  # the intercept first
    slope, sigma = fit.values[1], fit.sigmas[1]
    return float(np.degrees(np.arctan(slope))), float(np.degrees(sigma))
