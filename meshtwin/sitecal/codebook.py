"""The hardware codebook's per-beam errors, estimated from line-of-sight calibration samples.

A hardware beam differs from its model by a steering offset and a gain
(:func:`meshtwin.beams.codebook.steered_weights`). On a line-of-sight sample the measured power
of beam k is, up to the sample's own path gain and element gain (one constant c_s for all beams
of sample s), the beam's array gain towards the UE:

    y_ks = 10 log10 P_ks = c_s + g_k + 10 log10 |w_k(delta_k)^H a(theta_s)|^2,

with theta_s the UE's cone azimuth in the installed array frame (from its GPS track, corrected
by the calibrated heading and lag: independent of the codebook). :func:`fit_codebook` fits
(delta_k, g_k) per beam and c_s per sample by alternating least squares in dB: each beam on the
samples inside its main lobe (within :data:`MAIN_LOBE_DB` of its peak), where its power is
strong and its slope tells a shift from a gain; each sample's constant as the median residual
of the beams whose main lobe it lies in. A beam's offset is searched over a grid of
:data:`OFFSET_STEP_DEG` within :data:`MAX_FIT_OFFSET_DEG`.

The offsets' mean is removed (a common offset is the heading's, which its own fit estimates),
and so is the gains' mean (a common gain is every sample's constant). Each set is then shrunk
towards the model by the empirical-Bayes factor 1 - mean(standard error^2) / mean(estimate^2)
(James-Stein), from the fit's own standard errors: a few samples per beam give noisy estimates,
and an estimate no more spread than its noise would move a beam as often away from the truth
as towards it. No magnitude of the errors is assumed. A beam with fewer than
:data:`MIN_BEAM_SAMPLES` samples in its main lobe, or with all of them on one side of its peak
(where a shift and a gain look alike), keeps its model: offset 0, gain 0.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.beams.codebook import array_factor, steered_weights

__all__ = [
    "MAIN_LOBE_DB",
    "MAX_FIT_OFFSET_DEG",
    "MIN_BEAM_SAMPLES",
    "OFFSET_STEP_DEG",
    "CodebookFit",
    "fit_codebook",
]

#: A sample lies in a beam's main lobe when the model beam's gain towards it is within this of
#: the beam's peak [dB]: the 16-element beam's -6 dB points lie about 4 deg from its peak,
#: inside its first nulls (7 deg) and beyond its half-power points, where the slope is steep.
MAIN_LOBE_DB = 6.0

#: Largest steering offset the fit searches [deg]: three standard deviations of the default
#: scenarios' 1 deg (scenes/README.md), and within :data:`meshtwin.constants.MAX_BEAM_OFFSET_DEG`.
MAX_FIT_OFFSET_DEG = 3.0

#: Step of the offset search [deg]: a tenth of a degree is below the DGPS track's azimuth error
#: at the scenarios' 6-30 m (about 0.3-1 deg per sample).
OFFSET_STEP_DEG = 0.05

#: Azimuth step of the search for each model beam's peak [deg].
PEAK_STEP_DEG = 0.1

#: Samples a beam needs in its main lobe for a fit: two unknowns and one to spare.
MIN_BEAM_SAMPLES = 3

#: Rounds of the alternating fit (beams, then samples); the estimates settle within three on the
#: generated calibration streets.
ROUNDS = 4


@dataclasses.dataclass(frozen=True)
class CodebookFit:
    """Per-beam errors of a hardware codebook against its model.

    Attributes
    ----------
    offsets_deg : ndarray, shape (num_beams,)
        Steering offsets [deg] (0 where not fitted); their mean over the fitted beams is 0.
    gains_db : ndarray, shape (num_beams,)
        Power gains [dB] (0 where not fitted); their mean over the fitted beams is 0.
    samples : ndarray of int, shape (num_beams,)
        Samples in each beam's main lobe (a beam with fewer than :data:`MIN_BEAM_SAMPLES`, or
        all on one side of its peak, is not fitted).
    fitted : ndarray of bool, shape (num_beams,)
    residual_db : float
        Root-mean-square residual of the fit over the main-lobe samples [dB] before the
        shrinkage (the model's own residual with every beam at its model:
        ``model_residual_db``).
    model_residual_db : float
    offset_sigmas_deg, gain_sigmas_db : ndarray, shape (num_beams,)
        Standard errors of each fitted beam's offset [deg] and gain [dB] (NaN where not fitted).
    offset_shrinkage, gain_shrinkage : float
        The empirical-Bayes factors in [0, 1] the fitted offsets and gains were multiplied by
        (:func:`_shrinkage`): 1 where their spread is far beyond their standard errors.
    """

    offsets_deg: NDArray
    gains_db: NDArray
    samples: NDArray
    fitted: NDArray
    residual_db: float
    model_residual_db: float
    offset_sigmas_deg: NDArray
    gain_sigmas_db: NDArray
    offset_shrinkage: float
    gain_shrinkage: float


def _gains_db(weights: NDArray, cone_deg: NDArray, spacing: float) -> NDArray:
    """Array gains 10 log10 |w^H a(theta)|^2 [dB] of weights (m, N) towards (n,) cone
    azimuths (:func:`meshtwin.beams.codebook.array_factor`): shape (m, n)."""
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(array_factor(weights, cone_deg, spacing))


def _steered_gains_db(w: NDArray, steer: NDArray, grid: NDArray, theta: NDArray, d: float):
    """Array gains [dB] of each beam steered by each offset of the grid towards each sample's
    cone azimuth: shape (num_beams, num_offsets, n)."""
    out = []
    for k in range(w.shape[0]):
        wk = steered_weights(
            np.repeat(w[k][None], grid.size, 0),
            np.full(grid.size, steer[k]),
            grid,
            np.zeros(grid.size),
            w.shape[1],
            d,
        )
        out.append(_gains_db(wk, theta, d))
    return np.stack(out)


def fit_codebook(
    powers: ArrayLike,
    cone_azimuth_deg: ArrayLike,
    weights: ArrayLike,
    steering_deg: ArrayLike,
    spacing_wavelengths: float,
) -> CodebookFit:
    """Fit each L2 beam's steering offset and gain to line-of-sight calibration samples.

    Parameters
    ----------
    powers : array_like, shape (n, num_beams)
        Measured linear L2 powers of line-of-sight samples (any unit; NaN or <= 0: missing).
    cone_azimuth_deg : array_like, shape (n,)
        Each sample's UE cone azimuth in the installed array frame [deg]
        (:func:`meshtwin.sitecal.estimate.cone_azimuth_deg`).
    weights : array_like, shape (num_beams, num_antennas), complex
        The model codebook's weights.
    steering_deg : array_like, shape (num_beams,)
        The model beams' steering angles [deg].
    spacing_wavelengths : float

    Returns
    -------
    CodebookFit
    """
    y = np.asarray(powers, dtype=np.float64)
    theta = np.asarray(cone_azimuth_deg, dtype=np.float64)
    w = np.asarray(weights, dtype=np.complex128)
    steer = np.asarray(steering_deg, dtype=np.float64)
    if y.ndim != 2 or y.shape != (theta.size, w.shape[0]) or steer.shape != (w.shape[0],):
        raise ValueError(
            f"fit_codebook: powers {y.shape}, azimuths {theta.shape}, weights {w.shape} and "
            f"steering {steer.shape} do not agree (expected (n, B), (n,), (B, N), (B,))"
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        y_db = np.where(np.isfinite(y) & (y > 0), 10.0 * np.log10(y), np.nan)
    ok = np.isfinite(theta)
    y_db, theta = y_db[ok], theta[ok]
    grid = np.arange(-MAX_FIT_OFFSET_DEG, MAX_FIT_OFFSET_DEG + OFFSET_STEP_DEG / 2, OFFSET_STEP_DEG)
    model = _steered_gains_db(w, steer, grid, theta, spacing_wavelengths)  # (B, D, n)
    zero = int(np.argmin(np.abs(grid)))
    fine = np.arange(-90.0, 90.0 + PEAK_STEP_DEG / 2, PEAK_STEP_DEG)
    pattern = _gains_db(w, fine, spacing_wavelengths)  # (B, F): each model beam's array gain
    peak, peak_az = pattern.max(axis=1), fine[np.argmax(pattern, axis=1)]
    lobe = (model[:, zero, :] >= peak[:, None] - MAIN_LOBE_DB) & np.isfinite(y_db.T)  # (B, n)
    count = lobe.sum(axis=1)
    both_sides = np.array(
        [
            lobe[k].any() and theta[lobe[k]].min() < peak_az[k] < theta[lobe[k]].max()
            for k in range(w.shape[0])
        ]
    )
    fitted = (count >= MIN_BEAM_SAMPLES) & both_sides
    choice = np.full(w.shape[0], zero)
    gains = np.zeros(w.shape[0])

    def current():
        return model[np.arange(w.shape[0]), choice, :] + gains[:, None]  # (B, n)

    def sample_constants(m):
        r = np.where(lobe, y_db.T - m, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a sample in no main lobe: NaN
            return np.nanmedian(r, axis=0)  # (n,)

    def rms(m) -> float:
        r = np.where(lobe, y_db.T - m - sample_constants(m), np.nan)
        v = r[np.isfinite(r)]
        return float(np.sqrt(np.mean(v**2))) if v.size else float("nan")

    model_rms = rms(model[:, zero, :])
    for _ in range(ROUNDS):
        c = sample_constants(current())
        for k in np.nonzero(fitted)[0]:
            sel = lobe[k] & np.isfinite(c)
            if np.count_nonzero(sel) < MIN_BEAM_SAMPLES:
                continue
            r = y_db[sel, k][None, :] - c[sel][None, :] - model[k][:, sel]  # (D, m)
            g = r.mean(axis=1)
            cost = ((r - g[:, None]) ** 2).sum(axis=1)
            choice[k] = int(np.argmin(cost))
            gains[k] = float(g[choice[k]])
    c = sample_constants(current())
    var_offsets, var_gains = np.full(w.shape[0], np.nan), np.full(w.shape[0], np.nan)
    for k in np.nonzero(fitted)[0]:
        sel = lobe[k] & np.isfinite(c)
        var_offsets[k], var_gains[k] = _variances(
            y_db[sel, k] - c[sel], model[k][:, sel], choice[k], gains[k], OFFSET_STEP_DEG
        )
    offsets = np.where(fitted, grid[choice], 0.0)
    keep = {"offsets": 1.0, "gains": 1.0}
    if fitted.any():
        offsets = np.where(fitted, offsets - offsets[fitted].mean(), 0.0)
        gains = np.where(fitted, gains - gains[fitted].mean(), 0.0)
        keep["offsets"] = _shrinkage(offsets[fitted], var_offsets[fitted])
        keep["gains"] = _shrinkage(gains[fitted], var_gains[fitted])
    model_fit = rms(current())
    return CodebookFit(
        offsets * keep["offsets"],
        gains * keep["gains"],
        count,
        fitted,
        model_fit,
        model_rms,
        np.sqrt(var_offsets),
        np.sqrt(var_gains),
        keep["offsets"],
        keep["gains"],
    )


def _variances(target, model_k, j: int, gain: float, step: float) -> tuple[float, float]:
    """Variances of one beam's offset and gain estimates: least squares on the linearised model
    (its slope in the offset at the chosen grid point ``j``, and a constant), residual variance
    from the fit; NaN where they cannot be formed."""
    lo, hi = max(j - 1, 0), min(j + 1, model_k.shape[0] - 1)
    slope = (model_k[hi] - model_k[lo]) / ((hi - lo) * step)
    design = np.stack([slope, np.ones_like(slope)], axis=1)
    r = target - model_k[j] - gain
    dof = r.size - 2
    if dof <= 0 or not np.all(np.isfinite(design)):
        return float("nan"), float("nan")
    try:
        cov = np.linalg.inv(design.T @ design) * float(r @ r) / dof
    except np.linalg.LinAlgError:
        return float("nan"), float("nan")
    return float(cov[0, 0]), float(cov[1, 1])


def _shrinkage(estimates: NDArray, variances: NDArray) -> float:
    """The empirical-Bayes factor of zero-mean estimates with known sampling variances:
    ``1 - mean(variance) / mean(estimate^2)``, clipped to [0, 1] (the estimates' spread beyond
    their noise is the errors' own; an estimate as spread as its noise is shrunk to 0)."""
    ok = np.isfinite(variances)
    if not ok.any():
        return 0.0
    power = float(np.mean(estimates[ok] ** 2))
    if power <= 0.0:
        return 0.0
    return float(np.clip(1.0 - float(np.mean(variances[ok])) / power, 0.0, 1.0))
