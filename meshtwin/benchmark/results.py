"""``results.json``: the :class:`Results` of a benchmark run, written atomically and validated.

Shape (extra keys are kept and allowed)::

    {"scenarios": {name: {"seen": bool, "n_test": int, "test_rows": [row, ...]}},
     "dba": {method: {scenario: x, "overall": x}}, "dba_std": {...},
     "l1_accuracy": {method: {"top1": x, "top2": x}}, "l1_accuracy_std": {...},
     "l2_power_loss_db": {method: {scenario: {"p50": [t1, t2, t3], "p95": [t1, t2, t3]}}},
     "l2_topk_accuracy": {method: {"top1": x, "top2": x, "top3": x}},
     "method_seconds_per_test_sample": {method: s}, "timings_s": {stage: s},
     "config": {...}, "calibration": {scenario: n}, "fallbacks": {kind: n}}

DBA and accuracies lie in [0, 1], power losses [dB] are >= 0, method keys are registered
methods (:func:`meshtwin.benchmark.methods.method_names`).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from meshtwin._io import atomic_write
from meshtwin.benchmark.methods import method_names

__all__ = ["Results", "validate_results"]


def _check_unit_interval(table: str, method: str, vals) -> None:
    if any(not 0.0 <= x <= 1.0 for x in vals):
        raise ValueError(f"results.{table}[{method!r}]: values outside [0, 1]")


def _check_losses(method: str, cell: dict, names: set) -> None:
    if set(cell) != names:
        raise ValueError(f"results.l2_power_loss_db[{method!r}]: keys {sorted(cell)}")
    vals = []
    for sc, q in cell.items():
        if set(q) != {"p50", "p95"} or any(len(q[p]) != 3 for p in q):
            raise ValueError(f"results.l2_power_loss_db[{method!r}][{sc!r}]: shape")
        vals += [x for p in q.values() for x in p]
    if any(not x >= 0 for x in vals):
        raise ValueError(f"results.l2_power_loss_db[{method!r}]: negative loss")


def validate_results(results: dict) -> None:
    """Check that a results dict has the documented shape (module docstring); raise ValueError
    naming what is wrong."""
    if not isinstance(results, dict):
        raise ValueError(f"results: expected a JSON object, got {type(results).__name__}")
    for key in ("scenarios", "dba", "l1_accuracy", "l2_power_loss_db"):
        if key not in results:
            raise ValueError(f"results: missing key {key!r}")
    names = set(results["scenarios"])
    for name, v in results["scenarios"].items():
        if not isinstance(v.get("seen"), bool) or not isinstance(v.get("n_test"), int):
            raise ValueError(f"results.scenarios[{name!r}]: expected seen (bool), n_test (int)")
    known = set(method_names())
    for table in ("dba", "l1_accuracy", "l2_power_loss_db"):
        for method, cell in results[table].items():
            if method not in known:
                raise ValueError(f"results.{table}: unknown method {method!r}")
            if table == "dba":
                if set(cell) != names | {"overall"}:
                    raise ValueError(f"results.dba[{method!r}]: keys {sorted(cell)}")
                _check_unit_interval(table, method, cell.values())
            elif table == "l1_accuracy":
                if set(cell) != {"top1", "top2"}:
                    raise ValueError(f"results.l1_accuracy[{method!r}]: keys {sorted(cell)}")
                _check_unit_interval(table, method, cell.values())
            else:
                _check_losses(method, cell, names)


@dataclasses.dataclass(frozen=True)
class Results:
    """A benchmark run's scores and provenance (the content of ``results.json``).

    Attributes
    ----------
    scenarios : dict
        ``{name: {"seen": bool, "n_test": int, "test_rows": [int, ...]}}`` (``test_rows``: the
        scored dataset rows, 0-based; absent in runs before it was recorded).
    dba, dba_std, l1_accuracy, l1_accuracy_std, l2_power_loss_db, l2_topk_accuracy : dict
        ``{method: cell}`` (see the module docstring).
    method_seconds_per_test_sample : dict
    timings_s : dict
        Wall time per stage and ``total`` [s].
    config : dict
        The :class:`~meshtwin.benchmark.protocol.BenchmarkConfig` as a dict.
    calibration : dict
        Calibration samples per scenario.
    fallbacks : dict
        Mesh-mode fallbacks to the point profile (``ue_inside_mesh``, ``no_paths``).
    extra : dict
        Any further keys (kept through a read and write).
    """

    scenarios: dict
    dba: dict
    l1_accuracy: dict
    l2_power_loss_db: dict
    dba_std: dict = dataclasses.field(default_factory=dict)
    l1_accuracy_std: dict = dataclasses.field(default_factory=dict)
    l2_topk_accuracy: dict = dataclasses.field(default_factory=dict)
    method_seconds_per_test_sample: dict = dataclasses.field(default_factory=dict)
    timings_s: dict = dataclasses.field(default_factory=dict)
    config: dict = dataclasses.field(default_factory=dict)
    calibration: dict = dataclasses.field(default_factory=dict)
    fallbacks: dict = dataclasses.field(default_factory=dict)
    extra: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        validate_results(self.to_dict())

    def to_dict(self) -> dict:
        """The JSON object (``extra`` merged in at the top level)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        return {**d, **self.extra}

    @classmethod
    def from_dict(cls, d: dict) -> Results:
        """Build from a JSON object (validated; unknown keys go to ``extra``)."""
        validate_results(d)
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        return cls(
            **{k: v for k, v in d.items() if k in names},
            extra={k: v for k, v in d.items() if k not in names},
        )

    def write(self, path: str | Path) -> Path:
        """Write ``results.json`` atomically (temporary file, then rename)."""
        path = Path(path)
        with atomic_write(path) as f:
            json.dump(self.to_dict(), f, indent=1)
        return path

    @classmethod
    def read(cls, path: str | Path) -> Results:
        """Read and validate a ``results.json`` (ValueError naming the file otherwise)."""
        path = Path(path)
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: cannot be read as results.json: {err}") from None
        try:
            return cls.from_dict(d)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
