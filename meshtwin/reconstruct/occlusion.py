"""Whether an object's mask is cut: by the image border, or by a nearer object in front of it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["NEARER_REL", "OCCLUDED_ROW_SHARE", "occluded_sides", "top_occluded"]

#: An image side of a vehicle's mask counts as occluded (the hidden length is added there) when
#: at least this share of its rows ends at the image border or next to a nearer object.
OCCLUDED_ROW_SHARE = 0.25

#: A neighbour pixel is nearer when its range is below the mask pixel's by this fraction.
NEARER_REL = 0.05


def occluded_sides(
    mask: NDArray, instance_id: NDArray, range_m: NDArray, own_id: int
) -> tuple[bool, bool]:
    """Whether the left and right image sides of a mask are occluded or cut by the image border.

    A row's leftmost (rightmost) mask pixel is occluded when it is in the first (last) column, or
    its left (right) neighbour belongs to another instance and is nearer (range lower by
    :data:`NEARER_REL`). A side is occluded when :data:`OCCLUDED_ROW_SHARE` of the rows are.

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)
    instance_id : ndarray of int, shape (H, W)
        Instance image of the perception (0: none).
    range_m : ndarray, shape (H, W)
        Range depth [m].
    own_id : int
        The mask's instance id.

    Returns
    -------
    (bool, bool)
        Left occluded, right occluded.
    """
    rows = np.nonzero(mask.any(axis=1))[0]
    if rows.size == 0:
        return False, False
    m = mask[rows]
    w = mask.shape[1]
    j0 = np.argmax(m, axis=1)
    j1 = w - 1 - np.argmax(m[:, ::-1], axis=1)

    def rng(r, c):  # range at the pixels (r, c); unknown counts as infinitely far
        x = range_m[r, c]
        return np.where(np.isfinite(x) & (x > 0), x, np.inf)

    def side(j, nb):
        at_border = (nb < 0) | (nb >= w)
        nbc = np.clip(nb, 0, w - 1)
        other = instance_id[rows, nbc] != own_id
        nearer = rng(rows, nbc) < rng(rows, j) * (1.0 - NEARER_REL)
        return float(np.mean(at_border | (other & nearer))) >= OCCLUDED_ROW_SHARE

    return side(j0, j0 - 1), side(j1, j1 + 1)


def top_occluded(mask: NDArray, instance_id: NDArray, range_m: NDArray, own_id: int) -> bool:
    """Whether the top edge of a mask is occluded or cut by the image border: a column's topmost
    mask pixel is in the first row or below a nearer pixel of another instance, in
    :data:`OCCLUDED_ROW_SHARE` of the columns (:func:`occluded_sides` of the transposed images,
    whose left side is the top). Arguments as :func:`occluded_sides`'s.

    >>> mask = np.zeros((4, 3), bool); mask[1:, :] = True
    >>> inst, rng = mask.astype(int), np.full((4, 3), 10.0)
    >>> top_occluded(mask, inst, rng, 1)
    False
    >>> inst[0, :], rng[0, :] = 2, 5.0  # a nearer object above
    >>> top_occluded(mask, inst, rng, 1)
    True
    """
    return occluded_sides(mask.T, instance_id.T, range_m.T, own_id)[0]
