"""The UE's position from its recent GPS fixes: a constant-velocity fit over its pass.

A consumer GPS fix errs by about a metre per axis, independently from fix to fix, while a car
crossing the camera's view drives nearly straight at nearly constant speed for the second or two
of a pass. A least-squares straight line through the latest fixes of the pass, evaluated at the
newest fix's time, is then a better position than the newest fix alone: with n fixes evenly
spaced the estimate's variance per axis is sigma^2 (4n - 2) / (n (n + 1)) (about 4 sigma^2 / n)
instead of sigma^2. The fitted velocity gives the UE's direction of motion, trusted only when its
angular uncertainty is small (a short, noisy track points anywhere).

Only fixes up to the predicted sample are used (no look-ahead). Units: ENU metres, seconds.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import (
    UE_HEADING_MAX_SIGMA_DEG,
    UE_TRACK_DESIGN_ACCEL_MPS2,
    UE_TRACK_DESIGN_RATE_HZ,
    UE_TRACK_MIN_FIXES,
    UE_TRACK_OUTLIER_SIGMAS,
)

__all__ = [
    "TrackFit",
    "fit_pass_track",
    "fit_track",
    "pass_fixes",
    "time_stamp_s",
    "track_error_m",
    "track_for_row",
    "track_times",
    "track_window_fixes",
]

#: The longest window :func:`track_window_fixes` considers (6 s at 10 Hz).
_MAX_WINDOW_FIXES = 60


def track_error_m(
    num_fixes: int, sigma_m: float, rate_hz: float, accel_mps2: float
) -> tuple[float, float]:
    """RMS horizontal error [m] of the track fit's position and its bias [m] for ``num_fixes``
    evenly spaced fixes of independent error ``sigma_m`` per axis, taken at ``rate_hz`` from a
    car that accelerates along its path at ``accel_mps2``.

    The noise part is exact for a least-squares line (variance sigma^2 (4n - 2) / (n (n + 1))
    per axis, two axes). The bias is that of the line through x(t) = a t^2 / 2 at the fixes'
    times, evaluated at the newest (about a T^2 / 12 for a window of length T).

    Examples
    --------
    One fix is the fix itself; a long window of a cruising car beats it:

    >>> rms, bias = track_error_m(1, 0.5, 10.0, 1.0)
    >>> round(rms, 3), bias
    (0.707, 0.0)
    >>> track_error_m(20, 0.5, 10.0, 0.0)[0] < 0.35
    True
    """
    n = int(num_fixes)
    if n < 1 or not sigma_m >= 0 or not rate_hz > 0 or not np.isfinite(accel_mps2):
        raise ValueError(
            "track_error_m: expected num_fixes >= 1, sigma_m >= 0, rate_hz > 0 and a finite "
            f"accel_mps2, got {num_fixes}, {sigma_m}, {rate_hz}, {accel_mps2}"
        )
    if n == 1:
        return float(np.sqrt(2.0) * sigma_m), 0.0
    t = np.arange(n) / float(rate_hz)
    x = 0.5 * float(accel_mps2) * t**2
    slope, intercept = np.polyfit(t, x, 1)
    bias = float(intercept + slope * t[-1] - x[-1])
    var = 2.0 * sigma_m**2 * (4 * n - 2) / (n * (n + 1))
    return float(np.sqrt(var + bias**2)), bias


def track_window_fixes(
    sigma_m: float,
    rate_hz: float = UE_TRACK_DESIGN_RATE_HZ,
    accel_mps2: float = UE_TRACK_DESIGN_ACCEL_MPS2,
) -> int:
    """The number of latest fixes (>= :data:`~meshtwin.constants.UE_TRACK_MIN_FIXES`) whose
    track fit has the least RMS error (:func:`track_error_m`) for a receiver of per-axis sigma
    ``sigma_m`` [m]: a better receiver needs a shorter window, a faster fix rate a longer one.

    Examples
    --------
    >>> track_window_fixes(0.5), track_window_fixes(0.1), track_window_fixes(1.0)
    (15, 8, 20)
    """
    ns = range(UE_TRACK_MIN_FIXES, _MAX_WINDOW_FIXES + 1)
    errors = [track_error_m(n, sigma_m, rate_hz, accel_mps2)[0] for n in ns]
    return int(ns[int(np.argmin(errors))])


#: DeepSense's ``time_stamp`` column: ``HH:MM:SS-microseconds`` (also ``HH:MM:SS.fraction``).
_STAMP_RE = re.compile(r"^\s*(\d{1,2})[:\-](\d{2})[:\-](\d{2})(?:[.\-](\d{1,6}))?\s*$")


@dataclasses.dataclass(frozen=True)
class TrackFit:
    """A constant-velocity fit of a UE's GPS fixes.

    Attributes
    ----------
    position_m : ndarray, shape (2,)
        East, north at the newest fix's time [m] (the newest fix itself with fewer than
        :data:`~meshtwin.constants.UE_TRACK_MIN_FIXES` fixes).
    velocity : ndarray, shape (2,), or None
        Fitted velocity, ENU per unit of the times given [m / s for seconds]; None with fewer
        than :data:`~meshtwin.constants.UE_TRACK_MIN_FIXES` fixes.
    heading_sigma_deg : float
        One-sigma uncertainty of the velocity's direction [deg] for the given fix error
        (infinite without a velocity).
    num_fixes : int
        Fixes the fit used (after rejecting outliers).
    rejected : tuple of int
        Positions (0-based, in the order given) of the fixes rejected as outliers
        (:data:`~meshtwin.constants.UE_TRACK_OUTLIER_SIGMAS`).
    """

    position_m: NDArray
    velocity: NDArray | None
    heading_sigma_deg: float
    num_fixes: int
    rejected: tuple[int, ...] = ()

    @property
    def heading_known(self) -> bool:
        """Whether the direction of motion is certain enough to orient the UE's car
        (:data:`~meshtwin.constants.UE_HEADING_MAX_SIGMA_DEG`)."""
        return self.heading_sigma_deg <= UE_HEADING_MAX_SIGMA_DEG


def fit_track(fixes_m: ArrayLike, times: ArrayLike, sigma_m: float) -> TrackFit:
    """Least-squares straight line at constant speed through a UE's fixes, at the newest time,
    after rejecting outliers.

    With at least :data:`~meshtwin.constants.UE_TRACK_MIN_FIXES` fixes, a robust line (Theil-Sen:
    per axis the median of the pairwise slopes, then the median intercept) is fitted first; the
    fixes farther from it than :data:`~meshtwin.constants.UE_TRACK_OUTLIER_SIGMAS` times
    ``sigma_m`` are rejected (``TrackFit.rejected``) and the least-squares line goes through the
    rest. A single glitch (a 1 km jump) therefore moves the fit by nothing, where it would drag
    a plain least-squares line by a share of the jump. Where fewer than
    :data:`~meshtwin.constants.UE_TRACK_MIN_FIXES` fixes remain, the position is the robust
    line's and no velocity is given.

    Parameters
    ----------
    fixes_m : array_like, shape (n, 2) or (n, 3)
        GPS fixes, ENU [m] (only east and north are fitted), oldest first.
    times : array_like, shape (n,)
        Their times, strictly increasing, in any unit (seconds, or sample numbers).
    sigma_m : float
        Standard deviation of a fix's error per horizontal axis [m] (> 0), for the heading's
        uncertainty.

    Returns
    -------
    TrackFit

    Raises
    ------
    ValueError
        Mismatched or empty inputs, times not strictly increasing, or non-finite values.

    Examples
    --------
    Fixes on an exact straight line at 10 m/s give the newest position back:

    >>> t = np.arange(5) * 0.1
    >>> fit = fit_track(np.c_[10.0 * t, np.full(5, 8.0)], t, 1.0)
    >>> fit.position_m.round(6).tolist(), fit.velocity.round(6).tolist()
    ([4.0, 8.0], [10.0, 0.0])

    One fix a kilometre off is rejected and changes nothing:

    >>> bad = np.c_[10.0 * t, np.full(5, 8.0)]
    >>> bad[2] += 1000.0
    >>> fit = fit_track(bad, t, 1.0)
    >>> fit.rejected, fit.position_m.round(6).tolist()
    ((2,), [4.0, 8.0])
    """
    xy = np.asarray(fixes_m, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if xy.ndim != 2 or xy.shape[1] not in (2, 3) or xy.shape[0] == 0:
        raise ValueError(f"fit_track: fixes must have shape (n >= 1, 2 or 3), got {xy.shape}")
    if t.shape[0] != xy.shape[0]:
        raise ValueError(f"fit_track: {xy.shape[0]} fixes but {t.shape[0]} times")
    if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(t))):
        raise ValueError("fit_track: fixes and times must be finite")
    if np.any(np.diff(t) <= 0):
        raise ValueError("fit_track: times must be strictly increasing (oldest fix first)")
    if not sigma_m > 0:
        raise ValueError(f"fit_track: sigma_m must be > 0, got {sigma_m}")
    xy = xy[:, :2]
    n = xy.shape[0]
    if n < UE_TRACK_MIN_FIXES:
        return TrackFit(xy[-1].copy(), None, float("inf"), n)
    dt = t - t[-1]  # the intercept is the position at the newest time
    robust_pos, robust_vel = _theil_sen(dt, xy)
    dist = np.linalg.norm(xy - (robust_pos + dt[:, None] * robust_vel), axis=1)
    keep = dist <= UE_TRACK_OUTLIER_SIGMAS * sigma_m
    rejected = tuple(int(i) for i in np.flatnonzero(~keep))
    if np.count_nonzero(keep) < UE_TRACK_MIN_FIXES:
        return TrackFit(robust_pos, None, float("inf"), int(np.count_nonzero(keep)), rejected)
    xy, dt, n = xy[keep], dt[keep], int(np.count_nonzero(keep))
    design = np.stack([np.ones(n), dt], axis=1)
    coef, *_ = np.linalg.lstsq(design, xy, rcond=None)
    position, velocity = coef[0], coef[1]
    speed = float(np.linalg.norm(velocity))
    slope_sigma = sigma_m / np.sqrt(np.sum((dt - dt.mean()) ** 2))
    heading = float(np.degrees(slope_sigma / speed)) if speed > 0 else float("inf")
    return TrackFit(position, velocity, heading, n, rejected)


def _theil_sen(dt: NDArray, xy: NDArray) -> tuple[NDArray, NDArray]:
    """Robust line through fixes ``xy`` (n, 2) [m] at times ``dt`` (n,), per axis: the median of
    the pairwise slopes, then the median of ``xy - slope dt``. Returns (position at dt = 0 (2,),
    velocity (2,))."""
    i, j = np.triu_indices(dt.size, k=1)
    slopes = (xy[j] - xy[i]) / (dt[j] - dt[i])[:, None]
    velocity = np.median(slopes, axis=0)
    return np.median(xy - dt[:, None] * velocity, axis=0), velocity


def time_stamp_s(stamp: str) -> float | None:
    """Seconds of the day of a DeepSense ``time_stamp`` (``HH:MM:SS-microseconds``); None when
    it does not parse.

    >>> time_stamp_s("12:01:30-100000"), time_stamp_s("n/a")
    (43290.1, None)
    """
    m = _STAMP_RE.match(stamp or "")
    if m is None:
        return None
    h, mi, s = (int(g) for g in m.groups()[:3])
    frac = m.group(4) or "0"
    return h * 3600.0 + mi * 60.0 + s + int(frac) / 10.0 ** len(frac)


def track_times(stamps: list[str], sample_index: ArrayLike) -> tuple[NDArray, str]:
    """Times of a pass's fixes: their time stamps [s] when all parse and strictly increase,
    else their sample indices (DeepSense records a pass at a fixed rate).

    Returns (times (n,), ``"time_stamp"`` or ``"sample_index"``).
    """
    parsed = [time_stamp_s(s) for s in stamps]
    if parsed and all(p is not None for p in parsed):
        t = np.asarray(parsed, dtype=np.float64)
        if np.all(np.diff(t) > 0):
            return t, "time_stamp"
    return np.asarray(sample_index, dtype=np.float64).reshape(-1), "sample_index"


def pass_fixes(ds, row: int, num_fixes: int) -> tuple[NDArray, NDArray, NDArray, str]:
    """The fixes a row's UE track is fitted through: the newest fix of the row and of the latest
    earlier rows of its pass (:func:`meshtwin.sitetwin.rows.pass_rows`; never a later row).

    Returns
    -------
    rows : ndarray of int, shape (n,)
        The rows, in sample-index order; the row itself is the last.
    fixes_latlon_deg : ndarray, shape (n, 2)
        Their newest fixes (latitude, longitude) [deg]; NaN as the dataset holds it.
    times : ndarray, shape (n,)
        And kind, ``"time_stamp"`` [s] or ``"sample_index"`` (:func:`track_times`).
    """
    from meshtwin.sitetwin.rows import pass_rows

    rows = pass_rows(ds.index, ds.seq_index, row, num_fixes)
    newest = np.stack([np.asarray(ds.ue_latlon_deg[r]).reshape(-1, 2)[-1] for r in rows])
    times, kind = track_times([ds.time_stamp[r] for r in rows], ds.index[rows])
    return rows, newest, times, kind


def track_for_row(ds, row: int, num_fixes: int) -> tuple[NDArray, NDArray, dict]:
    """The UE's fitted GPS position for one dataset row from the latest fixes of its pass.

    Parameters
    ----------
    ds : meshtwin.data.Dataset
        With its site (BS position, ``ue_gps_sigma_m``).
    row : int
        Row of ``ds`` (0-based).
    num_fixes : int
        At most this many fixes (>= 1): the row's own newest fix and those of the latest earlier
        rows of its pass (:func:`meshtwin.sitetwin.rows.pass_rows`; never a later row). 1: the
        row's own fixes unchanged.

    Returns
    -------
    fix_latlon_deg : ndarray, shape (2,)
        The UE position to build the twin at (latitude, longitude) [deg]: the fitted track at
        the newest fix, moved along it by the site's ``ue_gps_lag_s`` (a calibrated site's
        estimate of how long a fix lags its beam measurement; 0 in a nominal site).
    track_latlon_deg : ndarray, shape (k, 2)
        Oldest first, for the UE's direction of motion: the fitted line's ends when its heading
        is known (:attr:`TrackFit.heading_known`), else the position alone (k = 1); the row's
        own fixes when ``num_fixes`` is 1.
    info : dict
        ``fixes`` (used), ``times`` (``"time_stamp"`` or ``"sample_index"``), ``shift_m`` (from
        the newest fix to the fitted position), ``heading_known`` and ``rejected`` (the sample
        indices of the fixes rejected as outliers, :func:`fit_track`).
    """
    own = np.asarray(ds.ue_latlon_deg[row], dtype=np.float64).reshape(-1, 2)
    if int(num_fixes) == 1:
        return fit_pass_track(ds.site, own, own[-1:], [""], [0], 1)
    rows, newest, _, _ = pass_fixes(ds, row, num_fixes)
    stamps = [ds.time_stamp[r] for r in rows]
    return fit_pass_track(ds.site, own, newest, stamps, ds.index[rows], num_fixes)


def fit_pass_track(
    site,
    own_latlon_deg: ArrayLike,
    newest_latlon_deg: ArrayLike,
    time_stamps: list[str],
    sample_index: ArrayLike,
    num_fixes: int,
) -> tuple[NDArray, NDArray, dict]:
    """:func:`track_for_row` from the fixes themselves: what a streaming predictor, which keeps
    its pass's latest frames instead of a dataset, fits the UE through (the same answer).

    Parameters
    ----------
    site : meshtwin.data.site.Site
        BS position, ``ue_gps_sigma_m`` and ``ue_gps_lag_s``.
    own_latlon_deg : array_like, shape (k, 2)
        The frame's own fixes (latitude, longitude) [deg], oldest first.
    newest_latlon_deg : array_like, shape (n, 2)
        The newest fix of each of the pass's latest frames up to this one
        (:func:`pass_fixes`), in sample-index order, this frame's last.
    time_stamps : list of str, length n
        Their ``time_stamp`` fields (:func:`track_times`).
    sample_index : array_like of int, shape (n,)
        Their sample indices.
    num_fixes : int
        As :func:`track_for_row` (1: ``own_latlon_deg`` unchanged).

    Returns
    -------
    As :func:`track_for_row`.
    """
    from meshtwin.gps import enu_to_latlon, latlon_to_enu

    own = np.asarray(own_latlon_deg, dtype=np.float64).reshape(-1, 2)
    if int(num_fixes) == 1:
        info = {"fixes": 1, "times": None, "shift_m": 0.0, "heading_known": None, "rejected": []}
        return own[-1], own, info
    ref = site.bs_latlon_deg
    newest = np.asarray(newest_latlon_deg, dtype=np.float64).reshape(-1, 2)
    index = np.asarray(sample_index).reshape(-1)
    times, kind = track_times(list(time_stamps), index)
    xy = latlon_to_enu(newest[:, 0], newest[:, 1], *ref)[:, :2]
    fit = fit_track(xy, times, site.ue_gps_sigma_m)
    info = {"fixes": fit.num_fixes, "times": kind, "shift_m": 0.0, "heading_known": False}
    info["rejected"] = [int(index[k]) for k in fit.rejected]
    if fit.velocity is None and not fit.rejected:  # too few fixes: the row's own fix, exactly
        return newest[-1], newest[-1:], info
    if fit.velocity is None:  # outliers left too few fixes: the robust line's position
        lat, lon, _ = enu_to_latlon(fit.position_m[None], *ref)
        track = np.stack([lat, lon], axis=1)
        info["shift_m"] = float(np.linalg.norm(fit.position_m - xy[-1]))
        return track[-1], track, info
    # a calibrated site's GPS lag: the UE was a lag further along its track at the measurement
    lag = site.ue_gps_lag_s * (1.0 if kind == "time_stamp" else UE_TRACK_DESIGN_RATE_HZ)
    now = fit.position_m + fit.velocity * lag
    ends = [now]
    if fit.heading_known:
        ends = [now + fit.velocity * (times[0] - times[-1]), now]
    lat, lon, _ = enu_to_latlon(np.stack(ends), *ref)
    track = np.stack([lat, lon], axis=1)
    info["shift_m"] = float(np.linalg.norm(now - xy[-1]))
    info["heading_known"] = bool(fit.heading_known)
    return track[-1], track, info
