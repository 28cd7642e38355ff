"""Association of the instances of many frames of one fixed camera into objects ("tracks").

A segmenter numbers the instances of every image anew (the ``noisy`` backend does too, and the
``onnx`` one): instance 3 of one frame and instance 3 of the next are unrelated. The site twin's
fusion (:mod:`meshtwin.sitetwin.fusion`) needs one id per object over all frames, so
:func:`associate_frames` pairs each frame's instances with the tracks of the earlier frames from
what perception gives: masks and range. The camera at the BS is fixed, so a static object covers
the same pixels in every frame, at the same range.

Each track remembers its mask (the pixels of its latest instance, plus those of its earlier
mask that the latest frame showed hidden behind something nearer) and its range on each of those
pixels. Frames are taken in their order; for each frame:

1. each instance D of the frame and each track T overlap by their **occlusion-aware IoU**
   ``|D & T| / (|D | T| - hidden - revealed)``: ``hidden`` are T's pixels outside D where the
   frame's range is nearer than T's by more than the factor
   :data:`~meshtwin.constants.ASSOCIATION_MAX_RANGE_RATIO` (something passes in front of T),
   ``revealed`` are D's pixels outside T where the frame's range is that much farther than the
   nearest track remembered there (an occluder has left: whether T covered them was never seen);
2. a pair is a candidate when that IoU is at least
   :data:`~meshtwin.constants.ASSOCIATION_MIN_IOU` and the median ratio of the frame's range to
   T's over their shared pixels lies within the same factor (a car in front of a facade shares
   some of its pixels, nearer);
3. the candidates are matched one to one for the largest total IoU (Hungarian,
   :func:`scipy.optimize.linear_sum_assignment`); an instance left unmatched opens a new track;
4. every matched track takes its instance's mask and range, keeping the pixels of its old mask
   that the frame hides; a track without an instance in the frame keeps its mask (a missed
   detection, or a vehicle that has left).

Tracks never end (a static object missed in some frames is found again by its pixels). Nothing
depends on the frames' id values: a frame's instances are taken in the order of their first pixel
(row-major), and new tracks are numbered in that order, so permuting a frame's ids changes
nothing in the output.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from meshtwin.constants import ASSOCIATION_MAX_RANGE_RATIO, ASSOCIATION_MIN_IOU

__all__ = ["AssociationError", "associate_frames"]


class AssociationError(ValueError):
    """The frames cannot be associated (bad shapes or ids)."""


def _as_range(range_m: NDArray) -> NDArray:
    """Range [m] as float64 with NaN where unknown (NaN, inf or <= 0: sky)."""
    r = np.asarray(range_m, dtype=np.float64)
    return np.where(np.isfinite(r) & (r > 0), r, np.nan)


def _canonical_ids(inst: NDArray) -> NDArray:
    """The nonzero ids of an id image, shape (n,), in the order of their first pixel (row-major)."""
    ids, first = np.unique(inst.ravel(), return_index=True)
    keep = ids > 0
    return ids[keep][np.argsort(first[keep], kind="stable")]


@dataclasses.dataclass(frozen=True)
class _Tracks:
    """The tracks' masks: one entry per (track, pixel), a pixel may hold several tracks.

    Attributes
    ----------
    pixel : ndarray of int, shape (m,)
        Flat (row-major) pixel index of each entry.
    track : ndarray of int, shape (m,)
        Track ``1..count`` of each entry.
    range_m : ndarray of float, shape (m,)
        The track's range [m] at the pixel when last seen there; NaN where unknown.
    count : int
        Number of tracks opened.
    """

    pixel: NDArray
    track: NDArray
    range_m: NDArray
    count: int


_NO_TRACKS = _Tracks(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.float64), 0)


def _overlap_iou(
    det: NDArray,
    num_det: int,
    rng: NDArray,
    tracks: _Tracks,
    ratio: float = ASSOCIATION_MAX_RANGE_RATIO,
) -> tuple[NDArray, NDArray]:
    """Occlusion-aware IoU and range agreement of a frame's instances with the tracks.

    Parameters
    ----------
    det : ndarray of int, shape (H, W)
        Index ``0..num_det-1`` of the frame's instance at each pixel; -1 where none.
    num_det : int
        Number of the frame's instances (n).
    rng : ndarray of float, shape (H, W)
        The frame's range [m]; NaN where unknown (sky).
    tracks : _Tracks
        The tracks' masks and ranges (T = ``tracks.count`` tracks).
    ratio : float
        The range-ratio gate (> 1, see :data:`~meshtwin.constants.ASSOCIATION_MAX_RANGE_RATIO`).

    Returns
    -------
    iou : ndarray, shape (n, T + 1), float64
        Occlusion-aware IoU (see the module docstring) of instance i and track t in column t
        (column 0, no track, is 0).
    range_ok : ndarray of bool, shape (n, T + 1)
        Whether the median of ``log(frame range / track range)`` over their shared pixels with
        both ranges known lies within ``log(ratio)`` (True where no shared pixel has both).
    """
    cols = tracks.count + 1
    det_f, rng_f = det.ravel(), rng.ravel()
    d = det_f[tracks.pixel]  # the frame's instance on each track pixel
    r = rng_f[tracks.pixel]
    shared = d >= 0
    key = d * cols + tracks.track
    with np.errstate(invalid="ignore"):
        hidden = r * ratio < tracks.range_m  # the frame is nearer: something passes in front
        nearest = np.full(rng_f.shape, np.inf)
        np.minimum.at(
            nearest, tracks.pixel, np.where(np.isnan(tracks.range_m), np.inf, tracks.range_m)
        )
        revealed_px = (det_f >= 0) & (rng_f > nearest * ratio)  # a remembered occluder has left
    revealed = revealed_px[tracks.pixel]

    def pairs(mask: NDArray) -> NDArray:
        return np.bincount(key[mask], minlength=num_det * cols).reshape(num_det, cols)

    inter = pairs(shared)
    size_d = np.bincount(det_f[det_f >= 0], minlength=num_det)[:, None]
    size_t = np.bincount(tracks.track, minlength=cols)[None, :]
    hidden_t = np.bincount(tracks.track[hidden], minlength=cols)[None, :] - pairs(shared & hidden)
    revealed_d = np.bincount(det_f[revealed_px], minlength=num_det)[:, None]
    revealed_d = revealed_d - pairs(shared & revealed)
    union = size_d + size_t - inter - hidden_t - revealed_d
    iou = np.where(union > 0, inter / np.maximum(union, 1), 0.0)
    iou[:, 0] = 0.0
    range_ok = np.ones((num_det, cols), dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        log_ratio = np.log(r / tracks.range_m)
    known = shared & np.isfinite(log_ratio)
    keys, med = _grouped_median(key[known], log_ratio[known])
    range_ok.ravel()[keys] = np.abs(med) <= math.log(ratio)
    return iou, range_ok


def _grouped_median(keys: NDArray, values: NDArray) -> tuple[NDArray, NDArray]:
    """Median of finite ``values`` (m,) per distinct value of the integer ``keys`` (m,):
    (distinct keys (g,), medians (g,)), the mean of the two middle values for an even count."""
    # one sort: the key plus the value squashed monotonically into [0.25, 0.75] (keys are
    # integers below 2**40, so float64 keeps the values' order within a key)
    order = np.argsort(keys + 0.5 + np.arctan(values) / (2.0 * np.pi), kind="stable")
    k, v = keys[order], values[order]
    uniq, start, count = np.unique(k, return_index=True, return_counts=True)
    lo, hi = start + (count - 1) // 2, start + count // 2
    return uniq, 0.5 * (v[lo] + v[hi])


def _match(iou: NDArray, range_ok: NDArray, min_iou: float) -> dict[int, int]:
    """Instance index -> track: the one-to-one matching of largest total IoU among the pairs
    with ``iou >= min_iou`` and ``range_ok`` (``iou`` and ``range_ok`` shape (n, T + 1))."""
    good = range_ok & (iou >= min_iou)
    good[:, 0] = False
    rows = np.flatnonzero(good.any(axis=1))
    cols = np.flatnonzero(good.any(axis=0))
    if rows.size == 0:
        return {}
    gain = np.where(good[np.ix_(rows, cols)], iou[np.ix_(rows, cols)], 0.0)
    r, c = linear_sum_assignment(gain, maximize=True)
    return {int(rows[i]): int(cols[j]) for i, j in zip(r, c, strict=True) if gain[i, j] > 0}


def _update(
    tracks: _Tracks, det: NDArray, track_of: NDArray, rng: NDArray, ratio: float
) -> _Tracks:
    """The tracks after a frame (rule 4 of the module docstring).

    ``det`` (H, W) is the frame's instance index (-1: none), ``track_of`` (n,) the track of each
    instance, ``rng`` (H, W) the frame's range [m] (NaN: sky).
    """
    det_f, rng_f = det.ravel(), rng.ravel()
    seen = np.zeros(max(tracks.count, int(track_of.max(initial=0))) + 1, dtype=bool)
    seen[track_of] = True
    d = det_f[tracks.pixel]
    with np.errstate(invalid="ignore"):
        hidden = rng_f[tracks.pixel] * ratio < tracks.range_m
    matched = seen[tracks.track]
    own = np.zeros(d.shape, dtype=bool)
    on = d >= 0
    own[on] = track_of[d[on]] == tracks.track[on]
    keep = ~matched | (hidden & ~own)
    new_px = np.flatnonzero(det_f >= 0)
    return _Tracks(
        np.concatenate([tracks.pixel[keep], new_px]),
        np.concatenate([tracks.track[keep], track_of[det_f[new_px]]]),
        np.concatenate([tracks.range_m[keep], rng_f[new_px]]),
        max(tracks.count, int(track_of.max(initial=0))),
    )


def associate_frames(
    range_m: NDArray,
    instance_id: NDArray,
    *,
    min_iou: float = ASSOCIATION_MIN_IOU,
    max_range_ratio: float = ASSOCIATION_MAX_RANGE_RATIO,
) -> NDArray:
    """One id per object over the frames of a fixed camera, from masks and range only.

    Parameters
    ----------
    range_m : ndarray, shape (k, H, W)
        Range [m] of each frame's pixels; NaN, inf or <= 0 where unknown (sky).
    instance_id : ndarray of int, shape (k, H, W)
        Each frame's own instance ids (0: no instance); their values are arbitrary and unrelated
        between frames.
    min_iou : float
        Least occlusion-aware IoU in (0, 1] of an instance and a track to match.
    max_range_ratio : float
        The range-ratio gate (> 1).

    Returns
    -------
    ndarray, shape (k, H, W), int32
        The track of each pixel's instance, ``1..n`` in the order the tracks were opened; 0 where
        the frame has no instance.

    Raises
    ------
    AssociationError
        Stacks of different shapes, negative ids, or a bad threshold.
    """
    rng_all = np.asarray(range_m)
    inst_all = np.asarray(instance_id)
    if rng_all.ndim != 3 or inst_all.shape != rng_all.shape:
        raise AssociationError(
            f"associate_frames: expected range_m and instance_id of one shape (k, H, W), got "
            f"{rng_all.shape} and {inst_all.shape}"
        )
    if not np.issubdtype(inst_all.dtype, np.integer) or (inst_all < 0).any():
        raise AssociationError(
            "associate_frames: instance_id must hold integer ids >= 0 (0: no instance), got "
            f"dtype {inst_all.dtype}, least value {inst_all.min(initial=0)}"
        )
    if not 0.0 < float(min_iou) <= 1.0:
        raise AssociationError(f"associate_frames: min_iou must lie in (0, 1], got {min_iou!r}")
    if not float(max_range_ratio) > 1.0:
        raise AssociationError(
            f"associate_frames: max_range_ratio must be > 1, got {max_range_ratio!r}"
        )
    ratio = float(max_range_ratio)
    tracks = _NO_TRACKS
    out = np.zeros(rng_all.shape, dtype=np.int32)
    for f in range(rng_all.shape[0]):
        inst = inst_all[f].astype(np.int64)
        ids = _canonical_ids(inst)
        if ids.size == 0:
            continue
        rng = _as_range(rng_all[f])
        index = np.full(int(ids.max()) + 1, -1, dtype=np.int64)
        index[ids] = np.arange(ids.size)
        det = index[inst]
        iou, range_ok = _overlap_iou(det, ids.size, rng, tracks, ratio)
        matched = _match(iou, range_ok, float(min_iou))
        track_of = np.zeros(ids.size, dtype=np.int64)
        count = tracks.count
        for i in range(ids.size):
            if i in matched:
                track_of[i] = matched[i]
            else:
                count += 1
                track_of[i] = count
        out[f] = np.where(det >= 0, track_of[np.maximum(det, 0)], 0)
        tracks = _update(tracks, det, track_of, rng, ratio)
    return out
