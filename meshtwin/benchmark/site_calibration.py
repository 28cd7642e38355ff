"""The benchmark's calibrated sites: each scenario's site calibrated on its own calibration
samples (:func:`meshtwin.sitecal.calibrate_site`), for the rows that may use calibration data.

The zero-shot rows (``gps_los*``, ``dt_point``, ``dt_mesh*``) see the nominal site file, what
an operator knows; the ``*_calsite`` rows (:mod:`meshtwin.benchmark.site_rows`) see the site
after ``meshtwin calibrate`` on at most :data:`SITE_CALIBRATION_SAMPLES` samples of the
scenario's calibration pool (never a test sample).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["SITE_CALIBRATION_SAMPLES", "calibrated_data", "site_calibration_rows"]

#: Samples a scenario's site is calibrated on: the budget of the calibration rows' target ("at
#: most 100 calibration samples per scenario"), and what ``meshtwin calibrate`` takes by
#: default.
SITE_CALIBRATION_SAMPLES = 100


def site_calibration_rows(calib_pool: NDArray, n: int = SITE_CALIBRATION_SAMPLES) -> NDArray:
    """The first ``n`` rows of a scenario's calibration pool, in time order: what an operator
    calibrating on the site's first minutes has (whole passes, so every sample's track has its
    earlier fixes)."""
    return np.sort(np.asarray(calib_pool, dtype=int))[: int(n)]


def calibrated_data(data, cfg, seed: int, log: Callable[[str], None] = print):
    """``data`` with each scenario's site replaced by its calibrated site.

    Parameters
    ----------
    data : BenchmarkData
    cfg : BenchmarkConfig
        The perception of the calibration (``cfg.perception``, ``cfg.noise``).
    seed : int
        Run seed of the perception.
    log : callable
        One line per scenario: the estimates, or why its site stays nominal (too few samples,
        no line of sight).

    Returns
    -------
    (BenchmarkData, dict)
        The data (``data`` itself where no scenario could be calibrated), and per scenario the
        calibration's ``to_dict()`` or ``{"error": reason}``.
    """
    from meshtwin.sitecal import CalibrationInputError, calibrate_site, calibrated_site

    scenarios, record = [], {}
    for s in data.scenarios:
        rows = site_calibration_rows(s.calib_pool)
        try:
            cal = calibrate_site(
                s.ds, rows, perception=cfg.perception, noise=cfg.noise, seed=int(seed)
            )
        except CalibrationInputError as err:
            log(f"site calibration: {s.name}: the nominal site kept ({err})")
            record[s.name] = {"error": str(err)}
            scenarios.append(s)
            continue
        record[s.name] = cal.to_dict()
        log(
            f"site calibration: {s.name} seed {seed}: heading {cal.heading_offset_deg:+.2f} deg, "
            f"lag {1000 * cal.gps_lag_s:+.0f} ms, camera yaw {cal.camera_yaw_deg:+.2f} deg, "
            f"pitch {cal.camera_pitch_deg:+.2f} deg ({len(rows)} samples)"
        )
        site = calibrated_site(s.ds.site, cal)
        scenarios.append(dataclasses.replace(s, ds=dataclasses.replace(s.ds, site=site)))
    if all("error" in r for r in record.values()):
        return data, record
    return dataclasses.replace(data, scenarios=tuple(scenarios)), record
