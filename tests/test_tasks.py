"""Beam tasks on hand-made profiles."""

import numpy as np
import pytest

from meshtwin.beams import angle_grid_deg, l1_codebook, l2_codebook, profile_to_beam_powers
from meshtwin.tasks import evaluate, l1_truth, rank_from_profiles

L2, L1 = l2_codebook(), l1_codebook()


def _delta(az):
    r = np.zeros((len(az), 180))
    r[np.arange(len(az)), np.searchsorted(angle_grid_deg(), az)] = 1.0
    return r


def test_ranking_and_l1_truth_of_delta_profiles():
    az = np.array([-40.0, -10.0, 0.0, 20.0, 45.0])
    prof = _delta(az)
    rank = rank_from_profiles(prof, L2.patterns)
    np.testing.assert_array_equal(
        rank[:, 0], np.argmax(L2.patterns[:, np.searchsorted(angle_grid_deg(), az)], axis=0)
    )
    measured = profile_to_beam_powers(prof, L2.patterns)  # powers a delta profile would give
    truth = l1_truth(measured, L1.patterns, L2.patterns)
    sector = np.clip(((az + 50) // (100 / 6)).astype(int), 0, 5)
    np.testing.assert_array_equal(truth, sector)


def test_perfect_prediction_scores_perfectly():
    az = np.linspace(-45, 45, 12)
    prof = _delta(az)
    measured = profile_to_beam_powers(prof, L2.patterns)
    s = evaluate(prof, measured, L2.patterns, L1.patterns, groups=["a"] * 6 + ["b"] * 6)
    assert s["l2_top1"] == 1.0 and s["l1_top1"] == 1.0 and s["l1_top2"] == 1.0
    assert s["l2_power_loss_db"]["p95"] == [0.0, 0.0, 0.0]
    assert s["dba"] == {"a": 1.0, "b": 1.0, "overall": 1.0}


def test_a_shifted_prediction_loses_power_and_accuracy():
    az = np.linspace(-40, 40, 9)
    measured = profile_to_beam_powers(_delta(az), L2.patterns)
    s = evaluate(_delta(az + 8.0), measured, L2.patterns, L1.patterns)
    assert s["l2_top1"] == 0.0
    assert s["l2_power_loss_db"]["p50"][0] > 3.0
    assert s["l2_power_loss_db"]["p50"][0] >= s["l2_power_loss_db"]["p50"][2]
    assert 0.0 <= s["dba"]["overall"] < 1.0


def test_nan_measurements_are_skipped_and_bad_predictions_refused():
    az = np.array([-20.0, 0.0, 20.0])
    measured = profile_to_beam_powers(_delta(az), L2.patterns)
    measured[1] = np.nan
    s = evaluate(_delta(az), measured, L2.patterns, L1.patterns)
    assert s["n"] == 2 and s["l2_top1"] == 1.0
    bad = _delta(az)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        evaluate(bad, measured, L2.patterns, L1.patterns)
