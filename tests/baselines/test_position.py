"""The position-trained predictors: analytic cases of the kNN, folds that keep passes whole, and
both predictors learning a position-to-beam map from labelled samples that GPS-LoS-like
steering would not need to learn (a plain-NumPy street of plane waves)."""

import numpy as np
import pytest

from meshtwin.baselines.position import (
    FLOOR_DB,
    features,
    fit_knn,
    fit_mlp,
    pass_folds,
    relative_db,
)
from meshtwin.beams.array import steering_vector
from meshtwin.data.site import Site
from meshtwin.metrics import best_beam, dba_score, rank_beams

L2 = Site(
    name="x", bs_latitude_deg=0.0, bs_longitude_deg=0.0, bs_height_m=4.0, bs_heading_deg=0.0
).l2


def _street(n_passes=8, per_pass=30, seed=0):
    """UEs driving along a street 15 m in front of the BS (both directions), their beam powers
    those of a line of sight, with 1 dB of measurement noise; passes numbered."""
    rng = np.random.default_rng(seed)
    pos, direction, passes = [], [], []
    for p in range(n_passes):
        sign = 1.0 if p % 2 == 0 else -1.0
        y = np.linspace(-12.0, 12.0, per_pass)[:: int(sign)] + rng.uniform(-0.5, 0.5)
        pos.append(np.column_stack([np.full(per_pass, 15.0 + (p % 2) * 3.5), y]))
        direction.append(np.tile([0.0, sign], (per_pass, 1)))
        passes.append(np.full(per_pass, p))
    pos, direction, passes = np.vstack(pos), np.vstack(direction), np.concatenate(passes)
    az = np.degrees(np.arctan2(pos[:, 1], pos[:, 0]))
    a = steering_vector(az, 16, 0.5)
    powers = np.abs(L2.weights.conj() @ a.T).T ** 2
    powers = powers * 10 ** (rng.normal(0.0, 1.0, powers.shape) / 10)
    return features(pos, direction), powers, passes


def test_relative_db_is_zero_at_the_best_beam_and_floored():
    p = np.array([[1.0, 0.1, 0.0, np.nan, 1e-9]])
    np.testing.assert_allclose(relative_db(p), [[0.0, -10.0, FLOOR_DB, FLOOR_DB, FLOOR_DB]])


def test_features_are_position_and_unit_direction():
    x = features([[3.0, 4.0], [1.0, 1.0]], [[0.0, 2.0], [0.0, 0.0]])
    np.testing.assert_allclose(x, [[3.0, 4.0, 0.0, 1.0], [1.0, 1.0, 0.0, 0.0]])


def test_folds_keep_each_pass_whole_and_cover_every_sample():
    passes = np.repeat([5, 3, 9, 1, 7, 2], 4)
    folds = pass_folds(passes, 3)
    assert len(folds) == 3
    seen = np.concatenate([va for _, va in folds])
    assert sorted(seen.tolist()) == list(range(passes.size))
    for tr, va in folds:
        assert not set(passes[tr]) & set(passes[va])
    one = pass_folds(np.zeros(6))  # a single pass: its two halves in time
    assert [va.tolist() for _, va in one] == [[3, 4, 5], [0, 1, 2]]
    assert pass_folds([4]) == []


def test_a_one_neighbour_knn_returns_its_neighbours_powers():
    x, powers, passes = _street(n_passes=2, per_pass=5)
    model = fit_knn(x, powers, passes)
    k1 = type(model)(model.x, model.y, 1, 0.0, {})
    np.testing.assert_allclose(k1.predict(x), relative_db(powers))


@pytest.mark.parametrize("fit", [fit_knn, fit_mlp])
def test_a_site_trained_predictor_learns_the_street(fit, monkeypatch):
    """Trained on six passes, on two other passes both score far above chance and near the
    line of sight's own ranking (which is what these powers are). The MLP chooses between two
    of its configurations here, to keep the test short."""
    monkeypatch.setattr("meshtwin.baselines.position.MLP_CONFIGS", ((32, 1e-4), (128, 1e-2)))
    x, powers, passes = _street(per_pass=20)
    train = passes < 6
    model = fit(x[train], powers[train], passes[train])
    pred = model.predict(x[~train])
    true = best_beam(powers[~train])
    dba = dba_score(rank_beams(pred)[:, :3], true)
    # chance is about 0.1; samples 1.2 m apart put a neighbour's best beam a beam or two off
    assert dba > 0.7
    assert model.cv  # the hyper-parameters were cross-validated


def test_the_mlp_is_reproducible_for_a_seed(monkeypatch):
    monkeypatch.setattr("meshtwin.baselines.position.MLP_CONFIGS", ((16, 1e-4),))
    monkeypatch.setattr("meshtwin.baselines.position.MLP_MAX_EPOCHS", 50)
    x, powers, passes = _street(n_passes=4, per_pass=10)
    a = fit_mlp(x, powers, passes, seed=3).predict(x)
    b = fit_mlp(x, powers, passes, seed=3).predict(x)
    np.testing.assert_array_equal(a, b)


def test_no_training_sample_is_refused():
    with pytest.raises(ValueError, match="no training sample"):
        fit_knn(np.zeros((0, 4)), np.zeros((0, 64)), [])
