"""Conditions of each test sample of a synthetic benchmark, from its ground-truth sidecars: line of
sight or blocked, UE in or out of the camera's view, UE beyond the codebook's steering span.

``in_view`` uses the UE's true azimuth against half the camera's horizontal field of view;
``beyond_coverage`` its true azimuth against the regular L2 beams' span ``site.l2_span_deg``.
"""

from __future__ import annotations

import json

import numpy as np
from numpy.typing import NDArray

__all__ = ["CONDITIONS", "noiseless_powers", "sample_conditions"]

#: The condition names, as in ``results.json["dba_by_condition"]``.
CONDITIONS = ("los", "blocked", "in_view", "out_of_view", "beyond_coverage")


def _sidecar(ds, row: int) -> dict:
    p = ds.sidecar_paths[row]
    if p is None:
        raise ValueError("conditions need a synthetic dataset (ground-truth sidecars)")
    return json.loads((p / "sample.json").read_text(encoding="utf-8"))


def sample_conditions(data) -> dict[str, NDArray] | None:
    """Boolean masks (num_test,) per condition over ``data.test_keys``; None for real data.

    Parameters
    ----------
    data : BenchmarkData
    """
    blocked, az = [], []
    for name, row in data.test_keys:
        ds = data.dataset(name)
        if ds.sidecar_paths[row] is None:
            return None
        side = _sidecar(ds, row)
        blocked.append(bool(side["los_blocked"]))
        az.append(float(ds.site.bs.azimuth_deg(np.asarray(side["ue_position_m"])[None])[0]))
    blocked_a, az_a = np.array(blocked), np.array(az)
    site = data.scenarios[0].ds.site
    in_view = np.abs(az_a) <= site.hfov_deg / 2.0
    lo, hi = site.l2_span_deg
    return {
        "los": ~blocked_a,
        "blocked": blocked_a,
        "in_view": in_view,
        "out_of_view": ~in_view,
        "beyond_coverage": (az_a < lo) | (az_a > hi),
    }


def noiseless_powers(ds, row: int) -> NDArray:
    """The true world's noise-free beam powers (64,) [mW] of one synthetic sample."""
    return np.asarray(_sidecar(ds, row)["noiseless_powers_mw"], dtype=np.float64)
