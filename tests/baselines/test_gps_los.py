"""GPS-LoS baseline: azimuth from GPS and the BS pose, ranking by pattern value."""

import numpy as np
import pytest

from meshtwin.baselines.gps_los import gps_los_ranking, gps_los_scores, ue_azimuth_deg
from meshtwin.beams import l1_codebook, l1_refinement, l2_codebook
from meshtwin.camera import BSPose
from meshtwin.gps import enu_to_latlon

REF = (33.42031, -111.92911)
L2 = l2_codebook()
L1 = l1_codebook()


def _gps_of(enu_xy):
    lat, lon, _ = enu_to_latlon(np.asarray(enu_xy, dtype=float), *REF)
    return np.column_stack([lat, lon])


def test_azimuth_from_gps_for_an_east_facing_bs():
    bs = BSPose([0.0, 0.0, 4.0], heading_deg=90.0)
    ue = _gps_of([[20.0, 0.0], [20.0, 20.0], [20.0, -20.0 * np.tan(np.radians(30))]])
    np.testing.assert_allclose(ue_azimuth_deg(ue, REF, bs), [0.0, 45.0, -30.0], atol=1e-6)


def test_ranking_follows_the_pattern_at_the_ue_azimuth():
    az = np.array([-50.0, -12.0, 0.0, 33.0, 50.0])
    rank = gps_los_ranking(az, L2)
    assert rank.shape == (5, 64)
    np.testing.assert_array_equal(rank[:, 0], np.argmin(np.abs(L2.steering_deg - az[:, None]), 1))
    scores = gps_los_scores(az, L2)
    # ranks are by decreasing pattern value
    ordered = np.take_along_axis(scores, rank, axis=1)
    assert np.all(np.diff(ordered, axis=1) <= 0)


def test_l1_counterpart_picks_the_owning_wide_beam():
    refine = l1_refinement(L1, L2)
    az = L2.steering_deg
    top_l1 = gps_los_ranking(az, L1)[:, 0]
    owner = np.argmax(refine, axis=0)
    np.testing.assert_array_equal(top_l1, owner)


def test_bad_inputs_are_named():
    bs = BSPose([0.0, 0.0, 4.0], 0.0)
    with pytest.raises(ValueError, match="ue_latlon_deg"):
        ue_azimuth_deg(np.zeros((3, 3)), REF, bs)
    with pytest.raises(ValueError, match="reference_latlon_deg"):
        ue_azimuth_deg(np.zeros((3, 2)), (1.0, 2.0, 3.0), bs)
    with pytest.raises(ValueError, match="finite"):
        gps_los_ranking([np.nan], L2)
