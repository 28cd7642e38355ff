"""The sample type that the readers return and the downstream stages consume.

A :class:`Dataset` holds ``num_samples`` samples as arrays (one row per sample); indexing it gives
one :class:`Sample`. Beams are 0-based (:data:`meshtwin.metrics.MISSING_BEAM` = -1 where unknown);
powers are linear, NaN where not measured.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.data.site import Site
from meshtwin.metrics import MISSING_BEAM

__all__ = ["Dataset", "Sample"]


def _frozen(a: NDArray) -> NDArray:
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Sample:
    """One sample (one row of a :class:`Dataset`).

    Attributes
    ----------
    index : int
        DeepSense global sample index.
    seq_index : int
        Pass (sequence) id; -1 if unknown.
    time_stamp : str
        Time stamp as written in the CSV ("" if unknown).
    image_paths : tuple of Path
        Absolute image paths, oldest first; the last is the current instant.
    powers : ndarray, shape (num_beams,)
        Linear L2 beam powers; NaN where missing.
    beam : int
        0-based best beam, -1 when unknown.
    ue_latlon_deg : ndarray, shape (num_fixes, 2)
        UE GPS fixes (latitude, longitude) [deg], oldest first.
    bs_latlon_deg : ndarray, shape (2,)
        BS GPS fix (latitude, longitude) [deg].
    sidecar_path : Path or None
        Ground-truth sidecar folder (synthetic data), None for real data.
    scenario : str
        Scenario the sample comes from (e.g. ``"scenario31"``).
    label_fixed : bool
        Whether the file's label disagreed with the powers and was replaced.
    """

    index: int
    seq_index: int
    time_stamp: str
    image_paths: tuple[Path, ...]
    powers: NDArray
    beam: int
    ue_latlon_deg: NDArray
    bs_latlon_deg: NDArray
    sidecar_path: Path | None
    scenario: str
    label_fixed: bool = False

    @property
    def image_path(self) -> Path:
        """Image of the current instant (the last of :attr:`image_paths`)."""
        return self.image_paths[-1]


@dataclasses.dataclass(frozen=True, eq=False)
class Dataset:
    """Samples of one scenario folder or one challenge CSV, as arrays.

    Attributes
    ----------
    name : str
        Scenario name (folder name) or challenge CSV stem.
    root : Path
        Folder of the CSV.
    index : ndarray of int, shape (num_samples,)
        DeepSense global sample index.
    seq_index : ndarray of int, shape (num_samples,)
        Pass (sequence) id; -1 if unknown.
    time_stamp : tuple of str, length num_samples
        Time stamps as written in the CSV ("" if unknown).
    image_paths : tuple of tuple of Path, length num_samples
        Absolute image paths per sample, oldest first (1 for a scenario folder, 5 = t-4 .. t for a
        challenge CSV); the last is the current instant.
    powers : ndarray of float, shape (num_samples, num_beams)
        Linear L2 beam powers; NaN where missing (a whole row when the sample has no power file).
    beam : ndarray of int, shape (num_samples,)
        0-based best beam; :data:`meshtwin.metrics.MISSING_BEAM` (-1) when unknown.
    ue_latlon_deg : ndarray of float, shape (num_samples, num_fixes, 2)
        UE GPS fixes (latitude, longitude) [deg], oldest first (1 fix for a scenario folder, 2 for
        a challenge CSV); NaN where the file held NaN.
    bs_latlon_deg : ndarray of float, shape (num_samples, 2)
        BS GPS fix (latitude, longitude) [deg], from the ``unit1_loc`` file.
    sidecar_paths : tuple of (Path or None), length num_samples
        Ground-truth sidecar folder per sample (synthetic data), None for real data.
    scenario : tuple of str, length num_samples
        Scenario of each sample (``"scenarioNN"`` from a challenge CSV's paths; the folder name
        for a scenario folder).
    site : Site or None
        Site calibration, if known.
    label_fixed : ndarray of bool, shape (num_samples,), optional
        True where the file's label disagreed with the powers' nanargmax and was replaced (see
        :mod:`meshtwin.data.deepsense`); all False by default.
    """

    name: str
    root: Path
    index: NDArray
    seq_index: NDArray
    time_stamp: tuple[str, ...]
    image_paths: tuple[tuple[Path, ...], ...]
    powers: NDArray
    beam: NDArray
    ue_latlon_deg: NDArray
    bs_latlon_deg: NDArray
    sidecar_paths: tuple[Path | None, ...]
    scenario: tuple[str, ...]
    site: Site | None = None
    label_fixed: NDArray | None = None

    def __post_init__(self) -> None:
        idx = np.array(self.index)
        n = idx.shape[0] if idx.ndim == 1 else -1
        if idx.ndim != 1 or not (n == 0 or np.issubdtype(idx.dtype, np.integer)):
            raise ValueError(
                f"Dataset.index: expected integers of shape (num_samples,), got {idx.dtype} "
                f"{idx.shape}"
            )
        fields: dict[str, object] = {"index": _frozen(idx.astype(np.int64))}
        seq = np.array(self.seq_index)
        if seq.shape != (n,) or not (n == 0 or np.issubdtype(seq.dtype, np.integer)):
            raise ValueError(
                f"Dataset.seq_index: expected integers of shape ({n},), got {seq.dtype} {seq.shape}"
            )
        fields["seq_index"] = _frozen(seq.astype(np.int64))
        powers = np.array(self.powers, dtype=np.float64)
        if powers.ndim != 2 or powers.shape[0] != n or powers.shape[1] < 1:
            raise ValueError(f"Dataset.powers: expected shape ({n}, num_beams), got {powers.shape}")
        fields["powers"] = _frozen(powers)
        beam = np.array(self.beam)
        if beam.shape != (n,) or not (n == 0 or np.issubdtype(beam.dtype, np.integer)):
            raise ValueError(
                f"Dataset.beam: expected integers of shape ({n},), got {beam.dtype} {beam.shape}"
            )
        if n and (beam.min() < MISSING_BEAM or beam.max() >= powers.shape[1]):
            raise ValueError(
                f"Dataset.beam: expected 0-based beams in [0, {powers.shape[1] - 1}] or "
                f"{MISSING_BEAM}, got values in [{beam.min()}, {beam.max()}]"
            )
        fields["beam"] = _frozen(beam.astype(np.int64))
        ue = np.array(self.ue_latlon_deg, dtype=np.float64)
        if ue.ndim != 3 or ue.shape[0] != n or ue.shape[2] != 2 or ue.shape[1] < 1:
            raise ValueError(
                f"Dataset.ue_latlon_deg: expected shape ({n}, num_fixes, 2), got {ue.shape}"
            )
        fields["ue_latlon_deg"] = _frozen(ue)
        bs = np.array(self.bs_latlon_deg, dtype=np.float64)
        if bs.shape != (n, 2):
            raise ValueError(f"Dataset.bs_latlon_deg: expected shape ({n}, 2), got {bs.shape}")
        fields["bs_latlon_deg"] = _frozen(bs)
        fixed = np.zeros(n, dtype=bool) if self.label_fixed is None else np.array(self.label_fixed)
        if fixed.shape != (n,) or fixed.dtype != bool:
            raise ValueError(
                f"Dataset.label_fixed: expected bools of shape ({n},), got {fixed.dtype} "
                f"{fixed.shape}"
            )
        fields["label_fixed"] = _frozen(fixed)
        fields["time_stamp"] = tuple(str(t) for t in self.time_stamp)
        fields["image_paths"] = tuple(tuple(Path(p) for p in ps) for ps in self.image_paths)
        fields["sidecar_paths"] = tuple(None if p is None else Path(p) for p in self.sidecar_paths)
        fields["scenario"] = tuple(str(s) for s in self.scenario)
        for name in ("time_stamp", "image_paths", "sidecar_paths", "scenario"):
            if len(fields[name]) != n:  # type: ignore[arg-type]
                raise ValueError(
                    f"Dataset.{name}: expected {n} entries (one per sample), "
                    f"got {len(fields[name])}"  # type: ignore[arg-type]
                )
        if any(len(ps) == 0 for ps in fields["image_paths"]):  # type: ignore[attr-defined]
            raise ValueError("Dataset.image_paths: every sample needs at least one image path")
        if self.site is not None and not isinstance(self.site, Site):
            raise ValueError(
                f"Dataset.site: expected a Site or None, got {type(self.site).__name__}"
            )
        object.__setattr__(self, "root", Path(self.root))
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    # --- sizes ----------------------------------------------------------------------------------

    @property
    def num_samples(self) -> int:
        """Number of samples."""
        return int(self.index.shape[0])

    @property
    def num_beams(self) -> int:
        """Number of L2 beams (columns of :attr:`powers`)."""
        return int(self.powers.shape[1])

    @property
    def num_fixes(self) -> int:
        """UE GPS fixes per sample."""
        return int(self.ue_latlon_deg.shape[1])

    @property
    def label_fixes(self) -> int:
        """How many file labels disagreed with the powers and were replaced."""
        return int(np.count_nonzero(self.label_fixed))

    def __len__(self) -> int:
        return self.num_samples

    # --- access ---------------------------------------------------------------------------------

    def __getitem__(self, i: int) -> Sample:
        """The ``i``-th sample (negative counts from the end); see :meth:`subset` for many."""
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(
                f"Dataset[i]: expected an integer position, got {type(i).__name__}; "
                "use Dataset.subset(...) for a mask or several positions"
            )
        n = self.num_samples
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"Dataset[{i}]: position out of range for {n} samples")
        return Sample(
            index=int(self.index[j]),
            seq_index=int(self.seq_index[j]),
            time_stamp=self.time_stamp[j],
            image_paths=self.image_paths[j],
            powers=self.powers[j],
            beam=int(self.beam[j]),
            ue_latlon_deg=self.ue_latlon_deg[j],
            bs_latlon_deg=self.bs_latlon_deg[j],
            sidecar_path=self.sidecar_paths[j],
            scenario=self.scenario[j],
            label_fixed=bool(self.label_fixed[j]),
        )

    def __iter__(self) -> Iterator[Sample]:
        for j in range(self.num_samples):
            yield self[j]

    def subset(self, mask_or_indices: ArrayLike) -> Dataset:
        """The samples selected by a boolean mask or by positions, in the given order.

        Parameters
        ----------
        mask_or_indices : array_like
            Bool of shape (num_samples,), or integer positions of shape (k,) (0-based positions
            into this dataset, not DeepSense ``index`` values).
        """
        sel = np.asarray(mask_or_indices)
        n = self.num_samples
        if sel.dtype == bool:
            if sel.shape != (n,):
                raise ValueError(f"subset: expected a mask of shape ({n},), got {sel.shape}")
            pos = np.flatnonzero(sel)
        elif sel.ndim == 1 and (sel.size == 0 or np.issubdtype(sel.dtype, np.integer)):
            pos = sel.astype(np.int64)
            if pos.size and (pos.min() < -n or pos.max() >= n):
                raise ValueError(
                    f"subset: positions must lie in [{-n}, {n - 1}], got [{pos.min()}, {pos.max()}]"
                )
            pos = np.where(pos < 0, pos + n, pos)
        else:
            raise ValueError(
                f"subset: expected a bool mask of shape ({n},) or integer positions of shape "
                f"(k,), got {sel.dtype} {sel.shape}"
            )
        take = [int(j) for j in pos]
        return dataclasses.replace(
            self,
            index=self.index[pos],
            seq_index=self.seq_index[pos],
            time_stamp=tuple(self.time_stamp[j] for j in take),
            image_paths=tuple(self.image_paths[j] for j in take),
            powers=self.powers[pos],
            beam=self.beam[pos],
            ue_latlon_deg=self.ue_latlon_deg[pos],
            bs_latlon_deg=self.bs_latlon_deg[pos],
            sidecar_paths=tuple(self.sidecar_paths[j] for j in take),
            scenario=tuple(self.scenario[j] for j in take),
            label_fixed=self.label_fixed[pos],
        )
