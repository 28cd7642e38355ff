"""Beam-prediction metrics: DBA score, top-k accuracy and power loss.

Missing measurements policy (NaN powers):

* :func:`best_beam` returns the argmax over the *finite* powers (``nanargmax``), never a NaN beam,
  and :data:`MISSING_BEAM` (-1) for a sample whose powers are all NaN.
* Label-based metrics (:func:`dba_score`, :func:`top_k_accuracy`) skip samples whose true beam is
  negative (i.e. :data:`MISSING_BEAM`), with either index base, and raise if none is left.
* :func:`power_loss_db` compares the best *finite* power with the best *finite* power among the
  predicted beams; a predicted beam whose power is NaN was not measured and cannot be credited.
  If none of the top-k predicted beams has a finite power (or the sample has none at all), the
  loss is NaN, and :func:`power_loss_percentiles` leaves such samples out and counts them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.constants import DBA_DELTA, DBA_MAX_K

__all__ = [
    "MISSING_BEAM",
    "best_beam",
    "dba_by_group",
    "dba_score",
    "power_loss_db",
    "power_loss_percentiles",
    "power_loss_table",
    "rank_beams",
    "top_k_accuracy",
]

#: Label of a sample without any finite measured power.
MISSING_BEAM = -1


def best_beam(powers: ArrayLike) -> NDArray:
    """Index of the strongest finite power per sample (0-based).

    Parameters
    ----------
    powers : array_like, shape (num_samples, num_beams)
        Linear powers; NaN marks a missing measurement.

    Returns
    -------
    ndarray of int, shape (num_samples,)
        ``nanargmax`` per row, :data:`MISSING_BEAM` where the whole row is NaN.

    Examples
    --------
    NaN powers are never the best beam; a row without any finite power gets -1:

    >>> import numpy as np
    >>> powers = np.array([[1.0, 4.0, 2.0], [np.nan, np.nan, np.nan], [3.0, np.nan, 1.0]])
    >>> best_beam(powers).tolist()
    [1, -1, 0]
    """
    p = np.asarray(powers, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"powers: expected shape (num_samples, num_beams), got {p.shape}")
    finite = np.isfinite(p)
    idx = np.argmax(np.where(finite, p, -np.inf), axis=1)
    return np.where(finite.any(axis=1), idx, MISSING_BEAM).astype(np.int64)


def rank_beams(scores: ArrayLike) -> NDArray:
    """Beam indices sorted by decreasing score (ties keep the lower index first; NaN last).

    Parameters
    ----------
    scores : array_like, shape (num_samples, num_beams)

    Returns
    -------
    ndarray of int, shape (num_samples, num_beams)

    Examples
    --------
    >>> rank_beams([[0.1, 0.7, 0.2], [0.5, 0.5, float("nan")]]).tolist()
    [[1, 2, 0], [0, 1, 2]]
    """
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim != 2:
        raise ValueError(f"scores: expected shape (num_samples, num_beams), got {s.shape}")
    return np.argsort(-np.where(np.isnan(s), -np.inf, s), axis=1, kind="stable")


def _labelled(ranked_pred: ArrayLike, true_beam: ArrayLike, k: int, name: str):
    pred = np.asarray(ranked_pred)
    true = np.asarray(true_beam)
    if pred.ndim != 2:
        raise ValueError(
            f"{name}: ranked_pred must have shape (num_samples, >= {k}), got {pred.shape}"
        )
    if pred.shape[1] < k:
        raise ValueError(
            f"{name}: ranked_pred has {pred.shape[1]} predictions per sample, needs >= {k}"
        )
    if true.shape != (pred.shape[0],):
        raise ValueError(
            f"{name}: true_beam must have shape ({pred.shape[0]},) to match ranked_pred, "
            f"got {true.shape}"
        )
    if not (np.issubdtype(pred.dtype, np.integer) and np.issubdtype(true.dtype, np.integer)):
        raise ValueError(f"{name}: ranked_pred and true_beam must hold integer beam indices")
    keep = true >= 0
    if not keep.any():
        raise ValueError(f"{name}: no sample has a valid true beam (all are missing)")
    return pred[keep, :k].astype(np.int64), true[keep].astype(np.int64)


def dba_score(
    ranked_pred: ArrayLike, true_beam: ArrayLike, max_k: int = DBA_MAX_K, delta: int = DBA_DELTA
) -> float:
    """Distance-based accuracy of the DeepSense 6G 2022 challenge.

    DBA = mean over K = 1..max_k of Y_K, with
    Y_K = 1 - mean_n min_{k <= K} min(|pred_{n,k} - true_n| / delta, 1): a plain (non-circular)
    index distance, saturating at ``delta`` beams.

    Parameters
    ----------
    ranked_pred : array_like of int, shape (num_samples, >= max_k)
        Predicted beams, best first.
    true_beam : array_like of int, shape (num_samples,)
        True best beam, in the same index base as ``ranked_pred``; negative values mark samples
        without a measurement, which are skipped.
    max_k : int
        Number of ranked predictions considered (3 in the challenge).
    delta : int
        Normalising distance Delta [beams] (5 in the challenge).

    Returns
    -------
    float in [0, 1]

    Examples
    --------
    A perfect ranking scores 1; predictions ``delta`` beams or more away from the truth score 0:

    >>> import numpy as np
    >>> true = np.array([10, 20, 30])
    >>> ranked = np.stack([true, true + 1, true - 1], axis=1)
    >>> dba_score(ranked, true)
    1.0
    >>> dba_score(ranked + 6, true)
    0.0

    Each Y_K credits the closest of the first K predictions: 2, 1 and 0 beams off give
    Y_1 = 0.6, Y_2 = 0.8, Y_3 = 1:

    >>> round(dba_score([[12, 11, 10]], [10]), 3)
    0.8

    A sample without a true beam (-1) is skipped:

    >>> dba_score([[10, 11, 9], [3, 4, 5]], [10, -1])
    1.0
    """
    if int(max_k) < 1 or not float(delta) > 0:
        raise ValueError(f"dba_score: need max_k >= 1 and delta > 0, got {max_k}, {delta}")
    pred, true = _labelled(ranked_pred, true_beam, int(max_k), "dba_score")
    dist = np.minimum(np.abs(pred - true[:, None]) / float(delta), 1.0)  # (n, max_k)
    best_up_to_k = np.minimum.accumulate(dist, axis=1)
    y_k = 1.0 - best_up_to_k.mean(axis=0)
    return float(y_k.mean())


def dba_by_group(
    ranked_pred: ArrayLike,
    true_beam: ArrayLike,
    groups: ArrayLike,
    max_k: int = DBA_MAX_K,
    delta: int = DBA_DELTA,
) -> dict[str, float]:
    """DBA per group (e.g. scenario) and pooled over all samples (``"overall"``).

    The overall score is the DBA of all samples pooled, which equals the per-group scores weighted
    by their sample counts (how the challenge weighs its scenarios).

    Parameters
    ----------
    ranked_pred, true_beam : see :func:`dba_score`
    groups : array_like, shape (num_samples,)
        Group label per sample (converted to ``str`` for the keys).

    Examples
    --------
    The pooled score weighs the groups by their sample counts (here one sample each):

    >>> scores = dba_by_group([[10, 11, 9], [20, 21, 22]], [10, 25], ["a", "b"])
    >>> {str(name): round(value, 3) for name, value in scores.items()}
    {'a': 1.0, 'b': 0.2, 'overall': 0.6}
    """
    g = np.asarray(groups).astype(str)
    pred = np.asarray(ranked_pred)
    if g.shape != (pred.shape[0],):
        raise ValueError(f"groups: expected shape ({pred.shape[0]},), got {g.shape}")
    if "overall" in set(g):
        raise ValueError("groups: 'overall' is reserved for the pooled score")
    true = np.asarray(true_beam)
    out = {
        name: dba_score(pred[g == name], true[g == name], max_k, delta) for name in sorted(set(g))
    }
    out["overall"] = dba_score(pred, true, max_k, delta)
    return out


def top_k_accuracy(ranked_pred: ArrayLike, true_beam: ArrayLike, k: int = 1) -> float:
    """Share of samples whose true beam is among the first ``k`` predictions.

    Samples with a negative (missing) true beam are skipped.

    Examples
    --------
    >>> ranked = [[2, 0, 1], [1, 2, 0]]
    >>> [top_k_accuracy(ranked, [0, 0], k) for k in (1, 2, 3)]
    [0.0, 0.5, 1.0]
    """
    if int(k) < 1:
        raise ValueError(f"top_k_accuracy: k must be >= 1, got {k}")
    pred, true = _labelled(ranked_pred, true_beam, int(k), "top_k_accuracy")
    return float(np.mean(np.any(pred == true[:, None], axis=1)))


def power_loss_db(powers: ArrayLike, ranked_pred: ArrayLike, k: int = 1) -> NDArray:
    """Per-sample power loss 10 log10(P_best / P_chosen) [dB] of the best of the top-k beams.

    Parameters
    ----------
    powers : array_like, shape (num_samples, num_beams)
        Measured linear powers (0-based beam indices); NaN marks a missing measurement.
    ranked_pred : array_like of int, shape (num_samples, >= k)
        Predicted beams, best first, 0-based.
    k : int
        Number of predicted beams that would be measured; the strongest of them is chosen.

    Returns
    -------
    ndarray, shape (num_samples,)
        Loss >= 0 [dB]; ``inf`` when every chosen beam measured exactly 0; NaN when the loss is
        undefined (no finite power among the top-k, or none at all).

    Examples
    --------
    Picking the best beam loses 0 dB; picking a beam with half the best power loses 3 dB, unless
    the best beam is among the top-k that are measured:

    >>> import numpy as np
    >>> powers = np.array([[1.0, 10.0, 5.0], [2.0, 1.0, 0.2]])
    >>> power_loss_db(powers, rank_beams(powers)).tolist()
    [0.0, 0.0]
    >>> np.round(power_loss_db(powers, [[2, 1], [1, 0]]), 3).tolist()
    [3.01, 3.01]
    >>> power_loss_db(powers, [[2, 1], [1, 0]], k=2).tolist()
    [0.0, 0.0]

    A predicted beam that was not measured (NaN) cannot be credited:

    >>> power_loss_db([[np.nan, 1.0, 2.0]], [[0]]).tolist()
    [nan]
    """
    p = np.asarray(powers, dtype=np.float64)
    pred = np.asarray(ranked_pred)
    if p.ndim != 2:
        raise ValueError(f"powers: expected shape (num_samples, num_beams), got {p.shape}")
    if pred.ndim != 2 or pred.shape[0] != p.shape[0] or pred.shape[1] < int(k) or int(k) < 1:
        raise ValueError(
            f"ranked_pred: expected shape ({p.shape[0]}, >= k={k}) with k >= 1, got {pred.shape}"
        )
    if not np.issubdtype(pred.dtype, np.integer):
        raise ValueError("ranked_pred must hold integer beam indices")
    if pred.size and (pred.min() < 0 or pred.max() >= p.shape[1]):
        raise ValueError(f"ranked_pred: beam indices must lie in [0, {p.shape[1] - 1}] (0-based)")
    if np.any(p < 0):
        raise ValueError("powers must be linear powers >= 0")
    masked = np.where(np.isfinite(p), p, -np.inf)
    best = masked.max(axis=1)
    chosen = np.take_along_axis(masked, pred[:, : int(k)].astype(np.int64), axis=1).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        loss = 10.0 * np.log10(best / chosen)
    undefined = ~np.isfinite(chosen) | ~np.isfinite(best) | (best <= 0)
    loss[undefined] = np.nan
    loss[~undefined & (chosen == 0)] = np.inf
    return loss


def _percentile(values: NDArray, q: float) -> float:
    """numpy's default (linear) percentile, but exact when some values are +inf.

    Interpolating towards an infinite loss gives an infinite loss (numpy would give NaN and warn).
    """
    if not 0.0 <= float(q) <= 100.0:
        raise ValueError(f"percentile must lie in [0, 100], got {q}")
    v = np.sort(values)
    pos = float(q) / 100.0 * (v.size - 1)
    lo, hi = int(np.floor(pos)), int(np.ceil(pos))
    if np.isinf(v[hi]):
        return float(v[lo]) if pos == lo else float("inf")
    return float(v[lo] + (v[hi] - v[lo]) * (pos - lo))


def power_loss_percentiles(
    loss_db: ArrayLike, percentiles: Sequence[float] = (50.0, 95.0)
) -> dict[str, float]:
    """Percentiles of per-sample power losses, skipping undefined (NaN) samples.

    Returns
    -------
    dict
        ``{"p50": x, "p95": y, ..., "n": count used, "n_undefined": count skipped}``.

    Examples
    --------
    >>> power_loss_percentiles([0.0, 1.0, 2.0, 3.0, float("nan")], percentiles=(50.0,))
    {'p50': 1.5, 'n': 4, 'n_undefined': 1}
    """
    loss = np.asarray(loss_db, dtype=np.float64).ravel()
    ok = ~np.isnan(loss)
    if not ok.any():
        raise ValueError("power_loss_percentiles: no sample has a defined power loss")
    out = {f"p{q:g}": _percentile(loss[ok], q) for q in percentiles}
    out["n"] = int(ok.sum())
    out["n_undefined"] = int((~ok).sum())
    return out


def power_loss_table(
    powers: ArrayLike,
    ranked_pred: ArrayLike,
    ks: Sequence[int] = (1, 2, 3),
    percentiles: Sequence[float] = (50.0, 95.0),
) -> dict[str, list[float]]:
    """The paper's Table III cell: loss percentiles [dB] for top-1, top-2, top-3 predictions.

    Returns
    -------
    dict
        ``{"p50": [t1, t2, t3], "p95": [t1, t2, t3]}`` (one key per percentile).

    Examples
    --------
    Both samples rank a beam with half the best power first and the best beam second:

    >>> powers = [[1.0, 10.0, 5.0], [2.0, 1.0, 0.2]]
    >>> table = power_loss_table(powers, [[2, 1, 0], [1, 0, 2]])
    >>> {key: [round(x, 3) for x in row] for key, row in table.items()}
    {'p50': [3.01, 0.0, 0.0], 'p95': [3.01, 0.0, 0.0]}
    """
    cols = [power_loss_percentiles(power_loss_db(powers, ranked_pred, k), percentiles) for k in ks]
    return {f"p{q:g}": [c[f"p{q:g}"] for c in cols] for q in percentiles}
