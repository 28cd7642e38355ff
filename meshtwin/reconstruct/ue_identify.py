"""Which detected vehicle is the UE's own, and where its antenna is: the GPS fix matched to the
car-like objects near it, the antenna moved onto the camera ray through the car's middle.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.reconstruct.ue_direction import azimuth_extent, centre_azimuth

__all__ = [
    "UE_ALONG_RAY_WEIGHT",
    "UE_EXTENT_PERCENTILE",
    "UE_MATCH_RADIUS_M",
    "UE_OCCLUSION_M",
    "UE_RAY_GATE_SIGMAS",
    "UE_RAY_GATE_SLACK_M",
    "identify_ue",
    "ue_on_camera_ray",
    "ue_ray_gate_m",
]

#: Percentile of the UE car's point azimuths taken as its image extent's ends (robust to a few
#: stray mask pixels) [%].
UE_EXTENT_PERCENTILE = 1.0

#: The UE is the object with a point within this horizontal distance of the GPS fix [m].
UE_MATCH_RADIUS_M = 3.0

#: A candidate is the UE only if the camera ray through its car's middle (:func:`ue_on_camera_ray`
#: with its class's size, as :func:`meshtwin.reconstruct.build.build_twin` places the antenna)
#: passes within :func:`ue_ray_gate_m` of the GPS fix horizontally: the UE's antenna is on its
#: car's roof, so the ray misses the fix by the GPS error's cross-ray part and the antenna's small
#: offset from the car's middle, while a car ahead of or behind the UE in its own lane, whose end
#: comes within :data:`UE_MATCH_RADIUS_M` of the fix, has its middle 5-7 m away. The gate adds in
#: quadrature this slack for the antenna's offset and the middle's error [m]. It was 2.0 m while
#: the ray went through the middle of the car's image extent, which leans by up to 2 m; chosen on
#: 4 x 150 samples at 960x540 with ``noisy:mild`` perception (with the ranking of
#: :func:`identify_ue`, UE azimuths from the BS > 4 deg off: 22 -> 16 on 4 x 150 other samples,
#: 38 -> 27 on 4 x 300 more) ...
UE_RAY_GATE_SLACK_M = 0.5

#: ... and this many standard deviations of the GPS error per axis (the site's
#: ``ue_gps_sigma_m``): 1.6 m for a 0.5 m receiver, 3.0 m for a 1.0 m one.
UE_RAY_GATE_SIGMAS = 3.0

#: Weight of the along-ray part of a candidate's offset from the fix when the candidates are
#: ranked (:func:`identify_ue`): the visible points' median range lies up to about 2 m short of
#: the antenna's for a near car seen from above, while the cross-ray part is the car's middle
#: ray's, good to a fraction of a degree (chosen on 4 x 300 samples: mean UE azimuth error
#: 0.376 deg with weight 1, 0.365 deg with 0.5).
UE_ALONG_RAY_WEIGHT = 0.5

#: A candidate whose points near the fix are this much closer to the camera than the fix is an
#: occluder in front of the UE, not the UE [m] (a car's visible surfaces lie within about 2 m of
#: its roof antenna).
UE_OCCLUSION_M = 2.5


def ue_on_camera_ray(
    points_m: NDArray,
    fix_m: NDArray,
    eye_m: NDArray,
    *,
    car_size_m: tuple[float, float] | None = None,
    car_axis: ArrayLike | None = None,
    hidden_ends: tuple[bool, bool] = (False, False),
    column_rad: float | None = None,
) -> NDArray:
    """The UE antenna moved onto the camera ray through the middle of its car's image extent.

    The image fixes the car's direction from the camera to a fraction of a degree; a GPS fix is
    off by metres, degrees at street range. The antenna is placed on the horizontal ray from the
    camera through the middle of the car's horizontal angular extent (between the
    :data:`UE_EXTENT_PERCENTILE`-th and the opposite percentile of its visible points' azimuths
    from the camera), at the GPS fix's horizontal range from the camera and the fix's height.
    The azimuths are those of the pixels, whatever their depth, so depth noise does not move the
    ray; the centroid of the visible points did, and leaned towards the nearer end of the car
    (measured on 100 synth31 samples: median error 0.31 deg with noisy depth, 0.18 deg with the
    extent's middle).

    With the car's size and length axis (``car_size_m``, ``car_axis``) the ray goes through the
    car's middle instead of its extent's middle: seen obliquely, a car's extent leans towards the
    boresight (its two ends at different ranges, its end face visible), by about a degree beyond
    35 deg off the boresight, several where the image border cuts the car
    (:func:`meshtwin.reconstruct.ue_direction.centre_azimuth`, which also takes the one seen
    end where ``hidden_ends`` says the other is cut).

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        The UE car's visible points, ENU [m].
    fix_m : ndarray, shape (3,)
        The UE antenna from the GPS fix, ENU [m].
    eye_m : ndarray, shape (3,)
        The camera centre, ENU [m].
    car_size_m : (float, float), optional
        The car's length and width [m] (its class's typical size).
    car_axis : array_like, shape (2,), optional
        Horizontal direction of the car's length (ENU).
    hidden_ends : (bool, bool)
        Whether the extent's low- and high-azimuth ends are cut (image border, nearer object).
    column_rad : float, optional
        Angular width of a pixel column [rad], for the extent's ends with the car's size
        (:func:`meshtwin.reconstruct.ue_direction.azimuth_extent`); required with it.

    Returns
    -------
    ndarray, shape (3,)

    Examples
    --------
    >>> p = np.array([[10.0, 1.0, 1.0], [12.0, -1.2, 1.0]])  # a car ahead (east), ends at +-5.7 deg
    >>> (ue_on_camera_ray(p, np.array([0.0, 10.0, 1.6]), np.zeros(3)).round(6) + 0.0).tolist()
    [10.0, 0.0, 1.6]
    """
    fix = np.asarray(fix_m, dtype=np.float64)
    eye = np.asarray(eye_m, dtype=np.float64)
    d = np.asarray(points_m, dtype=np.float64)[:, :2] - eye[:2]
    d = d[np.all(np.isfinite(d), axis=1) & (np.linalg.norm(d, axis=1) > 0)]
    if len(d) == 0:
        return fix
    azimuth = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    rng = float(np.linalg.norm(fix[:2] - eye[:2]))
    if car_size_m is not None and car_axis is not None:
        if column_rad is None:
            raise ValueError("ue_on_camera_ray: car_size_m needs column_rad, a pixel's width")
        ends = azimuth_extent(azimuth, column_rad)
        middle = centre_azimuth(ends, rng, car_axis, *car_size_m, hidden=hidden_ends)
    else:
        lo, hi = np.percentile(azimuth, [UE_EXTENT_PERCENTILE, 100 - UE_EXTENT_PERCENTILE])
        middle = (lo + hi) / 2
    ray = np.array([np.cos(middle), np.sin(middle)])
    xy = eye[:2] + ray * rng
    return np.array([xy[0], xy[1], fix[2]])


def ue_ray_gate_m(gps_sigma_m: float) -> float:
    """The UE identification's ray gate [m] for GPS fixes with this error per axis [m]:
    :data:`UE_RAY_GATE_SLACK_M` and :data:`UE_RAY_GATE_SIGMAS` standard deviations added in
    quadrature (independent errors).

    >>> round(ue_ray_gate_m(0.5), 2)
    1.58
    >>> round(ue_ray_gate_m(1.0), 2), ue_ray_gate_m(0.0)
    (3.04, 0.5)
    """
    return float(np.hypot(UE_RAY_GATE_SLACK_M, UE_RAY_GATE_SIGMAS * float(gps_sigma_m)))


def identify_ue(
    points: dict[int, NDArray],
    ue_xyz_m: NDArray,
    eye_m: NDArray | None = None,
    ray_gate_m: float | None = None,
    on_ray_m: dict[int, NDArray] | None = None,
) -> tuple[int | None, float]:
    """The UE's own vehicle among the objects near the GPS fix.

    A candidate has a point within :data:`UE_MATCH_RADIUS_M` of the fix horizontally. Without
    ``eye_m`` the one with the nearest point is taken. With the camera centre ``eye_m``, the one
    whose position estimate lies nearest the fix: the point of its middle camera ray (``on_ray_m``)
    at its points' median horizontal range from the camera. Ranked by their nearest points, a big
    van beside the UE whose side comes closer to the fix than the UE's own small car won; ranked
    by this estimate, it loses (with :data:`UE_RAY_GATE_SLACK_M`, measured on 4 x 300 960x540
    samples with ``noisy:mild`` perception: UE azimuths > 4 deg off 38 -> 27). The part of the
    offset along the ray counts :data:`UE_ALONG_RAY_WEIGHT`.

    Parameters
    ----------
    points : dict of id -> ndarray, shape (n, 3)
        Object points, ENU [m].
    ue_xyz_m : ndarray, shape (3,) or (2,)
        The UE's GPS fix (antenna), ENU [m].
    eye_m : ndarray, shape (3,), optional
        Camera centre. When given, a candidate whose points near the fix are more than
        :data:`UE_OCCLUSION_M` closer to the camera than the fix is taken as an occluder in
        front of a hidden UE and rejected.
    ray_gate_m : float, optional
        With ``eye_m``: reject a candidate whose middle camera ray passes farther than this from
        the fix horizontally [m] (e.g. :func:`ue_ray_gate_m`).
    on_ray_m : dict of id -> ndarray, shape (3,), optional
        With ``eye_m``: each candidate's antenna on its middle camera ray at the fix's range, ENU
        [m] (:func:`ue_on_camera_ray` with the class's size, as
        :func:`meshtwin.reconstruct.build.build_twin` computes it); a candidate missing here gets
        :func:`ue_on_camera_ray` of its points (its image extent's middle).

    Returns
    -------
    (instance id or None, distance [m])
        The distance is the candidate's nearest point's from the fix. None when no
        (unoccluding, gated) object lies within :data:`UE_MATCH_RADIUS_M`.

    Examples
    --------
    The fix is 2 m from the end of the car ahead of the UE and 0.4 m from the UE's own side; a
    car seen from the camera at the origin:

    >>> ahead = np.array([[14.0, 3.0, 1.0], [14.0, 7.4, 1.0]])
    >>> own = np.array([[14.0, -2.0, 1.0], [14.0, 1.6, 1.0]])
    >>> fix = np.array([15.0, 0.0, 1.6])
    >>> identify_ue({1: ahead}, fix + [0, 1.0, 0], np.zeros(3))[0]
    1
    >>> identify_ue({1: ahead}, fix + [0, 1.0, 0], np.zeros(3), ray_gate_m=2.5)[0] is None
    True
    >>> identify_ue({1: ahead, 2: own}, fix, np.zeros(3), ray_gate_m=2.5)[0]
    2
    """
    fix = np.asarray(ue_xyz_m, dtype=np.float64)
    on_ray_m = on_ray_m or {}
    found = []
    for k, p in points.items():
        if len(p) == 0:
            continue
        dist = np.linalg.norm(p[:, :2] - fix[:2], axis=1)
        d = float(dist.min())
        if d > UE_MATCH_RADIUS_M:
            continue
        rank = d
        if eye_m is not None and fix.size == 3:
            near = p[dist <= UE_MATCH_RADIUS_M]
            in_front = np.linalg.norm(fix - eye_m) - np.median(np.linalg.norm(near - eye_m, axis=1))
            if in_front > UE_OCCLUSION_M:
                continue
            on_ray = np.asarray(on_ray_m[k]) if k in on_ray_m else ue_on_camera_ray(p, fix, eye_m)
            if ray_gate_m is not None and np.linalg.norm(on_ray[:2] - fix[:2]) > ray_gate_m:
                continue
            rank = _estimate_offset_m(p, fix, eye_m, on_ray)
        found.append((rank, k, d))
    if not found:
        return None, np.inf
    _, k, d = min(found)
    return k, d


def _estimate_offset_m(
    points_m: NDArray, fix_m: NDArray, eye_m: NDArray, on_ray_m: NDArray
) -> float:
    """Horizontal offset [m] of the fix (3,) from a candidate's position estimate: the point of
    the camera ray through ``on_ray_m`` (3,) at the median horizontal range of ``points_m``
    (n, 3) from ``eye_m`` (3,); the part along the ray weighted by :data:`UE_ALONG_RAY_WEIGHT`."""
    ray = np.asarray(on_ray_m, dtype=np.float64)[:2] - eye_m[:2]
    norm = float(np.linalg.norm(ray))
    if norm == 0.0:
        return float(np.linalg.norm(points_m[:, :2] - fix_m[:2], axis=1).min())
    unit = ray / norm
    r = float(np.median(np.linalg.norm(points_m[:, :2] - eye_m[:2], axis=1)))
    residual = eye_m[:2] + unit * r - fix_m[:2]
    along = float(residual @ unit)
    across = float(np.linalg.norm(residual - along * unit))
    return float(np.hypot(across, UE_ALONG_RAY_WEIGHT * along))
