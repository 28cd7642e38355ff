"""Which dataset rows a site twin or a recall may use: the no-look-ahead rule.

Frames are ordered by the dataset's sample index (DeepSense numbers its samples in recording
order); a sample's twin may use only frames recorded before it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["pass_rows", "rows_before"]


def rows_before(
    index: NDArray, before: int | None = None, num_frames: int | None = None, latest: bool = False
) -> NDArray:
    """Rows of a dataset usable for a site twin: sample index below ``before``.

    Parameters
    ----------
    index : ndarray of int, shape (num_samples,)
        The dataset's sample indices (``Dataset.index``).
    before : int, optional
        Only rows whose sample index is strictly below this (the sample to predict); None: all.
    num_frames : int, optional
        At most this many rows (>= 1); None: all that qualify.
    latest : bool
        Take the ``num_frames`` most recent qualifying rows instead of the first ones.

    Returns
    -------
    ndarray of int, shape (n,)
        Rows (0-based positions into the dataset), in sample-index order.

    Raises
    ------
    ValueError
        ``num_frames`` < 1, or no row qualifies.

    Examples
    --------
    >>> rows_before(np.array([5, 6, 7, 8]), before=7).tolist()
    [0, 1]
    >>> rows_before(np.array([5, 6, 7, 8]), num_frames=2, latest=True).tolist()
    [2, 3]
    """
    idx = np.asarray(index, dtype=np.int64).reshape(-1)
    if num_frames is not None and int(num_frames) < 1:
        raise ValueError(f"the number of frames must be >= 1, got {num_frames}")
    order = np.argsort(idx, kind="stable")
    if before is not None:
        order = order[idx[order] < int(before)]
    if order.size == 0:
        where = f" with a sample index below {before}" if before is not None else ""
        raise ValueError(f"no frames{where} to build the site twin from")
    if num_frames is not None:
        order = order[-int(num_frames) :] if latest else order[: int(num_frames)]
    return order


def pass_rows(index: NDArray, seq_index: NDArray, row: int, num_rows: int) -> NDArray:
    """The latest rows of one row's pass up to and including it: the UE's recent GPS track.

    Parameters
    ----------
    index : ndarray of int, shape (num_samples,)
        The dataset's sample indices (``Dataset.index``).
    seq_index : ndarray of int, shape (num_samples,)
        Pass of each row (``Dataset.seq_index``; -1: not given, the row stands alone).
    row : int
        The row to predict (0-based position into the dataset).
    num_rows : int
        At most this many rows (>= 1), the row itself included.

    Returns
    -------
    ndarray of int, shape (n,)
        Rows of the same pass whose sample index is at most the row's, in sample-index order;
        the row itself is the last.

    Raises
    ------
    ValueError
        ``num_rows`` < 1, or ``row`` outside the dataset.

    Examples
    --------
    >>> pass_rows(np.arange(6), np.array([1, 1, 1, 2, 2, 2]), 4, 3).tolist()
    [3, 4]
    >>> pass_rows(np.arange(3), np.array([-1, -1, -1]), 2, 3).tolist()
    [2]
    """
    idx = np.asarray(index, dtype=np.int64).reshape(-1)
    seq = np.asarray(seq_index, dtype=np.int64).reshape(-1)
    if int(num_rows) < 1:
        raise ValueError(f"the number of track rows must be >= 1, got {num_rows}")
    if not 0 <= int(row) < idx.size:
        raise ValueError(f"row {row} is outside the dataset (0..{idx.size - 1})")
    row = int(row)
    if seq[row] < 0:
        return np.array([row])
    same = np.nonzero((seq == seq[row]) & (idx <= idx[row]))[0]
    same = same[np.argsort(idx[same], kind="stable")]
    same = same[same != row][-(int(num_rows) - 1) :] if num_rows > 1 else same[:0]
    return np.append(same, row)
