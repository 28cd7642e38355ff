"""The realism table: GPS-LoS scores and hard-sample shares of a synthetic dataset."""

import numpy as np
import pytest

from meshtwin.baselines.gps_los import gps_los_ranking, ue_azimuth_deg
from meshtwin.benchmark.realism import REAL_GPS_LOS, realism_markdown, scenario_realism
from meshtwin.metrics import best_beam, power_loss_db


def test_scores_match_an_independent_computation(tiny_ds):
    r = scenario_realism(tiny_ds)
    site = tiny_ds.site
    fixes = np.stack([np.asarray(f).reshape(-1, 2)[-1] for f in tiny_ds.ue_latlon_deg])
    rank = gps_los_ranking(ue_azimuth_deg(fixes, site.bs_latlon_deg, site.bs), site.l2)
    loss = power_loss_db(tiny_ds.powers, rank, k=1)
    assert r["n"] == len(tiny_ds)
    assert r["gps_los"]["p50_top1_db"] == pytest.approx(float(np.percentile(loss, 50)))
    assert r["gps_los"]["l2_top1"] == pytest.approx(
        float(np.mean(rank[:, 0] == best_beam(tiny_ds.powers)))
    )
    for v in r["shares"].values():
        assert 0.0 <= v <= 1.0


def test_the_table_shows_the_real_numbers_beside(tiny_ds):
    r = scenario_realism(tiny_ds)
    md = realism_markdown({"synth31": r, "synth34": r})
    assert f"({REAL_GPS_LOS['l2_top1_loss_db']['31']['p95']:.2f})" in md
    assert f"({REAL_GPS_LOS['l2_top1_loss_db']['34']['p50']:.2f})" in md
    assert "pooled" in md and f"({REAL_GPS_LOS['l1']['top1']:.3f})" in md
