"""Inputs of the fidelity ladder (:mod:`meshtwin.benchmark.fidelity`): its settings, the
synthetic dataset, the scenario file it was generated from (checked against it), the choice of
samples and their ground-truth conditions.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.conditions import CONDITIONS, conditions_of

__all__ = [
    "CONDITIONS",
    "FidelityError",
    "FidelitySettings",
    "benchmark_test_rows",
    "choose_rows",
    "open_synthetic_dataset",
    "sample_conditions",
    "scenario_for_dataset",
]


class FidelityError(ValueError):
    """Bad input of the fidelity ladder (the one-line message says what and where)."""


@dataclasses.dataclass(frozen=True)
class FidelitySettings:
    """What the ladder evaluates and with which solver settings.

    Attributes
    ----------
    samples : int or None
        Samples N of the dataset evaluated by every row (1 .. dataset size), a seeded, evenly
        spread choice (:func:`choose_rows`); None with ``dataset_rows``.
    max_depth : int
        Mesh-mode interactions per path (the benchmark's ``mesh_max_depth``; also ``true_world``).
    samples_per_src : int
        Mesh-mode rays per source (the benchmark's ``mesh_samples_per_src``; also ``true_world``).
    seed : int
        Seed of the sample choice and base seed of the noisy perception.
    noise : str
        Noise preset of the ``noisy_mild`` row.
    rows : tuple of str or None
        Rows to evaluate, in ladder order; None: every registered row.
    subcarriers : int or None
        Frequencies the twin rows' mesh mode averages beam powers over (as the receiver
        measures); None: the benchmark's default (32, the default scenarios' wideband
        receiver); 1 for a narrowband dataset such as the harsh set's.
    dataset_rows : tuple of int or None
        Evaluate exactly these dataset rows (0-based; e.g. a benchmark run's test split,
        :func:`benchmark_test_rows`) instead of ``samples`` chosen ones.
    """

    samples: int | None = None
    max_depth: int = 2
    samples_per_src: int = 50_000
    seed: int = 0
    noise: str = "mild"
    rows: tuple[str, ...] | None = None
    subcarriers: int | None = None
    dataset_rows: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.samples is None and self.dataset_rows is None:
            raise FidelityError("give the number of samples (--samples) or the dataset rows")
        if self.samples is not None and self.dataset_rows is not None:
            raise FidelityError("give the number of samples or the dataset rows, not both")
        if self.dataset_rows is not None and len(self.dataset_rows) == 0:
            raise FidelityError("dataset_rows: expected at least one row")
        for key, lo, hi in (("max_depth", 0, 6), ("samples_per_src", 1, 10_000_000)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                raise FidelityError(f"{key}: expected an integer in [{lo}, {hi}], got {v!r}")


def open_synthetic_dataset(data_dir: str | Path):
    """Read a dataset folder written by ``meshtwin synth`` and its ``summary.json``.

    Returns
    -------
    (Dataset, dict)

    Raises
    ------
    FidelityError
        Missing folder, not a synthetic dataset (no ``summary.json``, ``site.json`` or
        ground-truth sidecars), or an unreadable folder.
    """
    from meshtwin.data import read_scenario

    root = Path(data_dir)
    if not root.is_dir():
        raise FidelityError(f"dataset folder {str(root)!r} does not exist")
    summary_path = root / "summary.json"
    if not summary_path.is_file() or not (root / "site.json").is_file():
        raise FidelityError(
            f"{root}: not a synthetic dataset (no summary.json or site.json; the fidelity ladder "
            "needs a folder written by `meshtwin synth`)"
        )
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
        ds = read_scenario(root)
    except (OSError, ValueError) as err:
        raise FidelityError(f"{root}: cannot be read: {err}") from None
    if not isinstance(summary, dict) or "scenario" not in summary:
        raise FidelityError(f"{summary_path}: not a `meshtwin synth` summary (no 'scenario')")
    if len(ds) == 0 or any(p is None for p in ds.sidecar_paths):
        raise FidelityError(f"{root}: not a synthetic dataset (samples without ground truth)")
    return ds, summary


def choose_rows(num_rows: int, n: int, seed: int) -> NDArray:
    """A fixed, seeded, evenly spread choice of ``n`` of ``num_rows`` dataset rows: one row drawn
    at random from each of ``n`` consecutive, (nearly) equal blocks.

    Returns
    -------
    ndarray of int, shape (n,)
        Sorted dataset rows (0-based).

    Examples
    --------
    >>> choose_rows(10, 10, 0).tolist()
    [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    >>> len(set(choose_rows(100, 5, 3).tolist()))
    5
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise FidelityError(f"--samples: expected a positive integer, got {n!r}")
    if n > num_rows:
        raise FidelityError(f"--samples {n}: the dataset has only {num_rows} samples")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 71]))
    return np.array([int(rng.choice(b)) for b in np.array_split(np.arange(num_rows), n)])


def benchmark_test_rows(results_file: str | Path, scenario: str, num_rows: int) -> NDArray:
    """The test rows of one scenario in a benchmark run (``results.json``'s
    ``scenarios[scenario]["test_rows"]``), to run the ladder on the samples the benchmark scored.

    Parameters
    ----------
    results_file : path-like
        A benchmark run's ``results.json``.
    scenario : str
        The dataset's scenario name (``"synth33"``).
    num_rows : int
        The dataset's number of samples (every test row must lie below it).

    Returns
    -------
    ndarray of int, shape (n,)
        Sorted dataset rows (0-based).

    Raises
    ------
    FidelityError
        Unreadable file, no such scenario in the run, a run that did not record its test rows
        (written before they were recorded), or rows outside the dataset (another dataset).
    """
    path = Path(results_file)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise FidelityError(f"--test-split {path}: cannot be read: {err}") from None
    scenarios = record.get("scenarios") if isinstance(record, dict) else None
    if not isinstance(scenarios, dict):
        raise FidelityError(f"--test-split {path}: not a benchmark results.json (no 'scenarios')")
    if scenario not in scenarios:
        raise FidelityError(
            f"--test-split {path}: the run has no scenario {scenario!r} "
            f"(it has {', '.join(sorted(scenarios))})"
        )
    rows = scenarios[scenario].get("test_rows")
    if not isinstance(rows, list) or not rows:
        raise FidelityError(
            f"--test-split {path}: scenarios[{scenario!r}] has no test_rows (a run written "
            "before the benchmark recorded its split; rerun it)"
        )
    out = np.array(sorted(int(r) for r in rows), dtype=np.int64)
    if out[0] < 0 or out[-1] >= num_rows:
        raise FidelityError(
            f"--test-split {path}: test rows run up to {int(out[-1])}, the dataset has "
            f"{num_rows} samples (the run was on another dataset)"
        )
    return out


def _first_difference(a, b, key: str = "") -> str | None:
    """Dotted key of the first difference between two JSON-like values (None when equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{key}.{k}" if key else k)
            if d:
                return d
        return None
    return None if a == b else key


def _dotted(d, key: str):
    for k in key.split("."):
        d = d.get(k) if isinstance(d, dict) else None
    return d


def scenario_for_dataset(path: str | Path, ds, summary: dict):
    """The scenario file a dataset was generated from, sized like the dataset.

    The dataset's image size (``site.json``) and a ``num_samples`` covering its largest sample
    index are applied (passes and placements do not depend on ``num_samples`` beyond its end, so
    each index maps to the same sample). The name must be ``summary.json``'s and the site it
    implies must be ``site.json`` (codebook, BS pose, camera, array).

    Raises
    ------
    FidelityError
        Missing or malformed file, or a scenario that does not match the dataset.
    """
    from meshtwin.synth.scenario import ScenarioError, load_scenario
    from meshtwin.synth.site_file import site_for

    try:
        s = load_scenario(path)
    except (FileNotFoundError, ScenarioError) as err:
        raise FidelityError(str(err)) from None
    if s.name != summary["scenario"]:
        raise FidelityError(
            f"scenario file {str(path)!r} is scenario {s.name!r}, but {ds.root} holds "
            f"{summary['scenario']!r} (summary.json): give the file the data were generated from"
        )
    site = ds.site
    s = s.with_overrides(
        num_samples=int(ds.index.max()),
        image_width_px=site.image_width_px,
        image_height_px=site.image_height_px,
    )
    mine, theirs = site_for(s).to_dict(), site.to_dict()
    mine.pop("format", None)
    theirs.pop("format", None)
    diff = _first_difference(mine, theirs)
    if diff:
        raise FidelityError(
            f"scenario file {str(path)!r} does not match {ds.root}: its site has {diff} = "
            f"{_dotted(mine, diff)!r}, site.json {_dotted(theirs, diff)!r}"
        )
    return s


def sample_conditions(ds, sidecars: dict, rows: NDArray) -> dict[str, NDArray]:
    """Ground-truth conditions of each chosen sample (see the module docstring).

    Returns
    -------
    dict
        ``ue_azimuth_deg`` (n,) [deg] and a bool array (n,) per key of :data:`CONDITIONS`.
    """
    return conditions_of(
        ds.site,
        np.array([sidecars[int(r)]["ue_position_m"] for r in rows], dtype=float),
        np.array([bool(sidecars[int(r)]["los_blocked"]) for r in rows]),
    )
