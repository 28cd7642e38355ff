"""Beam decisions under unknown path phases: rankings that hedge against fading.

A reconstructed twin predicts its paths' directions, delays and powers, but not their relative
phases: its geometry is off by decimetres, a hundred wavelengths at 60 GHz. When two strong paths
arrive from one direction (the line of sight and the UE car's roof reflection), they add or cancel
by millimetres, and the best beam then lies elsewhere (a facade reflection). The beam powers'
*expectation* over the phases is the incoherent sum (``MeshSimConfig(combining="incoherent")``),
which picks the beam of highest mean power but puts its neighbours second and third. A top-3
list is swept by the BS, and the DBA score credits the nearest of its first K beams, so the list
is worth more when it covers the other likely outcome as well.

:func:`random_phase_powers` draws the coherent beam powers with independent, uniform path phases;
:func:`expected_dba_ranking` picks the first ``max_k`` beams greedily, each maximising the
expected DBA given those before it, over those draws (the rest by mean power);
:func:`best_probability_ranking` ranks by the chance of being the best beam (for the six-beam L1
task, where a distance credit is not defined).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import DBA_DELTA, DBA_MAX_K, PHASE_DRAWS

#: Expected-distance costs closer than this count as a tie (float noise of the means).
_TIE = 1e-12

__all__ = [
    "best_probability_ranking",
    "expected_dba_ranking",
    "path_beam_responses",
    "random_phase_powers",
]


def path_beam_responses(weights: ArrayLike, coefficients: ArrayLike) -> NDArray:
    """Each path's complex response through each beam, w_k^H c_p.

    Parameters
    ----------
    weights : array_like, shape (num_beams, num_antennas), complex
        Beam weights (a :class:`~meshtwin.beams.codebook.Codebook`'s ``weights``).
    coefficients : array_like, shape (num_antennas, num_paths), complex
        Per-element, per-path coefficients.

    Returns
    -------
    ndarray, shape (num_paths, num_beams), complex
    """
    w = np.asarray(weights)
    c = np.asarray(coefficients)
    if w.ndim != 2 or c.ndim != 2 or c.shape[0] != w.shape[1]:
        raise ValueError(
            f"weights (num_beams, num_antennas) and coefficients (num_antennas, num_paths) do not "
            f"match: {w.shape} and {c.shape}"
        )
    return (w.conj() @ c).T


def random_phase_powers(
    responses: ArrayLike, num_draws: int = PHASE_DRAWS, seed: int = 0
) -> NDArray:
    """Coherent beam powers |sum_p e^{j phi_p} a_pk|^2 for random, independent path phases.

    Parameters
    ----------
    responses : array_like, shape (num_paths, num_beams), complex
        :func:`path_beam_responses`.
    num_draws : int
        Phase draws (rows of the result).
    seed : int
        Seed of the phase draws (the result is a pure function of the arguments).

    Returns
    -------
    ndarray, shape (num_draws, num_beams)
        Linear power, in the units of |a|^2. Their mean over many draws is the incoherent sum
        sum_p |a_pk|^2.

    Examples
    --------
    One path: every draw has its power.

    >>> a = np.array([[1.0, 2.0j]])
    >>> random_phase_powers(a, num_draws=3).round(12).tolist()
    [[1.0, 4.0], [1.0, 4.0], [1.0, 4.0]]
    """
    a = np.asarray(responses)
    if a.ndim != 2:
        raise ValueError(f"responses: expected shape (num_paths, num_beams), got {a.shape}")
    if int(num_draws) < 1:
        raise ValueError(f"num_draws: expected >= 1, got {num_draws!r}")
    rng = np.random.default_rng(seed)
    phases = np.exp(2j * np.pi * rng.random((int(num_draws), a.shape[0])))
    return np.abs(phases @ a) ** 2


def expected_dba_ranking(
    draw_powers: ArrayLike, max_k: int = DBA_MAX_K, delta: int = DBA_DELTA
) -> NDArray:
    """Beams ranked so that the first ``max_k`` maximise the expected DBA over the draws.

    The DBA of a list p_1, p_2, ... against the best beam b is the mean over K = 1..max_k of
    1 - min_{k <= K} min(|p_k - b| / delta, 1) (:func:`meshtwin.metrics.dba_score`). Greedily,
    p_j is the beam that most lowers the mean over the draws of min_{k <= j} min(|p_k - b| /
    delta, 1), given p_1..p_{j-1} (each p_j enters the terms K >= j alike, so this maximises the
    expected DBA one pick at a time); ties go to the beam of higher mean power. The remaining
    beams follow by mean power.

    Parameters
    ----------
    draw_powers : array_like, shape (num_draws, num_beams)
        Beam powers per draw (:func:`random_phase_powers`); the best beam of each draw is its
        argmax.
    max_k, delta : int
        The DBA's list length and distance normalisation [beams].

    Returns
    -------
    ndarray of int, shape (num_beams,)
        Beams, best first.

    Examples
    --------
    Beam 10 is the best in 60 % of the draws and beam 40 in the rest: the list covers both,
    where ranking by mean power would put 10's neighbours second and third.

    >>> p = np.zeros((10, 64))
    >>> p[:6, 10], p[:6, 9], p[:6, 11] = 3.0, 2.0, 2.2
    >>> p[6:, 40] = 2.5
    >>> expected_dba_ranking(p)[:3].tolist()
    [10, 40, 11]
    """
    p = np.asarray(draw_powers, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 1:
        raise ValueError(f"draw_powers: expected shape (num_draws, num_beams), got {p.shape}")
    num_beams = p.shape[1]
    best = p.argmax(axis=1)
    beams = np.arange(num_beams)
    dist = np.minimum(np.abs(beams[:, None] - best[None, :]) / float(delta), 1.0)  # (B, draws)
    mean = p.mean(axis=0)
    current = np.ones(p.shape[0])
    chosen: list[int] = []
    for _ in range(min(int(max_k), num_beams)):
        cost = np.minimum(current[None, :], dist).mean(axis=1)
        cost[chosen] = np.inf
        tied = np.flatnonzero(cost <= cost.min() + _TIE)
        pick = int(tied[np.argmax(mean[tied])])
        chosen.append(pick)
        current = np.minimum(current, dist[pick])
    taken = set(chosen)
    rest = [int(b) for b in np.argsort(-mean, kind="stable") if int(b) not in taken]
    return np.array(chosen + rest, dtype=int)


def best_probability_ranking(draw_powers: ArrayLike) -> NDArray:
    """Beams ranked by the share of draws in which each is the best, ties by mean power.

    Parameters
    ----------
    draw_powers : array_like, shape (num_draws, num_beams)

    Returns
    -------
    ndarray of int, shape (num_beams,)

    Examples
    --------
    >>> p = np.array([[1.0, 5.0, 0.0], [1.0, 5.0, 0.0], [3.0, 0.0, 0.0]])
    >>> best_probability_ranking(p).tolist()
    [1, 0, 2]
    """
    p = np.asarray(draw_powers, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] < 1:
        raise ValueError(f"draw_powers: expected shape (num_draws, num_beams), got {p.shape}")
    share = np.bincount(p.argmax(axis=1), minlength=p.shape[1]) / p.shape[0]
    return np.lexsort((-p.mean(axis=0), -share))
