"""The fingerprint of a generated scenario folder: a safe resume.

:func:`meshtwin.synth.generate.generate_scenario` resumes a folder by skipping the samples already
written, which is right only if they were generated from the same scenario. The folder therefore
records every setting that shapes its samples in ``fingerprint.json`` (written atomically beside
``site.json``): the whole scenario (name, seed, ``num_samples``, image size, BS, world, traffic,
UE and radio settings) except its free-text ``description`` and the path it was read from.
:func:`check_folder` compares it with the scenario of a new run before any work and refuses
another one on one line naming the settings that differ; it also refuses a folder that holds
another dataset's CSV (a scenario folder holds exactly one).

A folder written before fingerprints existed (``site.json`` but no ``fingerprint.json``) is
accepted, as before, and gets the fingerprint of the run that resumes it.

Keys added to the scenario schema later (:data:`ADDED_KEYS`: the vehicle sizes, the street
angle, the UE antenna's mount; :data:`ADDED_SECTIONS`: the deployment errors) are recorded
only where they differ from the value that reproduces the generator before them: a folder
generated before them still resumes under the same settings, and one generated under other
settings of them is refused like any other.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from meshtwin._io import atomic_write, read_json
from meshtwin.synth.deployment import DeploymentErrors
from meshtwin.synth.scenario import Scenario

__all__ = ["FINGERPRINT_FILE", "FINGERPRINT_FORMAT", "check_folder", "fingerprint", "record"]

#: Name of the fingerprint file in a generated scenario folder.
FINGERPRINT_FILE = "fingerprint.json"
#: Its ``format`` value.
FINGERPRINT_FORMAT = "meshtwin-synth-fingerprint/1"

#: Scenario fields that do not shape the samples.
_IGNORED = ("description", "source")

#: At most this many differing settings are named in the error.
_MAX_NAMED = 4

#: Scenario keys added after fingerprints existed, (section, key) -> the value (as JSON) that
#: reproduces the earlier generator bit for bit; at that value the key is left out.
ADDED_KEYS: dict[tuple[str, str], Any] = {
    ("traffic", "vehicle_sizes"): "fixed",
    ("world", "street_angle_deg"): 90.0,
    ("ue", "antenna_above_roof_m"): None,
    ("ue", "antenna_offset_m"): [0.0, 0.0],
}


#: Scenario sections added after fingerprints existed -> the value (as JSON) that reproduces
#: the earlier generator bit for bit (``errors``: no deployment error); at that value the
#: section is left out.
ADDED_SECTIONS: dict[str, Any] = {
    "errors": json.loads(json.dumps(dataclasses.asdict(DeploymentErrors()))),
}


def fingerprint(scenario: Scenario) -> dict[str, Any]:
    """The settings of ``scenario`` that shape its samples, as plain JSON values.

    Returns
    -------
    dict
        ``dataclasses.asdict(scenario)`` without ``description`` and ``source``, tuples as lists,
        and without the :data:`ADDED_KEYS` at their earlier generator's values.
    """
    d = {k: v for k, v in dataclasses.asdict(scenario).items() if k not in _IGNORED}
    d = json.loads(json.dumps(d, sort_keys=True, default=str))
    for (section, key), legacy in ADDED_KEYS.items():
        if key in d.get(section, {}) and d[section][key] == legacy:
            del d[section][key]
    for section, legacy in ADDED_SECTIONS.items():
        if d.get(section) == legacy:
            del d[section]
    return d


def differences(recorded: Any, current: Any, key: str = "") -> list[tuple[str, Any, Any]]:
    """The dotted keys whose values differ between two fingerprints, in key order.

    Returns
    -------
    list of (key, recorded value, current value)
        A key missing on one side has the value None there.
    """
    if isinstance(recorded, dict) and isinstance(current, dict):
        out = []
        for k in sorted(set(recorded) | set(current)):
            sub = f"{key}.{k}" if key else k
            out += differences(recorded.get(k), current.get(k), sub)
        return out
    return [] if recorded == current else [(key, recorded, current)]


def _check_csvs(root: Path, scenario: Scenario) -> None:
    own = f"{scenario.name}.csv"
    others = sorted(p.name for p in root.glob("*.csv") if p.name != own)
    if others:
        raise ValueError(
            f"{root}: the folder holds another dataset's CSV ({', '.join(others)}), not "
            f"{own}; a scenario folder holds one CSV: use another --out folder"
        )


def check_folder(root: str | Path, scenario: Scenario) -> None:
    """Refuse to generate ``scenario`` into ``root`` if the folder holds another dataset.

    Nothing is written. A missing or empty folder, or one generated from the same scenario
    settings, passes.

    Parameters
    ----------
    root : path-like
        The scenario folder to generate into.
    scenario : Scenario

    Raises
    ------
    ValueError
        ``root`` holds another dataset's CSV, or its ``fingerprint.json`` records other
        settings (the message names them: the folder's value, then the scenario's), or the
        fingerprint file is unreadable.
    """
    root = Path(root)
    if not root.is_dir():
        return
    _check_csvs(root, scenario)
    path = root / FINGERPRINT_FILE
    if not path.exists():
        return
    d = read_json(path, "scenario fingerprint")
    if not isinstance(d, dict) or d.get("format") != FINGERPRINT_FORMAT:
        raise ValueError(f"{path}: expected a {FINGERPRINT_FORMAT!r} file")
    diff = differences(d.get("scenario"), fingerprint(scenario))
    if diff:
        named = ", ".join(f"{k} {old!r} (now {new!r})" for k, old, new in diff[:_MAX_NAMED])
        more = f" and {len(diff) - _MAX_NAMED} more" if len(diff) > _MAX_NAMED else ""
        raise ValueError(
            f"{path}: the folder was generated with other scenario settings: {named}{more}; "
            "resuming it would mix two datasets: use another --out folder, or the folder's "
            "settings"
        )


def record(root: str | Path, scenario: Scenario) -> Path:
    """Write ``root/fingerprint.json`` for ``scenario`` (atomically; unchanged if it holds it).

    Returns
    -------
    Path
        The fingerprint file.
    """
    path = Path(root) / FINGERPRINT_FILE
    d = {"format": FINGERPRINT_FORMAT, "scenario": fingerprint(scenario)}
    if path.is_file():
        try:
            if read_json(path) == d:
                return path
        except ValueError:
            pass
    with atomic_write(path) as f:
        json.dump(d, f, indent=1, sort_keys=True)
        f.write("\n")
    return path
