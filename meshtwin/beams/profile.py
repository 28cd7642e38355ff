"""The paper's angular power profile equations (Section II-B).

Eq. 1 (reconstruction from measured beam powers): r = | sum_{k in top-K} y_k b_k |, K = 16.
Eq. 2 (beam power from a profile): y_hat_k = b_k^T r.

Missing measurements: a NaN beam power is treated as "not measured". It is never among the top-K
of Eq. 1 (the K strongest *finite* powers are used; fewer when fewer are finite), and a sample
whose powers are all NaN reconstructs to a profile of NaN, so that it cannot be mistaken for a
measurement of zero power downstream.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import NUM_ANGLE_BINS, PROFILE_TOP_K

__all__ = ["profile_to_beam_powers", "reconstruct_profile", "unit_peak"]


def _check_patterns(patterns: ArrayLike) -> NDArray:
    b = np.asarray(patterns, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != NUM_ANGLE_BINS:
        raise ValueError(
            f"patterns: expected shape (num_beams, {NUM_ANGLE_BINS}), got {np.shape(patterns)}"
        )
    if not np.all(np.isfinite(b)) or np.any(b < 0):
        raise ValueError("patterns must be finite, non-negative linear power gains")
    return b


def reconstruct_profile(
    powers: ArrayLike, patterns: ArrayLike, top_k: int = PROFILE_TOP_K
) -> NDArray:
    """Angular power profile from measured beam powers (the paper's Eq. 1).

    Parameters
    ----------
    powers : array_like, shape (num_samples, num_beams)
        Measured linear beam powers y_k (>= 0); NaN marks a missing measurement.
    patterns : array_like, shape (num_beams, 180)
        Beam power patterns b_k on the grid alpha_j = -90 + j deg.
    top_k : int
        Number K of strongest beams combined (16 in the paper); capped at num_beams.

    Returns
    -------
    ndarray, shape (num_samples, 180)
        Profiles r (linear); rows of NaN for samples without any finite power.

    Examples
    --------
    With one-hot patterns each bin of the profile is the power of one beam; only the ``top_k``
    strongest beams are combined, and a sample without measurements gives NaN:

    >>> import numpy as np
    >>> onehot = np.zeros((3, 180))
    >>> onehot[0, 10] = onehot[1, 90] = onehot[2, 170] = 1.0
    >>> r = reconstruct_profile([[2.0, 0.5, 1.0]], onehot, top_k=2)
    >>> r.shape, r[0, [10, 90, 170]].tolist()
    ((1, 180), [2.0, 0.0, 1.0])
    >>> bool(np.isnan(reconstruct_profile([[np.nan, np.nan, np.nan]], onehot)).all())
    True

    Eq. 2 then Eq. 1 then Eq. 2 on a single path from 20 deg: the beam powers peak at the L2
    beam steered closest to the path (beam 44, at 19.84 deg), the reconstructed profile peaks
    at the path, and the beam powers predicted from it peak at the same beam:

    >>> from meshtwin.beams import angle_grid_deg, l2_codebook
    >>> l2 = l2_codebook()
    >>> path = np.where(angle_grid_deg() == 20.0, 1.0, 0.0)
    >>> y = profile_to_beam_powers(path[None], l2.patterns)
    >>> best = int(np.argmax(y))
    >>> best, int(np.argmin(np.abs(l2.steering_deg - 20.0))), round(float(l2.steering_deg[best]), 2)
    (44, 44, 19.84)
    >>> r = reconstruct_profile(y, l2.patterns)
    >>> float(angle_grid_deg()[np.argmax(r)])
    20.0
    >>> int(np.argmax(profile_to_beam_powers(r, l2.patterns)))
    44
    """
    y = np.asarray(powers, dtype=np.float64)
    b = _check_patterns(patterns)
    if y.ndim != 2 or y.shape[1] != b.shape[0]:
        raise ValueError(
            f"powers: expected shape (num_samples, {b.shape[0]}) to match patterns, got {y.shape}"
        )
    if np.any(y < 0) or np.any(np.isinf(y)):
        raise ValueError("powers must be finite linear powers >= 0 (NaN marks a missing beam)")
    if int(top_k) < 1:
        raise ValueError(f"top_k must be >= 1, got {top_k}")
    k = min(int(top_k), y.shape[1])
    finite = np.isfinite(y)
    ranked = np.where(finite, y, -np.inf)
    top = np.argpartition(-ranked, k - 1, axis=1)[:, :k]  # (num_samples, k)
    weights = np.zeros_like(y)
    rows = np.arange(y.shape[0])[:, None]
    weights[rows, top] = np.where(finite[rows, top], y[rows, top], 0.0)
    profile = np.abs(weights @ b)
    profile[~finite.any(axis=1)] = np.nan
    return profile


def profile_to_beam_powers(profile: ArrayLike, patterns: ArrayLike) -> NDArray:
    """Beam powers predicted from angular power profiles (the paper's Eq. 2).

    Parameters
    ----------
    profile : array_like, shape (num_samples, 180)
        Angular power profiles r (linear); a single profile of shape (180,) is accepted too.
    patterns : array_like, shape (num_beams, 180)
        Beam power patterns b_k.

    Returns
    -------
    ndarray, shape (num_samples, num_beams)
        y_hat_k = b_k^T r (shape (num_beams,) for a single profile).

    Examples
    --------
    With one-hot patterns the beam powers sample the profile at each beam's bin:

    >>> import numpy as np
    >>> onehot = np.zeros((3, 180))
    >>> onehot[0, 10] = onehot[1, 90] = onehot[2, 170] = 1.0
    >>> profile = np.linspace(0.0, 1.79, 180)
    >>> np.round(profile_to_beam_powers(profile, onehot), 3).tolist()
    [0.1, 0.9, 1.7]
    >>> profile_to_beam_powers(np.ones((5, 180)), onehot).shape
    (5, 3)
    """
    r = np.asarray(profile, dtype=np.float64)
    b = _check_patterns(patterns)
    if r.shape[-1] != NUM_ANGLE_BINS or r.ndim not in (1, 2):
        raise ValueError(
            f"profile: expected shape (num_samples, {NUM_ANGLE_BINS}), got {np.shape(profile)}"
        )
    return r @ b.T


def unit_peak(x: ArrayLike, axis: int | None = -1, *, fill: float | None = None) -> NDArray:
    """Scale to unit peak: divide each slice along ``axis`` by its largest absolute value.

    Profiles, beam powers and patterns are compared by shape, not scale (the twin's path gains
    and the measured powers differ by unknown transmit power and losses); this is the one place
    that removes the scale.

    Parameters
    ----------
    x : array_like, shape (..., n)
        Linear profiles, beam powers or patterns, e.g. (num_samples, 180); converted to float64.
    axis : int or None
        Axis along which each peak is taken (default the last: one peak per profile of a stack);
        None: one peak over the whole array.
    fill : float, optional
        Value given to every entry of a slice without a positive peak (all zeros, or holding a
        NaN). None (default): such a slice comes back unchanged, so that NaN (not measured) stays
        NaN and zeros stay zeros.

    Returns
    -------
    ndarray, float64, shape of ``x``
        ``x / max(|x|)`` slice by slice (one IEEE division per entry; the peak entry becomes 1,
        or -1 if negative); a new array.

    Examples
    --------
    >>> unit_peak([[1.0, 4.0, 2.0], [0.0, 0.0, 0.0], [2.0, np.nan, 4.0]]).tolist()
    [[0.25, 1.0, 0.5], [0.0, 0.0, 0.0], [2.0, nan, 4.0]]
    >>> unit_peak([[2.0, np.nan], [0.0, 0.0]], fill=0.0).tolist()
    [[0.0, 0.0], [0.0, 0.0]]
    >>> unit_peak([[1.0, 2.0], [4.0, -8.0]], axis=None).tolist()
    [[0.125, 0.25], [0.5, -1.0]]
    """
    p = np.asarray(x, dtype=np.float64)
    peak = np.max(np.abs(p), axis=axis, keepdims=True)
    out = p.copy() if fill is None else np.full_like(p, fill)
    return np.divide(p, peak, out=out, where=peak > 0)
