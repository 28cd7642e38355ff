"""Beam-management tasks from angular power profiles (the paper's Section IV), via Eq. 2.

* **L1 prediction**: rank the 6 wide beams by Eq. 2 of the predicted profile; the truth is the
  L1 beam with the highest power computed (Eq. 2) from the measured profile (Eq. 1 of the
  measured L2 powers). Scored by top-1/top-2 accuracy.
* **L2 prediction**: rank the 64 narrow beams by Eq. 2 of the predicted profile; the truth is the
  measured argmax (NaN-aware); scored by top-1/2/3 accuracy and by the power lost against the best
  measured beam when the strongest of the top-k predictions is used.
* **DBA**: the top-3 of the L2 ranking, scored with :func:`meshtwin.metrics.dba_score`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.beams.profile import profile_to_beam_powers, reconstruct_profile
from meshtwin.constants import PROFILE_TOP_K
from meshtwin.metrics import (
    MISSING_BEAM,
    best_beam,
    dba_by_group,
    power_loss_table,
    rank_beams,
    top_k_accuracy,
)

__all__ = ["evaluate", "evaluate_rankings", "l1_truth", "measured_profiles", "rank_from_profiles"]


def measured_profiles(powers: ArrayLike, l2_patterns: ArrayLike, top_k: int = PROFILE_TOP_K):
    """Eq. 1 of measured L2 powers (num_samples, 64) -> profiles (num_samples, 180)."""
    return reconstruct_profile(powers, l2_patterns, top_k)


def rank_from_profiles(profiles: ArrayLike, patterns: ArrayLike) -> NDArray:
    """Beams ranked by Eq. 2 of each profile, best first: (num_samples, num_beams) int.

    Rows of NaN (no prediction) rank every beam as NaN (i.e. in index order); callers mask them.
    """
    return rank_beams(profile_to_beam_powers(profiles, patterns))


def l1_truth(measured_powers: ArrayLike, l1_patterns: ArrayLike, l2_patterns: ArrayLike) -> NDArray:
    """The L1 beam with the highest Eq. 2 power of the measured profile; -1 without a measurement.

    Returns
    -------
    ndarray of int, shape (num_samples,)
    """
    prof = measured_profiles(measured_powers, l2_patterns)
    y = profile_to_beam_powers(np.nan_to_num(prof, nan=0.0), l1_patterns)
    truth = np.argmax(y, axis=1)
    return np.where(np.all(np.isnan(prof), axis=1), MISSING_BEAM, truth)


def evaluate(
    predicted_profiles: ArrayLike,
    measured_powers: ArrayLike,
    l2_patterns: ArrayLike,
    l1_patterns: ArrayLike,
    groups: ArrayLike | None = None,
) -> dict:
    """Every task score of a set of predicted profiles.

    Parameters
    ----------
    predicted_profiles : array_like, shape (num_samples, 180)
        Any method's profiles (twin, adapted twin, end-to-end network, ...).
    measured_powers : array_like, shape (num_samples, 64)
        Measured linear L2 powers (NaN = missing).
    l2_patterns, l1_patterns : array_like, shape (64, 180), (6, 180)
    groups : array_like, shape (num_samples,), optional
        Scenario per sample, for per-group DBA.

    Returns
    -------
    dict
        ``l1_top1``, ``l1_top2``, ``l2_top1..3``, ``l2_power_loss_db`` ({"p50": [...], "p95":
        [...]}), ``dba`` (overall, and per group when given), ``n``.
    """
    pred = np.asarray(predicted_profiles, dtype=np.float64)
    powers = np.asarray(measured_powers, dtype=np.float64)
    if pred.shape[0] != powers.shape[0]:
        raise ValueError(
            f"predicted_profiles has {pred.shape[0]} samples, measured_powers {powers.shape[0]}"
        )
    if np.any(~np.isfinite(pred)):
        bad = int(np.sum(~np.all(np.isfinite(pred), axis=1)))
        raise ValueError(f"predicted_profiles: {bad} sample(s) are not finite")
    l2_rank = rank_from_profiles(pred, l2_patterns)
    l1_rank = rank_from_profiles(pred, l1_patterns)
    return evaluate_rankings(l2_rank, l1_rank, powers, l1_patterns, l2_patterns, groups)


def evaluate_rankings(
    l2_rank: ArrayLike,
    l1_rank: ArrayLike,
    measured_powers: ArrayLike,
    l1_patterns: ArrayLike,
    l2_patterns: ArrayLike,
    groups: ArrayLike | None = None,
) -> dict:
    """Every task score of beam rankings (for methods that rank beams without a profile, such
    as GPS-LoS, or from their own beam powers). Same output as :func:`evaluate`.

    Parameters
    ----------
    l2_rank : array_like of int, shape (num_samples, >= 3)
    l1_rank : array_like of int, shape (num_samples, >= 2)
    measured_powers : array_like, shape (num_samples, 64)
    l1_patterns, l2_patterns : array_like, shape (6, 180), (64, 180)
    groups : array_like, shape (num_samples,), optional
    """
    l2_rank = np.asarray(l2_rank)
    l1_rank = np.asarray(l1_rank)
    powers = np.asarray(measured_powers, dtype=np.float64)
    true_l2 = best_beam(powers)
    true_l1 = l1_truth(powers, l1_patterns, l2_patterns)
    measured = true_l2 >= 0
    out = {
        "n": int(measured.sum()),
        "l1_top1": top_k_accuracy(l1_rank, true_l1, 1),
        "l1_top2": top_k_accuracy(l1_rank, true_l1, 2),
        "l2_top1": top_k_accuracy(l2_rank, true_l2, 1),
        "l2_top2": top_k_accuracy(l2_rank, true_l2, 2),
        "l2_top3": top_k_accuracy(l2_rank, true_l2, 3),
        "l2_power_loss_db": power_loss_table(powers[measured], l2_rank[measured]),
    }
    g = np.full(l2_rank.shape[0], "all") if groups is None else np.asarray(groups).astype(str)
    dba = dba_by_group(l2_rank[:, :3], true_l2, g)
    out["dba"] = dba if groups is not None else {"overall": dba["overall"]}
    return out
