"""Writer of scenario folders in the DeepSense 6G layout (synthetic scenarios), resumable.

Layout written under ``root`` (read back by :func:`meshtwin.data.read_scenario`)::

    root/
      <name>.csv                           # index,unit1_rgb,unit1_pwr_60ghz,unit1_loc,unit2_loc,
                                           # unit1_beam,unit1_max_pwr,time_stamp,seq_index
      site.json                            # meshtwin.data.save_site
      unit1/camera_data/image_<i>.jpg      # JPEG
      unit1/mmWave_data/mmWave_power_<i>.txt   # num_beams linear powers, one per line (repr, exact)
      unit1/GPS_data/gps_location.txt      # BS latitude and longitude, one per line (%.10f)
      unit2/GPS_data/GPS_location_<i>.txt  # UE latitude and longitude, one per line (%.10f)
      ground_truth/sample_<i>/<file>       # sidecars (optional)
      .records/sample_<i>.json             # the sample's CSV row; written last

CSV paths are relative and start with ``./``; ``unit1_beam`` is 1-based (``best_beam + 1`` of the
written powers, empty when every power is NaN) and ``unit1_max_pwr`` the largest finite power
(empty likewise). Powers are written with ``repr`` so they read back bit for bit; NaN as ``nan``.

Resumability: every file is written atomically (:func:`meshtwin._io.atomic_write`), and a sample's
record file last, so a sample is finished (:meth:`DeepSenseWriter.is_done`) exactly when its record
exists. :meth:`DeepSenseWriter.finalize` rebuilds the CSV from the records. An interrupted run loses
nothing already finished, a rerun skips finished samples, and several processes may write different
samples at once: they share no state but the folders (created with ``exist_ok``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from PIL import Image

from meshtwin._io import atomic_write, read_json, read_text, remove_stale_temporaries
from meshtwin.data.deepsense import GROUND_TRUTH_DIR, SITE_FILE_NAME
from meshtwin.data.site import Site, load_site, save_site
from meshtwin.metrics import MISSING_BEAM, best_beam

__all__ = ["CSV_COLUMNS", "DeepSenseWriter", "EncodedSample", "SampleEncoder"]

#: Columns of the CSV written, in order.
CSV_COLUMNS = (
    "index",
    "unit1_rgb",
    "unit1_pwr_60ghz",
    "unit1_loc",
    "unit2_loc",
    "unit1_beam",
    "unit1_max_pwr",
    "time_stamp",
    "seq_index",
)

RECORDS_DIR = ".records"
BS_GPS_FILE = "unit1/GPS_data/gps_location.txt"
_SIDECAR_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")


def _gps_text(latlon_deg: NDArray) -> str:
    return f"{latlon_deg[0]:.10f}\n{latlon_deg[1]:.10f}\n"


def _powers_text(powers: NDArray) -> str:
    return "".join(f"{float(p)!r}\n" for p in powers)


def _check_latlon(value: ArrayLike, name: str) -> NDArray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected (latitude, longitude) [deg], got {value!r}") from None
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(
            f"{name}: expected 2 finite numbers (latitude, longitude) [deg], got {value!r}"
        )
    if not (-90.0 <= a[0] <= 90.0 and -180.0 <= a[1] <= 180.0):
        raise ValueError(
            f"{name}: expected latitude in [-90, 90] and longitude in [-180, 180] deg, "
            f"got {value!r}"
        )
    return a


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"Object of type {type(obj).__name__} is not JSON serializable")


@dataclasses.dataclass(frozen=True)
class EncodedSample:
    """One sample's files, encoded in memory and not yet written.

    Attributes
    ----------
    index : int
        DeepSense sample index.
    files : dict of str -> bytes
        Relative path in the scenario folder -> content (image, powers, UE GPS, sidecars).
    sidecar_names : tuple of str
        File names of the sample's ground-truth sidecars.
    record : dict of str -> str
        The sample's CSV row (column -> cell text), written last.
    """

    index: int
    files: dict
    sidecar_names: tuple
    record: dict


class SampleEncoder:
    """Validates and encodes samples of a site without touching any file.

    What a Dask worker without the output folder's filesystem runs (``--gather``); the client's
    :class:`DeepSenseWriter` then writes the :class:`EncodedSample` it returns.

    Parameters
    ----------
    site : Site
    jpeg_quality : int
        JPEG quality (1..95) of images given as arrays or PIL images.
    """

    def __init__(self, site: Site, jpeg_quality: int = 90) -> None:
        if not isinstance(site, Site):
            raise ValueError(f"DeepSenseWriter(site): expected a Site, got {type(site).__name__}")
        if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int):
            raise ValueError(
                f"DeepSenseWriter(jpeg_quality): expected an int, got {jpeg_quality!r}"
            )
        if not 1 <= jpeg_quality <= 95:
            raise ValueError(f"DeepSenseWriter(jpeg_quality): expected 1..95, got {jpeg_quality}")
        self.site = site
        self.jpeg_quality = jpeg_quality

    @staticmethod
    def relative_paths(index: int) -> dict[str, str]:
        """The CSV's path cells of sample ``index`` (relative, starting with ``./``)."""
        return {
            "unit1_rgb": f"./unit1/camera_data/image_{index}.jpg",
            "unit1_pwr_60ghz": f"./unit1/mmWave_data/mmWave_power_{index}.txt",
            "unit1_loc": f"./{BS_GPS_FILE}",
            "unit2_loc": f"./unit2/GPS_data/GPS_location_{index}.txt",
        }

    # --- encoding (in memory, before anything is written) ---------------------------------------

    def _encode_image(self, image: Any, index: int) -> bytes:
        size = (self.site.image_width_px, self.site.image_height_px)
        where = f"write_sample(index={index}, image)"
        if isinstance(image, (bytes, bytearray, memoryview)):
            data = bytes(image)
            try:
                with Image.open(io.BytesIO(data)) as im:
                    fmt, got = im.format, im.size
            except Exception as err:  # PIL raises several types for undecodable data
                raise ValueError(
                    f"{where}: expected JPEG bytes, could not decode them: {err}"
                ) from None
            if fmt != "JPEG":
                raise ValueError(f"{where}: expected JPEG bytes, got {fmt} data")
            if got != size:
                raise ValueError(
                    f"{where}: expected a {size[0]} x {size[1]} px image (the site's camera), "
                    f"got {got[0]} x {got[1]}"
                )
            return data
        if isinstance(image, Image.Image):
            im = image.convert("RGB")
        else:
            arr = np.asarray(image)
            if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
                raise ValueError(
                    f"{where}: expected JPEG bytes, a PIL image or a uint8 array of shape "
                    f"(height, width, 3), got {type(image).__name__} {arr.dtype} {arr.shape}"
                )
            im = Image.fromarray(np.ascontiguousarray(arr))
        if im.size != size:
            raise ValueError(
                f"{where}: expected a {size[0]} x {size[1]} px image (the site's camera), "
                f"got {im.size[0]} x {im.size[1]}"
            )
        buf = io.BytesIO()
        im.save(buf, format="JPEG", quality=self.jpeg_quality)
        return buf.getvalue()

    @staticmethod
    def _encode_sidecar(filename: str, value: Any, index: int) -> bytes:
        where = f"write_sample(index={index}): sidecar {filename!r}"
        if not isinstance(filename, str) or not _SIDECAR_NAME_RE.fullmatch(filename):
            raise ValueError(
                f"write_sample(index={index}): sidecar name: expected a plain file name "
                f"(letters, digits, '_', '.', '-'), got {filename!r}"
            )
        if filename.endswith(".npz"):
            if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
                raise ValueError(
                    f"{where}: expected a dict of name -> array, got {type(value).__name__}"
                )
            buf = io.BytesIO()
            try:
                arrays = {k: np.asarray(v) for k, v in value.items()}
                if any(a.dtype == object for a in arrays.values()):
                    raise ValueError("object arrays are not allowed")
                np.savez_compressed(buf, **arrays)
            except (TypeError, ValueError) as err:
                raise ValueError(f"{where}: could not save the arrays: {err}") from None
            return buf.getvalue()
        if filename.endswith(".json"):
            try:
                return (json.dumps(value, indent=1, default=_json_default) + "\n").encode()
            except (TypeError, ValueError) as err:
                raise ValueError(f"{where}: not JSON-serialisable: {err}") from None
        if isinstance(value, (bytes, bytearray, memoryview)):
            return bytes(value)
        raise ValueError(
            f"{where}: expected bytes for a file that is not .npz or .json, "
            f"got {type(value).__name__}"
        )

    # --- samples --------------------------------------------------------------------------------

    def encode_sample(
        self,
        index: int,
        seq_index: int,
        time_stamp: str,
        image: bytes | Image.Image | ArrayLike,
        powers: ArrayLike,
        ue_latlon_deg: ArrayLike,
        sidecars: Mapping[str, Any] | None = None,
    ) -> EncodedSample:
        """Validate and encode every file of one sample in memory (nothing is written).

        Parameters
        ----------
        index : int
            DeepSense global sample index (>= 0; DeepSense's own start at 1).
        seq_index : int
            Pass (sequence) id.
        time_stamp : str
            Time stamp, written as is.
        image : bytes or PIL.Image.Image or ndarray of uint8, shape (height_px, width_px, 3)
            JPEG bytes (written unchanged) or an RGB image (encoded as JPEG); its size must be the
            site camera's.
        powers : array_like, shape (num_beams,)
            Linear beam powers (>= 0), NaN where not measured.
        ue_latlon_deg : array_like, shape (2,)
            UE GPS fix (latitude, longitude) [deg].
        sidecars : mapping, optional
            ``{file name: content}`` written to ``ground_truth/sample_<index>/``: for ``.npz`` a
            dict of arrays (``np.savez_compressed``), for ``.json`` a JSON-serialisable object
            (NumPy arrays and scalars allowed), otherwise bytes.

        Returns
        -------
        EncodedSample
        """
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise ValueError(f"write_sample(index): expected an int, got {index!r}")
        index = int(index)
        if index < 0:
            raise ValueError(f"write_sample(index): expected an index >= 0, got {index}")
        if isinstance(seq_index, (bool, np.bool_)) or not isinstance(seq_index, (int, np.integer)):
            raise ValueError(
                f"write_sample(index={index}, seq_index): expected an int, got {seq_index!r}"
            )
        if not isinstance(time_stamp, str) or "\n" in time_stamp or "\r" in time_stamp:
            raise ValueError(
                f"write_sample(index={index}, time_stamp): expected a one-line string, "
                f"got {time_stamp!r}"
            )
        nb = self.site.l2.num_beams
        try:
            p = np.asarray(powers, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"write_sample(index={index}, powers): expected {nb} numbers, got {powers!r}"
            ) from None
        if p.shape != (nb,):
            raise ValueError(
                f"write_sample(index={index}, powers): expected shape ({nb},) (the site's L2 "
                f"beams), got {p.shape}"
            )
        bad = ~np.isnan(p) & ~(np.isfinite(p) & (p >= 0))
        if bad.any():
            raise ValueError(
                f"write_sample(index={index}, powers): expected linear powers >= 0 or NaN, "
                f"got {float(p[bad][0])!r} at beam {int(np.flatnonzero(bad)[0])}"
            )
        ue = _check_latlon(ue_latlon_deg, f"write_sample(index={index}, ue_latlon_deg)")
        files: dict[str, bytes] = {}
        rel = self.relative_paths(index)
        files[rel["unit1_rgb"][2:]] = self._encode_image(image, index)
        files[rel["unit1_pwr_60ghz"][2:]] = _powers_text(p).encode()
        files[rel["unit2_loc"][2:]] = _gps_text(ue).encode()
        sidecar_names: list[str] = []
        if sidecars is not None:
            if not isinstance(sidecars, Mapping):
                raise ValueError(
                    f"write_sample(index={index}, sidecars): expected a dict of file name -> "
                    f"content, got {type(sidecars).__name__}"
                )
            for fname, value in sidecars.items():
                data = self._encode_sidecar(fname, value, index)
                sidecar_names.append(fname)
                files[f"{GROUND_TRUTH_DIR}/sample_{index}/{fname}"] = data
        beam = int(best_beam(p[None, :])[0])
        record = {
            "index": str(index),
            **rel,
            "unit1_beam": "" if beam == MISSING_BEAM else str(beam + 1),
            "unit1_max_pwr": "" if beam == MISSING_BEAM else repr(float(p[beam])),
            "time_stamp": time_stamp,
            "seq_index": str(int(seq_index)),
        }
        return EncodedSample(index, files, tuple(sidecar_names), record)


class DeepSenseWriter(SampleEncoder):
    """Writes samples of one scenario in the DeepSense 6G layout.

    Parameters
    ----------
    root : path-like
        Scenario folder (created). Reopening an existing folder resumes it; its ``site.json``
        and BS GPS file must then match.
    name : str
        Scenario name; the CSV is ``root/<name>.csv``.
    site : Site
        Site calibration, saved as ``root/site.json``; its L2 codebook fixes the number of beams
        and its camera the image size.
    bs_latlon_deg : array_like, shape (2,), optional
        BS GPS fix (latitude, longitude) [deg] to record in ``unit1/GPS_data/gps_location.txt``
        (e.g. a noisy fix); default the site's.
    jpeg_quality : int
        JPEG quality (1..95) of images given as arrays or PIL images.
    """

    def __init__(
        self,
        root: str | os.PathLike[str],
        name: str,
        site: Site,
        bs_latlon_deg: ArrayLike | None = None,
        jpeg_quality: int = 90,
    ) -> None:
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*", name):
            raise ValueError(
                f"DeepSenseWriter(name): expected a file-name-safe scenario name "
                f"(letters, digits, '_', '.', '-'), got {name!r}"
            )
        super().__init__(site, jpeg_quality)
        self.root = Path(os.path.abspath(root))
        self.name = name
        self.bs_latlon_deg = _check_latlon(
            site.bs_latlon_deg if bs_latlon_deg is None else bs_latlon_deg,
            "DeepSenseWriter(bs_latlon_deg)",
        )
        self.root.mkdir(parents=True, exist_ok=True)
        self._write_static_files()

    # --- paths ----------------------------------------------------------------------------------

    @property
    def csv_path(self) -> Path:
        """``root/<name>.csv``."""
        return self.root / f"{self.name}.csv"

    def record_path(self, index: int) -> Path:
        """Record file of sample ``index``; it exists iff the sample is finished."""
        return self.root / RECORDS_DIR / f"sample_{index}.json"

    def sidecar_dir(self, index: int) -> Path:
        """Ground-truth sidecar folder of sample ``index``."""
        return self.root / GROUND_TRUTH_DIR / f"sample_{index}"

    # --- static files ---------------------------------------------------------------------------

    def _write_static_files(self) -> None:
        site_path = self.root / SITE_FILE_NAME
        if site_path.is_file():
            existing = load_site(site_path)
            if existing != self.site:
                raise ValueError(
                    f"{site_path}: the folder was written with another site ({existing!r}); "
                    f"expected {self.site!r}. Use a new folder or the same site."
                )
        else:
            save_site(self.site, site_path)
        gps_path = self.root / BS_GPS_FILE
        text = _gps_text(self.bs_latlon_deg)
        if gps_path.is_file():
            old = read_text(gps_path, "BS GPS file")
            if old != text:
                raise ValueError(
                    f"{gps_path}: the folder was written with another BS GPS fix "
                    f"({old.split()}); expected {text.split()}"
                )
        else:
            with atomic_write(gps_path) as f:
                f.write(text)

    # --- samples --------------------------------------------------------------------------------

    def write_sample(self, *args: Any, **kwargs: Any) -> dict[str, str]:
        """Write every file of one sample, then its record.

        Takes the arguments of :meth:`SampleEncoder.encode_sample`: everything is validated and
        encoded in memory first, then written by :meth:`write_encoded`.

        Returns
        -------
        dict
            The sample's CSV row, column -> cell text.
        """
        return self.write_encoded(self.encode_sample(*args, **kwargs))

    def write_encoded(self, sample: EncodedSample) -> dict[str, str]:
        """Write an encoded sample: each file atomically, its record last.

        Rewriting a sample first removes its record (so a failed rewrite leaves it unfinished) and
        any sidecar files not in the new sample.

        Returns
        -------
        dict
            The sample's CSV row, column -> cell text.
        """
        index, files, sidecar_names, record = (
            sample.index,
            sample.files,
            sample.sidecar_names,
            sample.record,
        )
        record_text = json.dumps(record, indent=1) + "\n"
        self.record_path(index).unlink(missing_ok=True)
        gt = self.sidecar_dir(index)
        if gt.is_dir():
            for old in gt.iterdir():
                if old.is_file() and old.name not in sidecar_names:
                    old.unlink(missing_ok=True)
        for relpath, data in files.items():
            with atomic_write(self.root / relpath, "wb") as f:
                f.write(data)
        with atomic_write(self.record_path(index)) as f:
            f.write(record_text)
        return record

    def remove_stale_temporaries(self) -> int:
        """Remove the temporary files that writers killed mid-write left in the folder
        (:func:`meshtwin._io.remove_stale_temporaries`); call it only when no other process
        writes into the folder (``generate_scenario`` does, before its tasks start).

        Returns
        -------
        int
            The number of files removed.
        """
        return remove_stale_temporaries(self.root)

    def is_done(self, index: int) -> bool:
        """True iff sample ``index`` was written completely (its record exists)."""
        return self.record_path(int(index)).is_file()

    def done_indices(self) -> list[int]:
        """Indices of the finished samples, ascending."""
        folder = self.root / RECORDS_DIR
        if not folder.is_dir():
            return []
        out = []
        for p in folder.glob("sample_*.json"):
            m = re.fullmatch(r"sample_(\d+)\.json", p.name)
            if m:
                out.append(int(m.group(1)))
        return sorted(out)

    def _read_record(self, index: int) -> dict[str, str]:
        path = self.record_path(index)
        record = read_json(path, "sample record")
        if not isinstance(record, dict) or set(record) != set(CSV_COLUMNS):
            got = sorted(record) if isinstance(record, dict) else type(record).__name__
            raise ValueError(f"{path}: expected a record with keys {list(CSV_COLUMNS)}, got {got}")
        if record["index"] != str(index):
            raise ValueError(f"{path}: expected index {index}, got {record['index']!r}")
        return record

    def finalize(self) -> Path:
        """Rebuild ``root/<name>.csv`` from the records of the finished samples (atomically).

        Returns
        -------
        Path
            The CSV's path.
        """
        records = [self._read_record(i) for i in self.done_indices()]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        for rec in records:
            w.writerow([rec[c] for c in CSV_COLUMNS])
        with atomic_write(self.csv_path) as f:
            f.write(buf.getvalue())
        return self.csv_path
