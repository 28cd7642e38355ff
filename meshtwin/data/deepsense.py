"""Reader of DeepSense 6G data: scenario folders and the 2022 challenge CSVs.

Two layouts (``docs/notes/deepsense6g-format.md``, sections 1a and 1b):

* **Scenario folder** (:func:`read_scenario`): ``scenarioNN/<one>.csv`` (``scenario31_dev.csv``,
  ``scenario34.csv``, ...) with the columns ``index, unit1_rgb, unit1_pwr_60ghz, unit1_loc,
  unit2_loc, unit1_beam`` (required), ``unit1_max_pwr, time_stamp, seq_index`` (optional) and any
  others (ignored). Paths are relative to the CSV's folder and start with ``./``:
  ``unit1/camera_data/image_<i>.jpg``, ``unit1/mmWave_data/mmWave_power_<i>.txt`` (64 linear
  powers, one per line, ``nan`` allowed), ``unit1/GPS_data/gps_location.txt`` (the BS's lat and
  lon, the same file on every row), ``unit2/GPS_data/GPS_location_<i>.txt`` (the UE's lat and lon,
  on one or two lines). One image and one UE fix per sample. A ``site.json`` in the folder is loaded
  when no site is given; ``ground_truth/sample_<i>/`` folders (synthetic data) become the samples'
  sidecar paths.
* **Challenge CSV** (:func:`read_challenge_csv`): columns ``unit1_rgb_1..5`` (t-4 .. t),
  ``unit2_loc_1, unit2_loc_2`` (UE fixes at t-4 and t-3), ``unit1_loc``, optionally ``unit1_beam``
  (absent in the test set), ``unit1_pwr_60ghz`` and ``index``; paths such as
  ``./scenario31/unit1/...`` are relative to a root folder. Each row's scenario is the
  ``scenarioNN`` part of its paths.

Labels and missing powers (the policy of :mod:`meshtwin.metrics`):

* The files' ``unit1_beam`` is 1-based; it becomes 0-based here.
* When a row has a power file, its label is recomputed as :func:`meshtwin.metrics.best_beam` of the
  powers (nanargmax over the finite powers, -1 when all are NaN). The released labels came from a
  plain ``argmax`` and point at the first NaN on rows with NaN powers; wherever the file's label
  disagrees with the recomputed one, the recomputed label is used and the row is flagged
  (``Dataset.label_fixed``, counted by ``Dataset.label_fixes``). An empty label cell counts as no
  label (no disagreement).
* A row without a power file (challenge CSVs) has NaN powers and keeps the file's label (-1 when the
  column is absent or the cell empty).
* A power file that the CSV names but that does not exist raises :class:`FileNotFoundError` naming
  the row's index and the path; so does a missing image or GPS file.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin._io import read_text
from meshtwin.constants import NUM_L2_BEAMS
from meshtwin.data.samples import Dataset
from meshtwin.data.site import Site, load_site
from meshtwin.metrics import MISSING_BEAM, best_beam

__all__ = [
    "SCENARIO_REQUIRED_COLUMNS",
    "SITE_FILE_NAME",
    "read_challenge_csv",
    "read_dataset",
    "read_scenario",
]

#: Columns that a scenario CSV must have.
SCENARIO_REQUIRED_COLUMNS = (
    "index",
    "unit1_rgb",
    "unit1_pwr_60ghz",
    "unit1_loc",
    "unit2_loc",
    "unit1_beam",
)

#: Name of the site file looked for in a scenario folder.
SITE_FILE_NAME = "site.json"

#: Name of the folder of per-sample ground-truth sidecars (synthetic data).
GROUND_TRUTH_DIR = "ground_truth"

_SCENARIO_RE = re.compile(r"scenario\d+")
_MISSING_CELLS = ("", "nan", "none", "null")


# --- Small parsers ------------------------------------------------------------------------------


def _row_name(row_index: int | str) -> str:
    return f"row with index {row_index}"


def _parse_int(text: str | None, column: str, where: str, source: Path) -> int | None:
    """An integer cell (``"17"`` or ``"17.0"``); None for an empty or NaN cell."""
    t = (text or "").strip()
    if t.lower() in _MISSING_CELLS:
        return None
    try:
        value = float(t)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value) or value != int(value):
        raise ValueError(f"{source}: {where}: column '{column}': expected an integer, got {t!r}")
    return int(value)


def _resolve(base: Path, text: str | None, column: str, where: str, source: Path) -> Path:
    """A path cell, relative to ``base`` (a leading ``./`` is optional), made absolute."""
    t = (text or "").strip()
    if not t:
        raise ValueError(
            f"{source}: {where}: column '{column}': expected a path, got an empty cell"
        )
    p = Path(t)
    return Path(os.path.abspath(p if p.is_absolute() else base / p))


def _read_numbers(path: Path, what: str, where: str) -> list[float]:
    """Whitespace-, comma- or line-separated numbers of a small text file (``nan`` allowed)."""
    if path.is_dir():
        raise ValueError(f"{where}: {what} file {str(path)!r} is a directory, expected a file")
    if not path.is_file():
        raise FileNotFoundError(f"{where}: {what} file {str(path)!r} does not exist")
    text = read_text(path, f"{what} file")
    tokens = text.replace(",", " ").replace("[", " ").replace("]", " ").split()
    try:
        return [float(tok) for tok in tokens]
    except ValueError:
        bad = next(tok for tok in tokens if not _is_float(tok))
        raise ValueError(f"{path}: {what} file: expected numbers, got {bad!r}") from None


def _is_float(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def _read_powers(path: Path, num_beams: int, where: str) -> NDArray:
    """A power file: ``num_beams`` linear powers, >= 0 or NaN. Shape (num_beams,)."""
    values = _read_numbers(path, "power", where)
    if len(values) != num_beams:
        raise ValueError(
            f"{path}: power file: expected {num_beams} values (one per beam), got {len(values)}"
        )
    p = np.asarray(values, dtype=np.float64)
    bad = ~np.isnan(p) & ~(np.isfinite(p) & (p >= 0))
    if bad.any():
        raise ValueError(
            f"{path}: power file: expected linear powers >= 0 or nan, got {float(p[bad][0])!r} "
            f"(line {int(np.flatnonzero(bad)[0]) + 1})"
        )
    return p


def _read_latlon(path: Path, what: str, where: str, allow_nan: bool) -> NDArray:
    """A GPS file: latitude and longitude [deg]. Shape (2,)."""
    values = _read_numbers(path, what, where)
    if len(values) != 2:
        raise ValueError(
            f"{path}: {what} file: expected 2 numbers (latitude, longitude), got {len(values)}"
        )
    lat, lon = values
    finite = np.isfinite(lat) and np.isfinite(lon)
    if not finite and not (allow_nan and np.isnan(lat) and np.isnan(lon)):
        raise ValueError(
            f"{path}: {what} file: expected finite latitude and longitude, got {values}"
        )
    if finite and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise ValueError(
            f"{path}: {what} file: expected latitude in [-90, 90] and longitude in "
            f"[-180, 180] deg, got {values}"
        )
    return np.asarray(values, dtype=np.float64)


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """Header (stripped names) and rows of a CSV file (UTF-8, no column named twice)."""
    reader = csv.reader(io.StringIO(read_text(path, "CSV file"), newline=""))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise ValueError(f"{path}: empty CSV file (no header)") from None
    except csv.Error as err:
        raise ValueError(f"{path}: line 1: not a valid CSV line: {err}") from None
    twice = next((h for k, h in enumerate(header) if h in header[:k]), None)
    if twice is not None:
        raise ValueError(f"{path}: column {twice!r} appears twice in the header")
    rows = []
    try:
        for line, cells in enumerate(reader, start=2):
            if not any(c.strip() for c in cells):
                continue
            if len(cells) != len(header):
                raise ValueError(
                    f"{path}: line {line}: expected {len(header)} cells (as in the header), "
                    f"got {len(cells)}"
                )
            rows.append(dict(zip(header, cells, strict=True)))
    except csv.Error as err:
        raise ValueError(f"{path}: line {reader.line_num}: not a valid CSV line: {err}") from None
    return header, rows


def _require_columns(path: Path, header: Sequence[str], required: Sequence[str]) -> None:
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(
            f"{path}: missing required column(s) {missing}; found columns {list(header)}"
        )


def _numbered_columns(header: Sequence[str], prefix: str) -> list[str]:
    """Columns ``<prefix>_1, <prefix>_2, ...`` in numeric order."""
    found = []
    for h in header:
        m = re.fullmatch(re.escape(prefix) + r"_(\d+)", h)
        if m:
            found.append((int(m.group(1)), h))
    return [h for _, h in sorted(found)]


def _as_site(site: Site | str | os.PathLike[str] | None) -> Site | None:
    if site is None or isinstance(site, Site):
        return site
    if isinstance(site, (str, os.PathLike)):
        return load_site(site)
    raise ValueError(
        f"site: expected a Site, a path to a site file or None, got {type(site).__name__}"
    )


def _labels(powers: NDArray, file_label: NDArray, has_power: NDArray) -> tuple[NDArray, NDArray]:
    """Final 0-based labels and the rows whose file label was replaced.

    Parameters
    ----------
    powers : ndarray, shape (num_samples, num_beams)
    file_label : ndarray of int, shape (num_samples,)
        0-based label from the file, -1 where the file has none.
    has_power : ndarray of bool, shape (num_samples,)
        Rows whose powers come from a power file.
    """
    if powers.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
    computed = best_beam(powers)
    labelled = file_label != MISSING_BEAM
    fixed = has_power & labelled & (file_label != computed)
    return np.where(has_power, computed, file_label).astype(np.int64), fixed


class _GpsCache:
    """Reads each distinct BS GPS file once."""

    def __init__(self) -> None:
        self._values: dict[Path, NDArray] = {}

    def get(self, path: Path, where: str) -> NDArray:
        if path not in self._values:
            self._values[path] = _read_latlon(path, "BS GPS (unit1_loc)", where, allow_nan=False)
        return self._values[path]


def _check_label_range(label: int | None, num_beams: int, source: Path, where: str) -> int:
    if label is None:
        return MISSING_BEAM
    if not 1 <= label <= num_beams:
        raise ValueError(
            f"{source}: {where}: column 'unit1_beam': expected a 1-based beam in [1, {num_beams}], "
            f"got {label}"
        )
    return label - 1


def _require_file(path: Path, column: str, where: str) -> None:
    if path.is_dir():
        raise ValueError(f"{where}: {column} file {str(path)!r} is a directory, expected a file")
    if not path.is_file():
        raise FileNotFoundError(f"{where}: {column} file {str(path)!r} does not exist")


# --- Scenario folders ---------------------------------------------------------------------------


def read_scenario(
    folder: str | os.PathLike[str],
    site: Site | str | os.PathLike[str] | None = None,
    check_images: bool = True,
) -> Dataset:
    """Read a DeepSense 6G scenario folder (or one written by :class:`DeepSenseWriter`).

    Parameters
    ----------
    folder : path-like
        The scenario folder, holding exactly one ``*.csv``.
    site : Site or path-like or None
        The site calibration, or the path of a site file. None loads ``folder/site.json`` if it
        exists (synthetic data) and otherwise leaves ``Dataset.site`` None (real data has no
        heading or camera calibration: supply one).
    check_images : bool
        Check that every image file exists.

    Returns
    -------
    Dataset
        One image and one UE fix per sample, in the CSV's row order; ``name`` and every
        ``scenario`` entry are the folder's name.

    Raises
    ------
    FileNotFoundError
        Missing folder, power, GPS or image file (the message names the row's index and the path).
    ValueError
        No CSV or several, a missing column, a malformed cell or file (named).
    """
    root = Path(os.path.abspath(folder))
    if root.exists() and not root.is_dir():
        raise ValueError(f"scenario folder {str(root)!r} is a file, expected a folder")
    if not root.is_dir():
        raise FileNotFoundError(f"scenario folder {str(root)!r} does not exist")
    csvs = sorted(root.glob("*.csv"))
    if len(csvs) != 1:
        raise ValueError(
            f"{root}: expected exactly one *.csv file in the scenario folder, found "
            f"{len(csvs)}: {[p.name for p in csvs]}"
        )
    csv_path = csvs[0]
    if site is None and (root / SITE_FILE_NAME).exists():
        site = root / SITE_FILE_NAME
    site_obj = _as_site(site)
    num_beams = site_obj.l2.num_beams if site_obj is not None else NUM_L2_BEAMS

    header, rows = _read_csv(csv_path)
    _require_columns(csv_path, header, SCENARIO_REQUIRED_COLUMNS)
    n = len(rows)
    index = np.zeros(n, dtype=np.int64)
    seq_index = np.full(n, -1, dtype=np.int64)
    powers = np.full((n, num_beams), np.nan)
    file_label = np.full(n, MISSING_BEAM, dtype=np.int64)
    ue = np.full((n, 1, 2), np.nan)
    bs = np.full((n, 2), np.nan)
    time_stamp: list[str] = []
    images: list[tuple[Path, ...]] = []
    sidecars: list[Path | None] = []
    seen: dict[int, int] = {}
    gps = _GpsCache()
    for r, row in enumerate(rows):
        i = _parse_int(row["index"], "index", f"data row {r + 1}", csv_path)
        if i is None:
            raise ValueError(f"{csv_path}: data row {r + 1}: column 'index' is empty")
        if i in seen:
            raise ValueError(
                f"{csv_path}: index {i} appears twice (data rows {seen[i] + 1} and {r + 1})"
            )
        seen[i] = r
        where = f"{csv_path.name}, {_row_name(i)}"
        index[r] = i
        seq = _parse_int(row.get("seq_index"), "seq_index", _row_name(i), csv_path)
        seq_index[r] = -1 if seq is None else seq
        time_stamp.append((row.get("time_stamp") or "").strip())
        image = _resolve(root, row["unit1_rgb"], "unit1_rgb", _row_name(i), csv_path)
        if check_images:
            _require_file(image, "image (unit1_rgb)", where)
        images.append((image,))
        pwr = _resolve(root, row["unit1_pwr_60ghz"], "unit1_pwr_60ghz", _row_name(i), csv_path)
        powers[r] = _read_powers(pwr, num_beams, where)
        label = _parse_int(row["unit1_beam"], "unit1_beam", _row_name(i), csv_path)
        file_label[r] = _check_label_range(label, num_beams, csv_path, _row_name(i))
        ue_path = _resolve(root, row["unit2_loc"], "unit2_loc", _row_name(i), csv_path)
        ue[r, 0] = _read_latlon(ue_path, "UE GPS (unit2_loc)", where, allow_nan=True)
        bs_path = _resolve(root, row["unit1_loc"], "unit1_loc", _row_name(i), csv_path)
        bs[r] = gps.get(bs_path, where)
        gt = root / GROUND_TRUTH_DIR / f"sample_{i}"
        sidecars.append(gt if gt.is_dir() else None)
    beam, fixed = _labels(powers, file_label, np.ones(n, dtype=bool))
    return Dataset(
        name=root.name,
        root=root,
        index=index,
        seq_index=seq_index,
        time_stamp=tuple(time_stamp),
        image_paths=tuple(images),
        powers=powers,
        beam=beam,
        ue_latlon_deg=ue,
        bs_latlon_deg=bs,
        sidecar_paths=tuple(sidecars),
        scenario=(root.name,) * n,
        site=site_obj,
        label_fixed=fixed,
    )


# --- Challenge CSVs -----------------------------------------------------------------------------


def read_challenge_csv(
    csv_path: str | os.PathLike[str],
    root: str | os.PathLike[str] | None = None,
    site: Site | str | os.PathLike[str] | None = None,
    check_images: bool = True,
) -> Dataset:
    """Read a 2022 challenge CSV (dev, adaptation or test set).

    Parameters
    ----------
    csv_path : path-like
        The CSV, with columns ``unit1_rgb_1..K`` (K = 5), ``unit2_loc_1..F`` (F = 2) and
        ``unit1_loc``; optionally ``unit1_beam`` (1-based), ``unit1_pwr_60ghz``, ``index``,
        ``seq_index`` and ``time_stamp``. Other columns (``unit1_lidar_*``, ...) are ignored.
    root : path-like, optional
        Folder the CSV's paths are relative to; default the CSV's folder.
    site : Site or path-like or None
        Site calibration or the path of a site file (not looked for automatically: a challenge
        CSV mixes scenarios).
    check_images : bool
        Check that every image file exists.

    Returns
    -------
    Dataset
        ``name`` is the CSV's stem; ``index`` the ``index`` column or else the 0-based row number;
        ``scenario`` the ``scenarioNN`` part of each row's current image path (the CSV's stem if
        the path has none); powers NaN unless ``unit1_pwr_60ghz`` is given; ``sidecar_paths`` None.
    """
    path = Path(os.path.abspath(csv_path))
    if not path.is_file():
        raise FileNotFoundError(f"challenge CSV {str(path)!r} does not exist")
    base = Path(os.path.abspath(root)) if root is not None else path.parent
    if not base.is_dir():
        raise FileNotFoundError(f"root folder {str(base)!r} of {path.name} does not exist")
    site_obj = _as_site(site)
    num_beams = site_obj.l2.num_beams if site_obj is not None else NUM_L2_BEAMS

    header, rows = _read_csv(path)
    rgb_cols = _numbered_columns(header, "unit1_rgb")
    ue_cols = _numbered_columns(header, "unit2_loc")
    missing = [
        name
        for name, ok in (
            ("unit1_rgb_1", bool(rgb_cols)),
            ("unit2_loc_1", bool(ue_cols)),
            ("unit1_loc", "unit1_loc" in header),
        )
        if not ok
    ]
    if missing:
        raise ValueError(
            f"{path}: missing required column(s) {missing} (challenge CSV: unit1_rgb_1..5, "
            f"unit2_loc_1..2, unit1_loc); found columns {header}"
        )
    has_index = "index" in header
    has_label = "unit1_beam" in header
    has_power_col = "unit1_pwr_60ghz" in header
    n = len(rows)
    index = np.arange(n, dtype=np.int64)
    seq_index = np.full(n, -1, dtype=np.int64)
    powers = np.full((n, num_beams), np.nan)
    has_power = np.zeros(n, dtype=bool)
    file_label = np.full(n, MISSING_BEAM, dtype=np.int64)
    ue = np.full((n, len(ue_cols), 2), np.nan)
    bs = np.full((n, 2), np.nan)
    time_stamp: list[str] = []
    images: list[tuple[Path, ...]] = []
    scenario: list[str] = []
    gps = _GpsCache()
    for r, row in enumerate(rows):
        if has_index:
            i = _parse_int(row["index"], "index", f"data row {r + 1}", path)
            if i is None:
                raise ValueError(f"{path}: data row {r + 1}: column 'index' is empty")
            index[r] = i
        i = int(index[r])
        where = f"{path.name}, {_row_name(i)}"
        seq = _parse_int(row.get("seq_index"), "seq_index", _row_name(i), path)
        seq_index[r] = -1 if seq is None else seq
        time_stamp.append((row.get("time_stamp") or "").strip())
        paths = tuple(_resolve(base, row[c], c, _row_name(i), path) for c in rgb_cols)
        if check_images:
            for c, p in zip(rgb_cols, paths, strict=True):
                _require_file(p, f"image ({c})", where)
        images.append(paths)
        found = _SCENARIO_RE.findall(row[rgb_cols[-1]])
        scenario.append(found[-1] if found else path.stem)
        if has_power_col and row["unit1_pwr_60ghz"].strip():
            pwr = _resolve(base, row["unit1_pwr_60ghz"], "unit1_pwr_60ghz", _row_name(i), path)
            powers[r] = _read_powers(pwr, num_beams, where)
            has_power[r] = True
        if has_label:
            label = _parse_int(row["unit1_beam"], "unit1_beam", _row_name(i), path)
            file_label[r] = _check_label_range(label, num_beams, path, _row_name(i))
        for f, c in enumerate(ue_cols):
            p = _resolve(base, row[c], c, _row_name(i), path)
            ue[r, f] = _read_latlon(p, f"UE GPS ({c})", where, allow_nan=True)
        bs[r] = gps.get(_resolve(base, row["unit1_loc"], "unit1_loc", _row_name(i), path), where)
    if len(set(index.tolist())) != n:
        dup = next(v for v in index.tolist() if (index == v).sum() > 1)
        raise ValueError(f"{path}: index {dup} appears more than once")
    beam, fixed = _labels(powers, file_label, has_power)
    return Dataset(
        name=path.stem,
        root=base,
        index=index,
        seq_index=seq_index,
        time_stamp=tuple(time_stamp),
        image_paths=tuple(images),
        powers=powers,
        beam=beam,
        ue_latlon_deg=ue,
        bs_latlon_deg=bs,
        sidecar_paths=(None,) * n,
        scenario=tuple(scenario),
        site=site_obj,
        label_fixed=fixed,
    )


def read_dataset(
    path: str | os.PathLike[str], site: Site | str | os.PathLike[str] | None = None
) -> Dataset:
    """Read a scenario folder or a challenge CSV, by the kind of path.

    A folder goes to :func:`read_scenario`, a ``.csv`` file to :func:`read_challenge_csv`. What
    the commands read: a dataset without samples (a CSV with only its header) is refused.

    Parameters
    ----------
    path : path-like
        A folder, or a ``.csv`` file.
    site : Site or path-like or None
        Passed on.
    """
    p = Path(path)
    if p.is_dir() or p.suffix.lower() == ".csv":
        ds = read_scenario(p, site=site) if p.is_dir() else read_challenge_csv(p, site=site)
        if len(ds) == 0:
            where = next(p.glob("*.csv"), p) if p.is_dir() else p
            raise ValueError(f"{where}: no samples (the CSV has only its header)")
        return ds
    if not p.exists():
        raise FileNotFoundError(f"dataset path {str(p)!r} does not exist")
    raise ValueError(
        f"dataset path {str(p)!r}: expected a scenario folder or a .csv file, got a "
        f"{p.suffix or 'extension-less'} file"
    )
