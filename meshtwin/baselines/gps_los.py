"""GPS-LoS baseline (the paper's Section V-B): assume line of sight to the GPS position.

The beams are ranked by their pattern value at the UE's azimuth seen from the BS, computed from
the UE's GPS fix, the BS's GPS reference and the BS pose. The same ranking over the L1 codebook is
the L1 counterpart.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.beams.codebook import Codebook, pattern_at
from meshtwin.camera import BSPose
from meshtwin.gps import latlon_to_enu
from meshtwin.metrics import rank_beams

__all__ = ["gps_los_ranking", "gps_los_scores", "ue_azimuth_deg"]


def ue_azimuth_deg(
    ue_latlon_deg: ArrayLike, reference_latlon_deg: ArrayLike, bs: BSPose
) -> NDArray:
    """Azimuth of each UE GPS fix from the BS boresight [deg], counter-clockwise.

    Parameters
    ----------
    ue_latlon_deg : array_like, shape (num_samples, 2)
        UE latitude and longitude [deg].
    reference_latlon_deg : array_like, shape (2,)
        Latitude and longitude [deg] of the world frame's origin (the ground below the BS).
    bs : BSPose
        BS pose in that world frame.

    Returns
    -------
    ndarray, shape (num_samples,)
    """
    ue = np.atleast_2d(np.asarray(ue_latlon_deg, dtype=np.float64))
    ref = np.asarray(reference_latlon_deg, dtype=np.float64)
    if ue.ndim != 2 or ue.shape[1] != 2:
        raise ValueError(f"ue_latlon_deg: expected shape (num_samples, 2), got {ue.shape}")
    if ref.shape != (2,):
        raise ValueError(f"reference_latlon_deg: expected shape (2,), got {ref.shape}")
    enu = latlon_to_enu(ue[:, 0], ue[:, 1], ref[0], ref[1])
    enu[:, 2] = bs.position_m[2]  # azimuth only: ignore the height difference
    return bs.azimuth_deg(enu)


def gps_los_scores(ue_azimuth: ArrayLike, codebook: Codebook) -> NDArray:
    """Pattern value of every beam at the UE azimuth. Shape (num_samples, num_beams), linear."""
    return pattern_at(codebook, ue_azimuth)


def gps_los_ranking(ue_azimuth: ArrayLike, codebook: Codebook) -> NDArray:
    """Beams ranked by their pattern value at the UE azimuth (best first, 0-based).

    Parameters
    ----------
    ue_azimuth : array_like, shape (num_samples,)
        UE azimuth from the boresight [deg] (see :func:`ue_azimuth_deg`).
    codebook : Codebook
        L2 for the L2 task, L1 for the L1 task.

    Returns
    -------
    ndarray of int, shape (num_samples, num_beams)
    """
    return rank_beams(gps_los_scores(ue_azimuth, codebook))
