"""WGS-84 latitude/longitude <-> local East-North-Up (ENU) coordinates about a reference point.

The conversion is exact (geodetic -> Earth-centred Earth-fixed -> rotation into the tangent frame at
the reference point), so a round trip is limited only by float64 rounding (sub-micrometre within
tens of kilometres). The ENU frame is the project's world frame: metres, x = east, y = north,
z = up, origin at the reference point (the ground below the BS).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import WGS84_A_M, WGS84_B_M, WGS84_E2

__all__ = ["ecef_to_geodetic", "enu_to_latlon", "geodetic_to_ecef", "latlon_to_enu"]


def _check_latlon(lat_deg: NDArray, lon_deg: NDArray, what: str) -> None:
    if not (np.all(np.isfinite(lat_deg)) and np.all(np.isfinite(lon_deg))):
        raise ValueError(f"{what}: latitude and longitude must be finite numbers")
    if np.any(np.abs(lat_deg) > 90.0):
        bad = lat_deg[np.abs(lat_deg) > 90.0].ravel()[0]
        raise ValueError(f"{what}: latitude must lie in [-90, 90] degrees, got {bad}")
    if np.any(np.abs(lon_deg) > 360.0):
        bad = lon_deg[np.abs(lon_deg) > 360.0].ravel()[0]
        raise ValueError(f"{what}: longitude must lie in [-360, 360] degrees, got {bad}")


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, height_m: ArrayLike = 0.0) -> NDArray:
    """Convert WGS-84 geodetic coordinates to Earth-centred Earth-fixed coordinates.

    Parameters
    ----------
    lat_deg, lon_deg : array_like, shape (...)
        Geodetic latitude and longitude [deg].
    height_m : array_like, shape (...), optional
        Height above the ellipsoid [m].

    Returns
    -------
    ndarray, shape (..., 3), float64
        ECEF x, y, z [m].

    Examples
    --------
    On the equator at the prime meridian x is the semi-major axis a; at the pole z is the
    semi-minor axis b:

    >>> import numpy as np
    >>> np.round(geodetic_to_ecef(0.0, 0.0), 3).tolist()
    [6378137.0, 0.0, 0.0]
    >>> np.round(geodetic_to_ecef(90.0, 0.0), 3).tolist()
    [0.0, 0.0, 6356752.314]
    >>> geodetic_to_ecef([33.42, 33.43], [-111.93, -111.93]).shape
    (2, 3)
    """
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    lon = np.radians(np.asarray(lon_deg, dtype=np.float64))
    h = np.asarray(height_m, dtype=np.float64)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * np.sin(lat)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(xyz_m: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """Convert ECEF coordinates to WGS-84 geodetic latitude, longitude and height.

    Uses Bowring's initial value followed by Newton-like fixed-point refinement, converged to
    float64 precision for points near the Earth's surface.

    Parameters
    ----------
    xyz_m : array_like, shape (..., 3)
        ECEF x, y, z [m].

    Returns
    -------
    lat_deg, lon_deg, height_m : ndarray, shape (...)

    Examples
    --------
    The inverse of :func:`geodetic_to_ecef`, to float64 precision:

    >>> lat, lon, h = ecef_to_geodetic(geodetic_to_ecef(33.42, -111.93, 350.0))
    >>> print(f"{float(lat):.9f} {float(lon):.9f} {float(h):.6f}")
    33.420000000 -111.930000000 350.000000
    """
    xyz = np.asarray(xyz_m, dtype=np.float64)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    ep2 = (WGS84_A_M**2 - WGS84_B_M**2) / WGS84_B_M**2
    theta = np.arctan2(z * WGS84_A_M, p * WGS84_B_M)
    lat = np.arctan2(
        z + ep2 * WGS84_B_M * np.sin(theta) ** 3,
        p - WGS84_E2 * WGS84_A_M * np.cos(theta) ** 3,
    )
    for _ in range(3):
        n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    h = p / np.cos(lat) - n
    return np.degrees(lat), np.degrees(lon), h


def _enu_rotation(ref_lat_deg: float, ref_lon_deg: float) -> NDArray:
    """Rows: the east, north and up unit vectors at the reference point, in ECEF. Shape (3, 3)."""
    lat, lon = np.radians(ref_lat_deg), np.radians(ref_lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array(
        [
            [-so, co, 0.0],
            [-sl * co, -sl * so, cl],
            [cl * co, cl * so, sl],
        ]
    )


def latlon_to_enu(
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    ref_lat_deg: float,
    ref_lon_deg: float,
    height_m: ArrayLike = 0.0,
    ref_height_m: float = 0.0,
) -> NDArray:
    """Convert WGS-84 latitude/longitude to local East-North-Up coordinates.

    Parameters
    ----------
    lat_deg, lon_deg : array_like, shape (...)
        Points to convert [deg].
    ref_lat_deg, ref_lon_deg : float
        Origin of the ENU frame [deg].
    height_m : array_like, shape (...), optional
        Ellipsoidal height of the points [m].
    ref_height_m : float, optional
        Ellipsoidal height of the origin [m].

    Returns
    -------
    ndarray, shape (..., 3), float64
        East, north, up [m]. Points on the ellipsoid away from the origin have a small negative
        up component (Earth curvature: about -0.31 m at 2 km).

    Examples
    --------
    A point 0.001 deg north of the origin lies about 111 m north of it (one degree of latitude
    is about 111 km), and 1 mm below the tangent plane:

    >>> east, north, up = latlon_to_enu(33.421, -111.93, 33.42, -111.93)
    >>> print(f"{abs(east):.3f} {north:.3f} {up:.3f}")
    0.000 110.912 -0.001

    0.01 deg of longitude is cos(33.42 deg) times shorter than 0.01 deg of latitude:

    >>> east, north, up = latlon_to_enu(33.42, -111.92, 33.42, -111.93)
    >>> print(f"{east:.1f}")
    930.1
    """
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    _check_latlon(lat, lon, "latlon_to_enu(lat_deg, lon_deg)")
    _check_latlon(np.asarray(ref_lat_deg), np.asarray(ref_lon_deg), "latlon_to_enu(ref)")
    d = geodetic_to_ecef(lat, lon, height_m) - geodetic_to_ecef(
        ref_lat_deg, ref_lon_deg, ref_height_m
    )
    return d @ _enu_rotation(ref_lat_deg, ref_lon_deg).T


def enu_to_latlon(
    enu_m: ArrayLike,
    ref_lat_deg: float,
    ref_lon_deg: float,
    ref_height_m: float = 0.0,
) -> tuple[NDArray, NDArray, NDArray]:
    """Convert local East-North-Up coordinates back to WGS-84 latitude, longitude and height.

    Parameters
    ----------
    enu_m : array_like, shape (..., 3) or (..., 2)
        East, north[, up] [m]. With two columns the points are taken to lie at the reference
        height ``ref_height_m`` above the ellipsoid (the up component is solved for), which is what
        a 2-D position on the ground means.
    ref_lat_deg, ref_lon_deg : float
        Origin of the ENU frame [deg].
    ref_height_m : float, optional
        Ellipsoidal height of the origin [m].

    Returns
    -------
    lat_deg, lon_deg, height_m : ndarray, shape (...)

    Examples
    --------
    A round trip GPS -> ENU -> GPS recovers the point to 1e-9 deg and its height:

    >>> enu = latlon_to_enu(33.4215, -111.929, 33.42, -111.93, height_m=3.0)
    >>> lat, lon, h = enu_to_latlon(enu, 33.42, -111.93)
    >>> bool(abs(lat - 33.4215) < 1e-9 and abs(lon - (-111.929)) < 1e-9), round(float(h), 6)
    (True, 3.0)

    A 2-D position is a point on the ground (at the reference height):

    >>> lat, lon, h = enu_to_latlon([0.0, 110.912], 33.42, -111.93)
    >>> print(f"{float(lat):.6f} {float(lon):.6f} {abs(float(h)):.6f}")
    33.421000 -111.930000 0.000000
    """
    enu = np.asarray(enu_m, dtype=np.float64)
    if enu.ndim == 0 or enu.shape[-1] not in (2, 3):
        raise ValueError(
            f"enu_to_latlon(enu_m): expected shape (..., 2) or (..., 3), got {enu.shape}"
        )
    if not np.all(np.isfinite(enu)):
        raise ValueError("enu_to_latlon(enu_m): coordinates must be finite")
    _check_latlon(np.asarray(ref_lat_deg), np.asarray(ref_lon_deg), "enu_to_latlon(ref)")
    rot = _enu_rotation(ref_lat_deg, ref_lon_deg)
    origin = geodetic_to_ecef(ref_lat_deg, ref_lon_deg, ref_height_m)
    if enu.shape[-1] == 3:
        return ecef_to_geodetic(origin + enu @ rot)
    # 2-D: find the up component that puts the point at the reference height. The height error
    # changes almost one-for-one with up, so a few fixed-point steps converge to float precision.
    up = np.zeros(enu.shape[:-1])
    for _ in range(4):
        full = np.concatenate([enu, up[..., None]], axis=-1)
        _, _, h = ecef_to_geodetic(origin + full @ rot)
        up = up - (h - ref_height_m)
    full = np.concatenate([enu, up[..., None]], axis=-1)
    return ecef_to_geodetic(origin + full @ rot)
