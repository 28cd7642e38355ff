"""Recall of static objects that a frame's perception missed, from earlier frames.

The camera is fixed at the BS, so a building, pole, tree or sign covers the same pixels in every
frame. A detector that misses an object now and then (the ``noisy`` backend drops each instance
with a probability of 5 % at ``mild``; a real one misses too) leaves a hole in a per-frame twin
exactly where the strongest reflection may lie: a missed facade, a missed pole. An earlier frame
that did see the object knows its pixels. :func:`recall_static` gives the frame those pixels
back, under the earlier frame's class, where

* the frame leaves them unlabelled (instance 0): the frame's own instances always win, and an
  object of the same class already seen there is not recalled twice;
* the frame's depth there agrees with the earlier frame's within :data:`RECALL_RANGE_TOL`: the
  same surface is still in view (a bus now standing in front of a facade keeps its pixels, and
  a parked car that has left is not recalled, since vehicles and persons are never recalled);
* enough of the object is left to mesh (:data:`RECALL_MIN_SHARE` of its earlier pixels, at least
  :data:`RECALL_MIN_PIXELS`).

A detector also confuses classes now and then (the ``noisy`` backend relabels a building a tree
with a probability of 0.6 % per frame at ``mild``): a glass facade meshed as a tree has no
reflection. Where every one of at least :data:`VOTE_MIN_FRAMES` earlier frames labels a static
instance's pixels (depth consistent, :data:`RECALL_MIN_SHARE` of them at least) with one other
static class, the instance takes that class (:func:`vote_static_classes`): the frame is
outvoted.

The recalled object's geometry is the frame's own depth on those pixels, so the twin is still
built from the frame's depth; only the masks and classes come from the past. Earlier frames meet
the frame by their pixels only: each frame's instance ids are its own (a segmenter, and the
``noisy`` backend, number every image anew) and are never compared across frames. Only earlier
frames are used (no look-ahead); with none, the frame is returned unchanged (cold start).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult, boxes_from_masks
from meshtwin.sitetwin.fusion import DYNAMIC_CLASSES
from meshtwin.sitetwin.rows import rows_before

__all__ = [
    "RECALL_MIN_PIXELS",
    "RECALL_MIN_SHARE",
    "RECALL_RANGE_TOL",
    "VOTE_MIN_FRAMES",
    "recall_for_row",
    "recall_static",
    "vote_static_classes",
]

#: Relative depth difference within which the frame sees the earlier frame's surface.
RECALL_RANGE_TOL = 0.1

#: Least share of an earlier object's pixels, free and depth-consistent in the frame, to recall.
RECALL_MIN_SHARE = 0.3

#: Least number of such pixels to recall an object.
RECALL_MIN_PIXELS = 20

#: Earlier frames that must all give a static instance one other static class to relabel it
#: (with the frame's own vote, a majority of at least 2 to 1).
VOTE_MIN_FRAMES = 2


def _check_frames(frame: PerceptionResult, earlier: Sequence[PerceptionResult]) -> None:
    for k, e in enumerate(earlier):
        if e.depth_m.shape != frame.depth_m.shape:
            raise PerceptionError(
                f"recall_static: earlier frame {k} is {e.depth_m.shape[1]}x{e.depth_m.shape[0]} "
                f"px, the frame {frame.depth_m.shape[1]}x{frame.depth_m.shape[0]} px: frames of "
                "one camera must have the same size"
            )
        if e.depth_kind != frame.depth_kind:
            raise PerceptionError(
                f"recall_static: earlier frame {k} has {e.depth_kind!r} depth, the frame "
                f"{frame.depth_kind!r}: expected the same depth kind"
            )


def _agreement(frame: PerceptionResult, e: PerceptionResult) -> np.ndarray:
    """(H, W) bool: where the frame's depth agrees with an earlier frame's within
    :data:`RECALL_RANGE_TOL` (the same surface still in view)."""
    depth = np.asarray(frame.depth_m, dtype=np.float64)
    e_depth = np.asarray(e.depth_m, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return np.abs(depth - e_depth) <= RECALL_RANGE_TOL * e_depth


def _earlier_class(frame_region, agree, e: PerceptionResult) -> str | None:
    """The static class that an earlier frame gives most of a region's depth-consistent pixels
    (``agree``: :func:`_agreement`; None below :data:`RECALL_MIN_SHARE` of the region)."""
    agree = agree[frame_region]
    e_cls = {i.instance_id: i.class_name for i in e.instances}
    ids, counts = np.unique(e.instance_id[frame_region][agree], return_counts=True)
    votes: dict[str, int] = {}
    for i, n in zip(ids.tolist(), counts.tolist(), strict=True):
        c = e_cls.get(int(i))
        if c is not None and c not in DYNAMIC_CLASSES:
            votes[c] = votes.get(c, 0) + n
    if not votes:
        return None
    c, n = max(votes.items(), key=lambda kv: kv[1])
    return c if n >= RECALL_MIN_SHARE * int(frame_region.sum()) else None


def vote_static_classes(
    frame: PerceptionResult, earlier: Sequence[PerceptionResult]
) -> tuple[PerceptionResult, list[str]]:
    """The frame's static instances relabelled where the earlier frames outvote their class.

    Parameters
    ----------
    frame : PerceptionResult
    earlier : sequence of PerceptionResult
        Earlier frames of the same camera (see :func:`recall_static`); with fewer than
        :data:`VOTE_MIN_FRAMES`, nothing is relabelled.

    Returns
    -------
    perception : PerceptionResult
        ``frame`` with the outvoted instances' classes replaced (masks, depth, ids and scores
        kept); ``frame`` itself when none was.
    notes : list of str
        One line per relabelled instance.

    Raises
    ------
    PerceptionError
        An earlier frame of another size or depth kind.
    """
    _check_frames(frame, earlier)
    return _vote(frame, earlier, [_agreement(frame, e) for e in earlier])


def _vote(frame, earlier, agreements) -> tuple[PerceptionResult, list[str]]:
    """:func:`vote_static_classes` with the depth agreement of each earlier frame given."""
    if len(earlier) < VOTE_MIN_FRAMES:
        return frame, []
    out, notes = [], []
    for obj in frame.instances:
        region = frame.instance_id == obj.instance_id
        if obj.class_name in DYNAMIC_CLASSES or int(region.sum()) < RECALL_MIN_PIXELS:
            out.append(obj)
            continue
        votes = {_earlier_class(region, a, e) for e, a in zip(earlier, agreements, strict=True)}
        other = votes.pop() if len(votes) == 1 else None  # every earlier frame agrees
        if other is None or other == obj.class_name:
            out.append(obj)
            continue
        out.append(Instance(obj.instance_id, other, obj.score, obj.box_xyxy_px))
        notes.append(
            f"relabelled instance {obj.instance_id} {obj.class_name} -> {other} "
            f"(all {len(earlier)} earlier frames)"
        )
    if not notes:
        return frame, notes
    return PerceptionResult(
        frame.depth_m, frame.instance_id, tuple(out), frame.depth_kind, frame.backend
    ), notes


def recall_static(
    frame: PerceptionResult, earlier: Sequence[PerceptionResult]
) -> tuple[PerceptionResult, list[str]]:
    """The frame's perception with the static objects it missed recalled from earlier frames.

    Parameters
    ----------
    frame : PerceptionResult
        The perception of the frame to build the twin of.
    earlier : sequence of PerceptionResult
        Perceptions of earlier frames of the same camera, the most recent first (only frames
        recorded before ``frame``: the caller's rule, see
        :func:`meshtwin.sitetwin.rows.rows_before`).

    Returns
    -------
    perception : PerceptionResult
        ``frame`` with its outvoted static classes replaced (:func:`vote_static_classes`) and
        each recalled object as a new instance (ids above every id of ``frame``,
        the earlier frame's class and score); ``frame`` itself when nothing was recalled.
    notes : list of str
        One line per relabelled instance, then per recalled object (its class, pixels and the
        earlier frame it came from).

    Raises
    ------
    PerceptionError
        An earlier frame of another size or depth kind.
    """
    _check_frames(frame, earlier)
    agreements = [_agreement(frame, e) for e in earlier]  # the depth is the same after the vote
    frame, notes = _vote(frame, earlier, agreements)
    inst = frame.instance_id.copy()
    cls = {i.instance_id: i.class_name for i in frame.instances}
    added: list[Instance] = []
    next_id = max([0, *cls, int(inst.max(initial=0))]) + 1
    for k, (e, agree) in enumerate(zip(earlier, agreements, strict=True)):
        for obj in e.instances:
            if obj.class_name in DYNAMIC_CLASSES:
                continue
            region = e.instance_id == obj.instance_id
            n = int(region.sum())
            if n < RECALL_MIN_PIXELS:
                continue
            same = [i for i, c in cls.items() if c == obj.class_name]
            if np.isin(inst[region], same).mean() >= RECALL_MIN_SHARE:
                continue  # the frame sees it (or an object of its class there) itself
            take = region & (inst == 0) & agree
            m = int(take.sum())
            if m < max(RECALL_MIN_PIXELS, RECALL_MIN_SHARE * n):
                continue
            inst[take] = next_id
            cls[next_id] = obj.class_name
            added.append(Instance(next_id, obj.class_name, obj.score, (0.0, 0.0, 1.0, 1.0)))
            notes.append(
                f"recalled {obj.class_name} ({m} of its {n} px) from earlier frame {k} "
                f"as instance {next_id}"
            )
            next_id += 1
    if not added:
        return frame, notes
    boxes = boxes_from_masks(inst)
    added = [Instance(i.instance_id, i.class_name, i.score, boxes[i.instance_id]) for i in added]
    out = PerceptionResult(
        frame.depth_m, inst, (*frame.instances, *added), frame.depth_kind, frame.backend
    )
    return out, notes


def recall_for_row(
    index: np.ndarray,
    row: int,
    perceived: PerceptionResult,
    frames: int,
    perceive_row: Callable[[int], PerceptionResult],
) -> tuple[PerceptionResult, list[str]]:
    """A dataset row's perception with the static objects it missed recalled from earlier rows.

    Parameters
    ----------
    index : ndarray of int, shape (num_samples,)
        The dataset's sample indices (``Dataset.index``, recording order).
    row : int
        The row (0-based).
    perceived : PerceptionResult
        The row's perception.
    frames : int
        Earlier rows to recall from (>= 1): the latest rows whose sample index is below the
        row's (no look-ahead, as :func:`meshtwin.sitetwin.rows.rows_before` with
        ``latest=True``; with none the perception is returned unchanged).
    perceive_row : callable
        ``perceive_row(r) -> PerceptionResult``: the same backend's perception of row ``r``.

    Returns
    -------
    (PerceptionResult, list of str)
        See :func:`recall_static`.
    """
    if isinstance(frames, bool) or int(frames) < 1:
        raise ValueError(f"recall_for_row: frames must be an integer >= 1, got {frames!r}")
    idx = np.asarray(index, dtype=np.int64).reshape(-1)
    if not np.any(idx < idx[row]):
        return perceived, []  # cold start: nothing recorded before the row
    rows = rows_before(idx, before=int(idx[row]), num_frames=int(frames), latest=True)[::-1]
    return recall_static(perceived, [perceive_row(int(r)) for r in rows])
