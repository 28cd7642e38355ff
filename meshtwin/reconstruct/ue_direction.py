"""The UE's direction from its car's image extent, corrected for the car's depth and cut ends.

The UE antenna sits on the middle of its car's roof. The camera sees the car's horizontal
angular extent, the azimuths (from the camera) between its silhouette's two ends. The middle of
that extent is the car's middle only for a car seen head-on: seen obliquely, a car's two ends
lie at different ranges and the visible end face adds its depth on one side, so the middle of
the extent leans towards the boresight. Measured on 40 retuned ``synth32`` samples with
``noisy:mild`` perception: +1.2 deg on average for UEs beyond -35 deg (up to +4.8 deg where the
car is cut by the image border), -0.4 deg at +15..+35 deg, about 0 within +-35 deg of the
boresight's left half -- a one-beam error at the codebook's outer beams.

:func:`centre_azimuth` inverts the geometry instead: the car is a box of its class's length and
width, oriented along a known axis (the UE's motion, or the street), its middle at the GPS fix's
range from the camera; the azimuth of its middle is the one whose predicted extent
(:func:`box_azimuth_extent`) matches the observed one -- the middle of both ends where both are
seen, the one seen end where the other is cut (by the image border or a nearer object).

Azimuths here are ENU angles from the east axis, counter-clockwise [rad].
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from meshtwin.camera import Camera

__all__ = ["azimuth_extent", "box_azimuth_extent", "centre_azimuth", "hidden_azimuth_ends"]

#: The silhouette's azimuths are binned in bins of this many pixel columns: neighbouring columns
#: of the object always share or touch a bin, a stray pixel two columns or more away does not.
EXTENT_BIN_COLUMNS = 2.0

#: The extent-matching iteration stops when the residual is below this [rad] ...
SOLVE_TOL_RAD = 1e-7

#: ... or after this many steps.
SOLVE_MAX_STEPS = 50


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def azimuth_extent(azimuth_rad: ArrayLike, column_rad: float) -> tuple[float, float]:
    """The ends of an object's silhouette from its points' azimuths from the camera.

    Each column of pixels holds as many points as the object is tall in the image there, so an
    end of an obliquely seen car (far, short in the image) holds fewer points per degree than
    the other: a percentile of the points cuts that end short by up to a degree (measured on
    ``synth32``). Here the azimuths fall into bins of :data:`EXTENT_BIN_COLUMNS` pixel columns;
    the silhouette is the run of consecutive non-empty bins that holds the most points, and its
    ends are that run's outermost points, whatever the density inside. Stray pixels a few
    columns away from the object fall outside the run.

    Parameters
    ----------
    azimuth_rad : array_like, shape (n,)
        Unwrapped azimuths of the object's points [rad].
    column_rad : float
        Angular width of one pixel column [rad] (``1 / fx_px`` at the image centre).

    Returns
    -------
    (float, float)
        Low and high end [rad].

    Examples
    --------
    A car's points, dense at its near end, sparse at its far end, and one stray pixel, seen by a
    camera of 0.2 deg per column:

    >>> a = np.radians(np.r_[np.linspace(10, 20, 4000), np.linspace(20, 30, 60), [45.0]])
    >>> [round(float(np.degrees(v)), 2) for v in azimuth_extent(a, np.radians(0.2))]
    [10.0, 30.0]
    >>> [round(float(np.degrees(v)), 2) for v in np.percentile(a, [1, 99])]
    [10.1, 23.29]
    """
    a = np.asarray(azimuth_rad, dtype=np.float64).ravel()
    a = a[np.isfinite(a)]
    lo = float(a.min())
    bins = ((a - lo) / (EXTENT_BIN_COLUMNS * float(column_rad))).astype(np.int64)
    counts = np.bincount(bins)
    occupied = counts > 0
    # runs of consecutive occupied bins: their starts and ends (inclusive)
    edges = np.diff(np.r_[0, occupied.astype(np.int8), 0])
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1
    best = int(np.argmax([counts[i : j + 1].sum() for i, j in zip(starts, stops, strict=True)]))
    keep = (bins >= starts[best]) & (bins <= stops[best])
    return float(a[keep].min()), float(a[keep].max())


def box_azimuth_extent(
    azimuth_rad: float,
    range_m: float,
    axis: ArrayLike,
    length_m: float,
    width_m: float,
) -> tuple[float, float]:
    """The azimuths of a box's silhouette ends seen from the origin.

    Parameters
    ----------
    azimuth_rad : float
        Direction of the box's middle from the observer [rad].
    range_m : float
        Horizontal distance of the box's middle from the observer [m]; larger than the box's
        half diagonal.
    axis : array_like, shape (2,)
        Horizontal direction of the box's length (need not be unit length).
    length_m, width_m : float
        The box's length (along ``axis``) and width [m].

    Returns
    -------
    (float, float)
        Lowest and highest azimuth of its four vertical edges [rad], unwrapped about
        ``azimuth_rad``.

    Examples
    --------
    A 4 m by 2 m box 10 m ahead, seen side-on, spans atan(2/9) on both sides:

    >>> lo, hi = box_azimuth_extent(0.0, 10.0, [0.0, 1.0], 4.0, 2.0)
    >>> round(float(np.degrees(hi)), 3), round(float(np.degrees(lo)), 3)
    (12.529, -12.529)
    """
    u = np.asarray(axis, dtype=np.float64)
    u = u / np.linalg.norm(u)
    w = np.array([-u[1], u[0]])
    c = range_m * np.array([np.cos(azimuth_rad), np.sin(azimuth_rad)])
    signs = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.float64)
    corners = c + signs[:, :1] * (length_m / 2) * u + signs[:, 1:] * (width_m / 2) * w
    az = azimuth_rad + _wrap(np.arctan2(corners[:, 1], corners[:, 0]) - azimuth_rad)
    return float(az.min()), float(az.max())


def centre_azimuth(
    extent_rad: tuple[float, float],
    range_m: float,
    axis: ArrayLike,
    length_m: float,
    width_m: float,
    hidden: tuple[bool, bool] = (False, False),
) -> float:
    """The azimuth of a box's middle from its observed silhouette ends.

    Parameters
    ----------
    extent_rad : (float, float)
        Observed lowest and highest azimuth of the box's silhouette [rad] (unwrapped: low < high).
    range_m : float
        Horizontal distance of its middle from the observer [m] (e.g. from a GPS fix).
    axis : array_like, shape (2,)
        Horizontal direction of its length.
    length_m, width_m : float
        Its length and width [m].
    hidden : (bool, bool)
        Whether the low and the high end are hidden (cut by the image border or a nearer
        object): the observed value of a hidden end is where the view stops, not the box's end.

    Returns
    -------
    float
        Azimuth [rad] whose predicted extent matches: the middle of both ends where both are
        seen, the seen end where one is hidden. The extent's middle where both are hidden, where
        the observer is inside the box's reach (range below its half diagonal) or where the
        match lands more than the extent's width outside it (no such box fits).

    Examples
    --------
    A car whose extent runs from 30 to 40 deg: its middle, 15 m away with its length across the
    view (along north), lies further out than the extent's middle, 35 deg:

    >>> a = centre_azimuth(np.radians([30.0, 40.0]), 15.0, [0.0, 1.0], 4.5, 1.8)
    >>> round(float(np.degrees(a)), 2)
    35.33
    """
    lo, hi = (float(v) for v in extent_rad)
    middle = (lo + hi) / 2
    if (hidden[0] and hidden[1]) or range_m <= np.hypot(length_m, width_m) / 2:
        return middle
    phi = middle
    for _ in range(SOLVE_MAX_STEPS):
        p_lo, p_hi = box_azimuth_extent(phi, range_m, axis, length_m, width_m)
        if hidden[1]:
            residual = p_lo - lo
        elif hidden[0]:
            residual = p_hi - hi
        else:
            residual = (p_lo + p_hi) / 2 - (lo + hi) / 2
        phi -= residual
        if abs(residual) < SOLVE_TOL_RAD:
            break
    if not lo - (hi - lo) <= phi <= hi + (hi - lo):  # no box of this size fits: keep the middle
        return middle
    return float(phi)


def hidden_azimuth_ends(
    camera: Camera, point_m: ArrayLike, left: bool, right: bool
) -> tuple[bool, bool]:
    """An object's cut image sides as its cut azimuth ends.

    Parameters
    ----------
    camera : Camera
    point_m : array_like, shape (3,)
        A point of the object, ENU [m], in front of the camera.
    left, right : bool
        Whether its left and right image side is cut
        (:func:`meshtwin.reconstruct.occlusion.occluded_sides`).

    Returns
    -------
    (bool, bool)
        Whether its low- and high-azimuth end is cut: azimuths grow to the left of the image
        (counter-clockwise seen from above), found by projecting a small step of growing azimuth.
    """
    p = np.asarray(point_m, dtype=np.float64)
    d = p[:2] - camera.pose.position_m[:2]
    step = 1e-3 * np.array([-d[1], d[0], 0.0])  # 1 mrad of growing azimuth at the point's range
    high_right = camera.moves_right(p, step)
    return (bool(left), bool(right)) if high_right else (bool(right), bool(left))
