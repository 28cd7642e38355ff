"""The BS's uniform linear array: angular grid, steering vectors and the element pattern.

The array lies along the BS frame's y axis (left of the boresight), centred on the origin, with
element n at y_n = (n - (N - 1) / 2) * d, d in wavelengths. A plane wave arriving from azimuth
alpha and elevation e has the per-element response
a_n = exp(+j 2 pi d (n - (N - 1) / 2) sin(alpha) cos(e)), the same phase convention as Sionna RT's
synthetic arrays (exp(+j 2 pi / lambda r_n . k)).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import (
    ANGLE_BIN_WIDTH_DEG,
    ANGLE_GRID_START_DEG,
    ELEMENT_HPBW_DEG,
    ELEMENT_MAX_ATTENUATION_DB,
    ELEMENT_MAX_GAIN_DBI,
    ELEMENT_SPACING_WAVELENGTHS,
    NUM_ANGLE_BINS,
    NUM_ANTENNAS,
)

__all__ = ["ELEMENT_PATTERNS", "angle_grid_deg", "element_gain", "steering_vector"]

#: Element patterns understood by :func:`element_gain`.
ELEMENT_PATTERNS = ("tr38901", "iso")


def angle_grid_deg() -> NDArray:
    """The profile's azimuth grid alpha_j = -90 + j degrees, j = 0..179. Shape (180,), [deg].

    Examples
    --------
    >>> grid = angle_grid_deg()
    >>> grid.shape, float(grid[0]), float(grid[90]), float(grid[-1])
    ((180,), -90.0, 0.0, 89.0)
    """
    return ANGLE_GRID_START_DEG + ANGLE_BIN_WIDTH_DEG * np.arange(NUM_ANGLE_BINS, dtype=np.float64)


def steering_vector(
    azimuth_deg: ArrayLike,
    num_antennas: int = NUM_ANTENNAS,
    spacing_wavelengths: float = ELEMENT_SPACING_WAVELENGTHS,
    elevation_deg: ArrayLike = 0.0,
) -> NDArray:
    """Array response of the ULA to a plane wave (unnormalised: every entry has modulus 1).

    Parameters
    ----------
    azimuth_deg : array_like, shape (...)
        Azimuth of arrival from the boresight [deg], counter-clockwise.
    num_antennas : int
        Number of elements N.
    spacing_wavelengths : float
        Element spacing d [wavelengths].
    elevation_deg : array_like, shape (...), optional
        Elevation above the horizontal [deg]; broadcast against ``azimuth_deg``.

    Returns
    -------
    ndarray, shape (..., num_antennas), complex128

    Examples
    --------
    Every entry has modulus 1; with half-wavelength spacing a wave from 30 deg advances the
    phase by pi sin(30 deg) = pi / 2 from one element to the next:

    >>> import numpy as np
    >>> a = steering_vector(30.0, num_antennas=4)
    >>> a.shape, bool(np.allclose(np.abs(a), 1.0))
    ((4,), True)
    >>> np.round(np.angle(a[1:] / a[:-1]) / np.pi, 6).tolist()
    [0.5, 0.5, 0.5]

    Matched to itself, the 16-element response adds up coherently (gain N); one row per azimuth:

    >>> a = steering_vector(20.0)
    >>> round(float(abs(a.conj() @ a)), 6)
    16.0
    >>> steering_vector([-20.0, 0.0, 20.0]).shape
    (3, 16)
    """
    if int(num_antennas) < 1:
        raise ValueError(f"num_antennas must be >= 1, got {num_antennas}")
    if not float(spacing_wavelengths) > 0:
        raise ValueError(f"spacing_wavelengths must be positive, got {spacing_wavelengths}")
    az = np.radians(np.asarray(azimuth_deg, dtype=np.float64))
    el = np.radians(np.asarray(elevation_deg, dtype=np.float64))
    u = np.sin(az) * np.cos(el)
    n = np.arange(num_antennas) - (num_antennas - 1) / 2.0
    return np.exp(1j * 2.0 * np.pi * spacing_wavelengths * u[..., None] * n)


def element_gain(azimuth_deg: ArrayLike, pattern: str = "tr38901") -> NDArray:
    """Power gain of one array element in the horizontal plane (linear, dimensionless).

    Parameters
    ----------
    azimuth_deg : array_like, shape (...)
        Azimuth from the boresight [deg].
    pattern : {"tr38901", "iso"}
        ``"tr38901"``: 3GPP TR 38.901 Table 7.3-1 horizontal cut, 8 dBi peak, 65 deg half-power
        beamwidth, 30 dB floor. ``"iso"``: 1 in every direction.

    Returns
    -------
    ndarray, shape (...)

    Examples
    --------
    8 dBi at the boresight, 3 dB less at half the half-power beamwidth (32.5 deg), the 30 dB
    floor behind the array:

    >>> import numpy as np
    >>> np.round(10 * np.log10(element_gain([0.0, 32.5, 90.0, 180.0])), 3).tolist()
    [8.0, 5.0, -15.006, -22.0]
    >>> element_gain([0.0, 45.0], pattern="iso").tolist()
    [1.0, 1.0]
    """
    az = np.asarray(azimuth_deg, dtype=np.float64)
    if pattern == "iso":
        return np.ones_like(az)
    if pattern == "tr38901":
        wrapped = (az + 180.0) % 360.0 - 180.0
        att_db = np.minimum(12.0 * (wrapped / ELEMENT_HPBW_DEG) ** 2, ELEMENT_MAX_ATTENUATION_DB)
        return 10.0 ** ((ELEMENT_MAX_GAIN_DBI - att_db) / 10.0)
    raise ValueError(f"element pattern must be one of {ELEMENT_PATTERNS}, got {pattern!r}")
