"""Frames for the streaming predictor: a dataset's rows in time order, or a live drop folder.

A :class:`Frame` is one row of a DeepSense-layout scenario folder (image, UE GPS fixes, time
stamp, pass id; the ground-truth sidecars of synthetic data). :func:`dataset_frames` yields a
read dataset's rows in sample-index order; :func:`follow_frames` watches a folder that a camera
writes into (each new sample's files first, then its CSV row appended) and yields each new row
once its CSV line and files are complete, until told to stop or idle too long.
"""

from __future__ import annotations

import dataclasses
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["Frame", "dataset_frames", "follow_frames"]

#: How long a drop folder may stay unreadable (a CSV line or a file half-written) before
#: :func:`follow_frames` reports it [s]: far longer than a camera needs to write one sample.
FOLLOW_SETTLE_S = 10.0


@dataclasses.dataclass(frozen=True, eq=False)
class Frame:
    """One camera frame: a row of the dataset that holds it.

    Attributes
    ----------
    ds : meshtwin.data.Dataset
        The dataset as read when the frame arrived (its site, image and sidecar paths).
    row : int
        The frame's row in ``ds`` (0-based).
    """

    ds: object
    row: int

    @property
    def sample_index(self) -> int:
        """The frame's sample index (the CSV's ``index``)."""
        return int(self.ds.index[self.row])

    @property
    def seq_index(self) -> int:
        """The UE's pass (-1: not given)."""
        return int(self.ds.seq_index[self.row])

    @property
    def time_stamp(self) -> str:
        """The CSV's time stamp ("" if none)."""
        return str(self.ds.time_stamp[self.row])

    @property
    def ue_latlon_deg(self) -> NDArray:
        """The frame's UE GPS fixes (latitude, longitude) [deg], shape (k, 2), oldest first."""
        return np.asarray(self.ds.ue_latlon_deg[self.row], dtype=np.float64).reshape(-1, 2)


def dataset_frames(ds, start_index: int | None = None, limit: int | None = None) -> Iterator[Frame]:
    """A dataset's frames in sample-index order.

    Parameters
    ----------
    ds : meshtwin.data.Dataset
    start_index : int, optional
        Only samples with at least this index (e.g. the first after the site twin's frames).
    limit : int, optional
        At most this many frames.
    """
    order = np.argsort(np.asarray(ds.index), kind="stable")
    if start_index is not None:
        order = order[np.asarray(ds.index)[order] >= int(start_index)]
    if limit is not None:
        order = order[: max(int(limit), 0)]
    for row in order:
        yield Frame(ds, int(row))


def _csv_state(folder: Path) -> tuple | None:
    csvs = sorted(folder.glob("*.csv"))
    if len(csvs) != 1:
        return None
    st = csvs[0].stat()
    return (st.st_size, st.st_mtime_ns)


def follow_frames(
    folder: str | os.PathLike[str],
    *,
    site=None,
    after_index: int | None = None,
    poll_s: float = 0.1,
    idle_timeout_s: float | None = None,
    stop: threading.Event | None = None,
    settle_s: float = FOLLOW_SETTLE_S,
) -> Iterator[Frame]:
    """Frames as they appear in a drop folder (a DeepSense-layout scenario folder that grows).

    The folder is read again whenever its CSV changes; the rows whose sample index lies above the
    last one yielded come out in sample-index order. A CSV line or a file still being written
    makes the folder unreadable for a moment: the read is retried at the next poll.

    Parameters
    ----------
    folder : path-like
    site : Site or path-like, optional
        As :func:`meshtwin.data.read_scenario` (default ``folder/site.json``).
    after_index : int, optional
        Only frames with a larger sample index.
    poll_s : float
        Seconds between checks of the CSV.
    idle_timeout_s : float, optional
        Stop after this many seconds without a new frame (None: run until ``stop``).
    stop : threading.Event, optional
        Set it to end the stream (e.g. from a signal handler).
    settle_s : float
        How long the folder may stay unreadable before the error is raised [s].

    Raises
    ------
    ValueError, FileNotFoundError
        The folder stayed unreadable for ``settle_s`` (the reader's message).
    """
    from meshtwin.data import read_scenario

    folder = Path(folder)
    last = after_index
    seen_state = None
    failing_since = None
    idle_since = time.monotonic()
    stop = stop or threading.Event()
    while not stop.is_set():
        state = _csv_state(folder)
        if state is not None and state != seen_state:
            try:
                ds = read_scenario(folder, site=site)
            except (ValueError, FileNotFoundError):
                now = time.monotonic()
                failing_since = failing_since or now
                if now - failing_since > settle_s:
                    raise
                ds = None
            if ds is not None:
                failing_since, seen_state = None, state
                for frame in dataset_frames(ds, None if last is None else last + 1):
                    if stop.is_set():
                        return
                    last = frame.sample_index
                    idle_since = time.monotonic()
                    yield frame
        if idle_timeout_s is not None and time.monotonic() - idle_since > idle_timeout_s:
            return
        stop.wait(poll_s)
