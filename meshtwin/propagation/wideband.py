"""The per-element channel across the band: what a wideband power detector averages over.

The receiver measures beam power over its bandwidth, so multipath that cancels at one frequency
(a notch of the narrowband channel) averages out. Both the synthetic generator's measurement
model and the mesh twin's beam powers use :func:`wideband_channel`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["wideband_channel"]


def wideband_channel(
    coefficients: NDArray, delay_s: NDArray, bandwidth_hz: float, subcarriers: int
) -> NDArray:
    """Per-element channel at ``subcarriers`` frequencies spread evenly over the band.

    h_n(f_m) = sum_p c_np exp(-j 2 pi f_m (tau_p - tau_min)), f_m = (m - (M - 1) / 2) B / M
    (baseband offsets from the carrier, where the coefficients c_np already hold the carrier
    phase). With M = 1 this is the narrowband channel sum_p c_np.

    Parameters
    ----------
    coefficients : ndarray, shape (num_antennas, num_paths), complex
        Per-element, per-path coefficients at the carrier.
    delay_s : ndarray, shape (num_paths,)
        Path delays [s].
    bandwidth_hz : float
        Measured bandwidth B [Hz].
    subcarriers : int
        Frequencies M >= 1.

    Returns
    -------
    ndarray, shape (subcarriers, num_antennas), complex
    """
    m = int(subcarriers)
    f_hz = (np.arange(m) - (m - 1) / 2.0) * (float(bandwidth_hz) / m)
    tau = np.asarray(delay_s, dtype=np.float64)
    rel = tau - tau.min() if tau.size else tau
    phase = np.exp(-2j * np.pi * f_hz[:, None] * rel[None, :])  # (M, num_paths)
    return phase @ np.asarray(coefficients).T
