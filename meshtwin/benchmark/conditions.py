"""Conditions of each test sample of a synthetic benchmark, from its ground-truth sidecars: line of
sight or blocked, UE in or out of the camera's view, UE beyond the codebook's steering span.

``in_view`` uses the UE's true azimuth against half the camera's horizontal field of view;
``beyond_coverage`` its true azimuth against the regular L2 beams' span ``site.l2_span_deg``.
"""

from __future__ import annotations

import json

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CONDITIONS",
    "conditions_of",
    "dataset_conditions",
    "noiseless_powers",
    "sample_conditions",
]

#: The condition names, as in ``results.json["dba_by_condition"]``.
CONDITIONS = ("los", "blocked", "in_view", "out_of_view", "beyond_coverage")


def _sidecar(ds, row: int) -> dict:
    p = ds.sidecar_paths[row]
    if p is None:
        raise ValueError(
            f"{ds.root}: row {row} has no ground-truth sidecar (not a synthetic dataset)"
        )
    return json.loads((p / "sample.json").read_text(encoding="utf-8"))


def conditions_of(site, ue_position_m: NDArray, los_blocked: NDArray) -> dict[str, NDArray]:
    """The condition masks of samples from their true UE positions and blockage (the one rule).

    Parameters
    ----------
    site : Site
        BS pose, camera field of view (``hfov_deg``) and steering span (``l2_span_deg``).
    ue_position_m : array_like, shape (n, 3)
        True UE antenna positions, ENU [m].
    los_blocked : array_like of bool, shape (n,)

    Returns
    -------
    dict
        ``ue_azimuth_deg`` (n,) [deg] and a bool array (n,) per key of :data:`CONDITIONS`.
    """
    az = site.bs.azimuth_deg(np.asarray(ue_position_m, dtype=np.float64).reshape(-1, 3))
    blocked = np.asarray(los_blocked, dtype=bool)
    in_view = np.abs(az) <= site.hfov_deg / 2.0
    lo, hi = site.l2_span_deg
    return {
        "ue_azimuth_deg": az,
        "los": ~blocked,
        "blocked": blocked,
        "in_view": in_view,
        "out_of_view": ~in_view,
        "beyond_coverage": (az < lo) | (az > hi),
    }


def dataset_conditions(ds, rows) -> dict[str, NDArray]:
    """:func:`conditions_of` for rows of a synthetic dataset, from their sidecars."""
    sides = [_sidecar(ds, int(r)) for r in rows]
    return conditions_of(
        ds.site,
        np.array([s["ue_position_m"] for s in sides], dtype=np.float64),
        np.array([bool(s["los_blocked"]) for s in sides]),
    )


def sample_conditions(data) -> dict[str, NDArray] | None:
    """Boolean masks (num_test,) per condition over ``data.test_keys``; None for real data.

    Parameters
    ----------
    data : BenchmarkData
    """
    masks = {c: [] for c in CONDITIONS}
    for s in data.scenarios:
        rows = [r for name, r in data.test_keys if name == s.name]
        if any(s.ds.sidecar_paths[r] is None for r in rows):
            return None
        cond = dataset_conditions(s.ds, rows)
        for c in CONDITIONS:
            masks[c].append(cond[c])
    return {c: np.concatenate(m) if m else np.zeros(0, bool) for c, m in masks.items()}


def noiseless_powers(ds, row: int) -> NDArray:
    """The true world's noise-free beam powers (64,) [mW] of one synthetic sample."""
    return np.asarray(_sidecar(ds, row)["noiseless_powers_mw"], dtype=np.float64)
