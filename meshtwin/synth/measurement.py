"""The receiver's measurement model: the per-element channel over the band and the beam sweep
with thermal noise (what the synthetic generator records as measured beam powers)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from meshtwin.propagation.wideband import wideband_channel

__all__ = ["KT_MW_PER_HZ", "measure_beam_powers", "wideband_channel"]

#: Boltzmann constant times the reference temperature 290 K, in mW/Hz (-174 dBm/Hz).
KT_MW_PER_HZ = 1.380649e-23 * 290.0 * 1e3


def measure_beam_powers(
    channel: NDArray,
    weights: NDArray,
    tx_power_dbm: float,
    noise_power_mw: float,
    phase_errors_rad: NDArray,
    snapshots: int,
    rng: np.random.Generator,
) -> tuple[NDArray, NDArray]:
    """The receiver's beam sweep: y_k = mean_{s, m} |w_k^H (sqrt(P_tx) g h_m + n_{s,m})|^2.

    The power detector averages over the ``snapshots`` and, for a wideband channel, over its
    frequencies m (each with the same per-element noise power, so the signal-to-noise ratio
    does not depend on how finely the band is sampled).

    Parameters
    ----------
    channel : ndarray, shape (num_antennas,) or (num_frequencies, num_antennas), complex
        Per-element channel h (amplitude gain), narrowband or at several frequencies
        (:func:`wideband_channel`).
    weights : ndarray, shape (num_beams, num_antennas), complex
        Combining weights w_k (their norm scales signal and noise alike).
    tx_power_dbm : float
        UE transmit power [dBm].
    noise_power_mw : float
        Thermal noise power per element [mW] (kTBF).
    phase_errors_rad : ndarray, shape (num_antennas,)
        Static per-element phase errors g = exp(j phi) [rad].
    snapshots : int
        Noisy snapshots averaged per beam.
    rng : numpy Generator

    Returns
    -------
    measured_mw, noiseless_mw : ndarray, shape (num_beams,)
    """
    h = np.asarray(channel)
    signal = np.sqrt(10 ** (tx_power_dbm / 10)) * np.exp(1j * phase_errors_rad) * h
    if h.ndim == 1:  # narrowband: one frequency
        clean = weights.conj() @ signal  # (num_beams,)
        shape = (weights.shape[0], int(snapshots), weights.shape[1])
        noise = rng.normal(size=shape) + 1j * rng.normal(size=shape)
        noise *= np.sqrt(noise_power_mw / 2)
        noisy = clean[:, None] + np.einsum("kn,ksn->ks", weights.conj(), noise)
        return np.mean(np.abs(noisy) ** 2, axis=1), np.abs(clean) ** 2
    clean = signal @ weights.conj().T  # (num_frequencies, num_beams)
    shape = (int(snapshots), h.shape[0], weights.shape[1])
    noise = rng.normal(size=shape) + 1j * rng.normal(size=shape)
    noise *= np.sqrt(noise_power_mw / 2)
    noisy = clean[None] + noise @ weights.conj().T  # (snapshots, num_frequencies, num_beams)
    return np.mean(np.abs(noisy) ** 2, axis=(0, 1)), np.mean(np.abs(clean) ** 2, axis=0)
