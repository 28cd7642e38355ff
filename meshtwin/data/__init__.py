"""Data on disk: the site file, the DeepSense 6G reader and writer, and the sample type.

* :mod:`meshtwin.data.site`: :class:`Site` and its JSON file (:func:`load_site`, :func:`save_site`).
* :mod:`meshtwin.data.samples`: :class:`Dataset` (vectorised samples) and :class:`Sample`.
* :mod:`meshtwin.data.deepsense`: :func:`read_scenario`, :func:`read_challenge_csv`,
  :func:`read_dataset`.
* :mod:`meshtwin.data.writer`: :class:`DeepSenseWriter` (resumable, same layout).

Beams are 1-based in the files and 0-based everywhere else; the conversion happens here only.
"""

from meshtwin.data.deepsense import read_challenge_csv, read_dataset, read_scenario
from meshtwin.data.samples import Dataset, Sample
from meshtwin.data.site import SITE_FORMAT, Site, load_site, save_site, site_from_dict
from meshtwin.data.writer import CSV_COLUMNS, DeepSenseWriter

__all__ = [
    "CSV_COLUMNS",
    "SITE_FORMAT",
    "Dataset",
    "DeepSenseWriter",
    "Sample",
    "Site",
    "load_site",
    "read_challenge_csv",
    "read_dataset",
    "read_scenario",
    "save_site",
    "site_from_dict",
]
