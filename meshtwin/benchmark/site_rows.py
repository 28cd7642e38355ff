"""The rows on the calibrated sites (:mod:`meshtwin.benchmark.site_calibration`): GPS-LoS at
the fitted track and the mesh twin, each with the site that ``meshtwin calibrate`` estimated on
at most 100 of the scenario's calibration samples (``trained_on="calibration"``), beside their
zero-shot rows on the nominal site (``gps_los_track``, ``dt_mesh``).

============================  ==========================================================
``gps_los_track_calsite``     ``gps_los_track`` on the calibrated site (heading, GPS lag,
                              the L2 beams' steering offsets and gains)
``dt_mesh_calsite``           ``dt_mesh`` on the calibrated site (heading, camera yaw and
                              pitch, GPS lag, the L2 beams)
============================  ==========================================================
"""

from __future__ import annotations

import numpy as np

from meshtwin.benchmark.methods import MethodContext, Prediction, Rankings, _stacked, register

__all__: list[str] = []


@register(
    "gps_los_track_calsite",
    label="GPS-LoS-track on the calibrated site",
    trained_on="calibration",
    stochastic=False,
)
def _gps_los_track_calsite(ctx: MethodContext, seed: int) -> Prediction:
    from meshtwin.baselines.gps_los import gps_los_ranking
    from meshtwin.benchmark.site_calibration import calibrated_data

    data, _ = ctx.cached(
        "calibrated-data-seed0", lambda: calibrated_data(ctx.data, ctx.cfg, 0, ctx.log)
    )
    keys = ctx.data.test_keys
    az = data.ue_azimuths_deg(keys, ctx.cfg.mesh_gps_track_fixes)
    # each sample steered with its own scenario's calibrated beams
    l2 = np.empty((len(keys), data.l2.num_beams), dtype=np.int64)
    l1 = np.empty((len(keys), data.l1.num_beams), dtype=np.int64)
    for name in {name for name, _ in keys}:
        sel = np.array([k[0] == name for k in keys])
        site = data.dataset(name).site
        l2[sel], l1[sel] = gps_los_ranking(az[sel], site.l2), gps_los_ranking(az[sel], site.l1)
    return Prediction(Rankings(l2, l1))


@register(
    "dt_mesh_calsite",
    label="DT-mesh on the calibrated site",
    trained_on="calibration",
    stochastic=False,
    twin="mesh_calsite",
)
def _dt_mesh_calsite(ctx: MethodContext, seed: int) -> Prediction:
    twins = ctx.require_twins(seed, calsite=True)
    return Prediction(_stacked(twins.mesh_l2_rank, twins.mesh_l1_rank, ctx.data.test_keys))
