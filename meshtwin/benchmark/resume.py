"""Resuming an interrupted benchmark run: its finished stages kept in ``OUT/stages/``.

A full benchmark run takes hours (``docs/scaling.md``). The data stage has always resumed (the
generator skips finished samples); this module keeps the other two stages: the twin stage (every
twin, built and simulated) and each method's rankings, written as soon as they are done. A rerun
with the same run folder loads what it finds instead of recomputing it.

A kept stage is used only where it is certain to be what the run would compute again. Its file
name carries a digest (:func:`run_digest`) of

- every setting of :class:`~meshtwin.benchmark.protocol.BenchmarkConfig` except where the tasks
  run (workers, scheduler, gather: the results do not depend on it), the method list, the
  ``resume`` switch and, for the twin stage, the seeds;
- the data: each scenario folder's ``fingerprint.json``, the test and calibration samples and the
  bytes of their measured powers;
- the code: the bytes of every ``.py`` file of the ``meshtwin`` package and the versions of the
  numerical packages below it (:data:`DEPENDENCIES`), read when the run starts.

Any change gives another digest, so the kept file is ignored (and replaced when the stage is
written again). A kept file that cannot be read (truncated by a killed run, another format) is
ignored with a log line. Files are written to a temporary name, then renamed, so a run killed
while writing leaves no half-written stage. The results of a resumed run equal those of an
uninterrupted one; its ``timings_s`` are those measured when each stage ran, and
``results.json["resumed_stages"]`` lists the stages it loaded.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pickle
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

__all__ = [
    "DEPENDENCIES",
    "STAGE_DIR",
    "STAGE_FORMAT",
    "StageStore",
    "code_digest",
    "run_digest",
]

#: Folder of the run folder that holds the kept stages.
STAGE_DIR = "stages"

#: Format tag inside each kept stage file.
STAGE_FORMAT = "meshtwin-benchmark-stage/1"

#: Distributions whose versions enter the digest (a missing one enters as ``"absent"``).
DEPENDENCIES = ("numpy", "scipy", "sionna-rt", "mitsuba", "drjit", "torch", "open3d", "trimesh")

#: Settings that do not change a stage's result: where its tasks run, which methods run, and
#: whether kept stages are loaded.
_NEUTRAL_FIELDS = ("workers", "scheduler", "gather", "methods", "resume")


def code_digest(package_root: str | os.PathLike[str] | None = None) -> str:
    """SHA-256 (hex) of the package's source and its numerical dependencies' versions.

    Parameters
    ----------
    package_root : path-like, optional
        Folder of the ``meshtwin`` package (default: the imported one).
    """
    root = Path(package_root) if package_root else Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    for dist in DEPENDENCIES:
        try:
            version = metadata.version(dist)
        except metadata.PackageNotFoundError:
            version = "absent"
        h.update(f"{dist}={version}\0".encode())
    return h.hexdigest()


def run_digest(cfg, data, *, with_seeds: bool, code: str | None = None) -> str:
    """SHA-256 (hex) naming what a stage of this run computes (see the module docstring).

    Parameters
    ----------
    cfg : BenchmarkConfig
    data : BenchmarkData
    with_seeds : bool
        Include ``cfg.seeds`` (the method stages; the twin stage does not depend on it).
    code : str, optional
        :func:`code_digest` taken when the run started (default: taken now). A run takes hours:
        sources edited meanwhile are not what its imported code computes with, so the runner
        takes the digest once, at its start.
    """
    settings = dataclasses.asdict(cfg)
    for name in _NEUTRAL_FIELDS + (() if with_seeds else ("seeds",)):
        settings.pop(name, None)
    h = hashlib.sha256()
    h.update(json.dumps(settings, sort_keys=True, default=str).encode())
    for s in data.scenarios:
        fp = Path(s.ds.root) / "fingerprint.json"
        h.update(s.name.encode() + b"\0")
        h.update(fp.read_bytes() if fp.is_file() else b"no fingerprint")
    h.update(json.dumps([list(k) for k in data.test_keys + data.cal_keys]).encode())
    h.update(data.powers_test.tobytes() + data.powers_cal.tobytes())
    h.update((code or code_digest()).encode())
    return h.hexdigest()


@dataclasses.dataclass(frozen=True)
class StageStore:
    """The kept stages of one run folder.

    Attributes
    ----------
    root : Path
        ``OUT/stages``.
    enabled : bool
        False: nothing is loaded (every stage is recomputed) but finished stages are still kept.
    log : callable
        Receives a line for each stage loaded, and for each kept file that is ignored.
    """

    root: Path
    enabled: bool = True
    log: Callable[[str], None] = print

    def _path(self, name: str, digest: str) -> Path:
        return self.root / f"{name}.{digest[:20]}.pkl"

    def load(self, name: str, digest: str):
        """The kept value of stage ``name`` computed under ``digest``, or None."""
        path = self._path(name, digest)
        if not self.enabled or not path.is_file():
            return None
        try:
            with path.open("rb") as f:
                kept = pickle.load(f)
        except Exception as err:  # any unreadable file is recomputed, never fatal
            self.log(f"stages: {path.name} unreadable ({type(err).__name__}); recomputing {name}")
            return None
        if (
            not isinstance(kept, dict)
            or kept.get("format") != STAGE_FORMAT
            or kept.get("digest") != digest
        ):
            self.log(f"stages: {path.name} holds another run's stage; recomputing {name}")
            return None
        self.log(f"stages: {name} loaded from {path}")
        return kept["value"]

    def load_or_run(self, name: str, digest: str, compute: Callable[[], object]):
        """Stage ``name``: its kept value, or ``compute()`` run and kept.

        Returns (value, loaded): ``loaded`` is True where the kept value was used.
        """
        kept = self.load(name, digest)
        if kept is not None:
            return kept, True
        value = compute()
        self.save(name, digest, value)
        return value, False

    def save(self, name: str, digest: str, value) -> Path | None:
        """Keep ``value`` as stage ``name`` (atomically; older versions of the stage removed).

        Returns the file, or None where ``value`` cannot be kept (logged; the run goes on).
        """
        self.root.mkdir(parents=True, exist_ok=True)
        path = self._path(name, digest)
        tmp = path.with_name(path.name + ".tmp")
        try:
            with tmp.open("wb") as f:
                pickle.dump(
                    {"format": STAGE_FORMAT, "digest": digest, "value": value},
                    f,
                    protocol=pickle.HIGHEST_PROTOCOL,
                )
            os.replace(tmp, path)
        except (pickle.PicklingError, TypeError, AttributeError, OSError) as err:
            tmp.unlink(missing_ok=True)
            self.log(f"stages: {name} not kept ({type(err).__name__}: {err})")
            return None
        for old in self.root.glob(f"{name}.*.pkl"):
            if old != path:
                old.unlink(missing_ok=True)
        return path
