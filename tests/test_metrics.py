"""DBA, top-k accuracy and power loss: hand-computed cases and the challenge's own code."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from meshtwin.metrics import (
    MISSING_BEAM,
    best_beam,
    dba_by_group,
    dba_score,
    power_loss_db,
    power_loss_percentiles,
    power_loss_table,
    rank_beams,
    top_k_accuracy,
)


def compute_DBA_score(y_pred, y_true, max_k=3, delta=5):
    """Verbatim from the DeepSense 6G challenge baseline (position_only_baseline_func.py)."""
    n_samples = y_pred.shape[0]
    yk = np.zeros(max_k)
    for k in range(max_k):
        acc_avg_min_beam_dist = 0
        idxs_up_to_k = np.arange(k + 1)
        for i in range(n_samples):
            aux1 = np.abs(y_pred[i, idxs_up_to_k] - y_true[i]) / delta
            aux2 = np.min(np.stack((aux1, np.zeros_like(aux1) + 1), axis=0), axis=0)
            acc_avg_min_beam_dist += np.min(aux2)
        yk[k] = 1 - acc_avg_min_beam_dist / n_samples
    return np.mean(yk)


def test_perfect_and_far_off_predictions():
    true = np.array([3, 40, 63])
    perfect = np.stack([true, true + 1, true - 1], axis=1)
    assert dba_score(perfect, true) == 1.0
    far = np.stack([true + 20, true + 30, true + 40], axis=1)
    assert dba_score(far, true) == 0.0


def test_hand_computed_partial_cases():
    # one sample, true 10, ranked [12, 9, 30]: distances 2, 1, 20 -> /5 -> 0.4, 0.2, 1
    # Y1 = 1 - 0.4, Y2 = 1 - min(0.4, 0.2), Y3 = 1 - 0.2 -> DBA = (0.6 + 0.8 + 0.8) / 3
    assert dba_score(np.array([[12, 9, 30]]), np.array([10])) == pytest.approx(2.2 / 3)
    # two samples: [[5, 6, 7]] vs 5 -> 1; [[20, 0, 1]] vs 0 -> Y1 = 0, Y2 = Y3 = 1 -> 2/3
    pred = np.array([[5, 6, 7], [20, 0, 1]])
    assert dba_score(pred, np.array([5, 0])) == pytest.approx((1 + 2 / 3) / 2)
    # distance saturates at delta: 5 and 50 beams away count the same
    assert dba_score(np.array([[15]]), np.array([10]), max_k=1) == 0.0
    assert dba_score(np.array([[60]]), np.array([10]), max_k=1) == 0.0
    # the distance is not circular: beam 63 vs truth 0 is a full miss
    assert dba_score(np.array([[63]]), np.array([0]), max_k=1) == 0.0


def test_extra_columns_are_ignored():
    assert dba_score(np.array([[9, 30, 30, 10]]), np.array([10])) == pytest.approx(
        (0.8 + 0.8 + 0.8) / 3
    )


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 40),
    max_k=st.integers(1, 5),
    delta=st.integers(1, 10),
    base=st.sampled_from([0, 1]),
)
def test_matches_the_challenge_reference(seed, n, max_k, delta, base):
    rng = np.random.default_rng(seed)
    true = rng.integers(0, 64, n) + base
    pred = np.clip(true[:, None] + rng.integers(-8, 9, (n, max_k + 2)), base, 63 + base)
    assert dba_score(pred, true, max_k, delta) == pytest.approx(
        compute_DBA_score(pred, true, max_k, delta), abs=1e-12
    )


def test_overall_pools_and_equals_count_weighting():
    rng = np.random.default_rng(1)
    groups = np.array(["s31"] * 30 + ["s32"] * 5 + ["s33"] * 14)
    true = rng.integers(0, 64, groups.size)
    pred = np.clip(true[:, None] + rng.integers(-6, 7, (groups.size, 3)), 0, 63)
    scores = dba_by_group(pred, true, groups)
    assert set(scores) == {"s31", "s32", "s33", "overall"}
    weighted = sum(scores[g] * np.mean(groups == g) for g in ("s31", "s32", "s33"))
    assert scores["overall"] == pytest.approx(weighted)
    assert scores["overall"] == pytest.approx(dba_score(pred, true))


def test_missing_labels_are_skipped_not_counted():
    pred = np.array([[4, 5, 6], [0, 1, 2]])
    true = np.array([4, MISSING_BEAM])
    assert dba_score(pred, true) == 1.0
    assert top_k_accuracy(pred, true, 1) == 1.0
    with pytest.raises(ValueError, match="no sample has a valid true beam"):
        dba_score(pred[1:], true[1:])


def test_top_k_accuracy():
    pred = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9], [0, 1, 2]])
    true = np.array([1, 5, 9, 10])
    assert top_k_accuracy(pred, true, 1) == 0.25
    assert top_k_accuracy(pred, true, 2) == 0.5
    assert top_k_accuracy(pred, true, 3) == 0.75


def test_best_beam_uses_finite_powers_only():
    p = np.array([[0.1, np.nan, 0.3, 0.2], [np.nan] * 4, [0.5, 0.5, 0.1, 0.0]])
    np.testing.assert_array_equal(best_beam(p), [2, MISSING_BEAM, 0])


def test_rank_beams_orders_and_puts_nan_last():
    r = rank_beams(np.array([[0.2, np.nan, 0.9, 0.2]]))
    np.testing.assert_array_equal(r, [[2, 0, 3, 1]])


def test_power_loss_hand_computed():
    p = np.array([[1.0, 0.5, 0.25, 0.1]])
    pred = np.array([[2, 1, 0]])
    assert power_loss_db(p, pred, 1)[0] == pytest.approx(10 * np.log10(4))
    assert power_loss_db(p, pred, 2)[0] == pytest.approx(10 * np.log10(2))
    assert power_loss_db(p, pred, 3)[0] == 0.0


def test_power_loss_nan_policy():
    p = np.array(
        [
            [np.nan, 0.5, 0.25, 0.1],  # the NaN beam is not the best: best finite is 0.5
            [1.0, np.nan, 0.2, 0.1],  # top-1 prediction not measured -> undefined
            [np.nan] * 4,  # nothing measured -> undefined
            [1.0, 0.0, 0.2, 0.1],  # predicted beam measured 0 -> infinite loss
        ]
    )
    pred = np.array([[1, 0, 2], [1, 2, 3], [0, 1, 2], [1, 2, 3]])
    loss = power_loss_db(p, pred, 1)
    assert loss[0] == 0.0 and np.isnan(loss[1]) and np.isnan(loss[2]) and loss[3] == np.inf
    loss2 = power_loss_db(p, pred, 2)
    assert loss2[1] == pytest.approx(10 * np.log10(5))
    stats = power_loss_percentiles(loss2[:2])
    assert stats["n"] == 2 and stats["n_undefined"] == 0
    stats = power_loss_percentiles(loss)
    assert stats["n"] == 2 and stats["n_undefined"] == 2


def test_power_loss_table_shape_and_monotone():
    rng = np.random.default_rng(3)
    p = rng.random((200, 64))
    pred = rank_beams(p + rng.normal(0, 0.3, p.shape))
    t = power_loss_table(p, pred)
    assert set(t) == {"p50", "p95"} and len(t["p50"]) == 3
    assert t["p50"][0] >= t["p50"][1] >= t["p50"][2] >= 0
    assert t["p95"][0] >= t["p50"][0]
    exact = rank_beams(p)
    assert power_loss_table(p, exact)["p95"] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    ("pred", "true", "match"),
    [
        (np.array([[1, 2]]), np.array([1]), ">= 3"),
        (np.array([[1, 2, 3]]), np.array([1, 2]), "shape"),
        (np.array([[1.0, 2.0, 3.0]]), np.array([1]), "integer"),
    ],
)
def test_bad_dba_inputs(pred, true, match):
    with pytest.raises(ValueError, match=match):
        dba_score(pred, true)


def test_bad_power_loss_inputs():
    with pytest.raises(ValueError, match="0-based"):
        power_loss_db(np.ones((1, 4)), np.array([[4]]))
    with pytest.raises(ValueError, match=">= 0"):
        power_loss_db(-np.ones((1, 4)), np.array([[0]]))
    with pytest.raises(ValueError, match="reserved"):
        dba_by_group(np.zeros((1, 3), int), np.zeros(1, int), np.array(["overall"]))


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 50), q=st.floats(0, 100))
def test_percentiles_match_numpy_and_handle_infinite_losses(seed, n, q):
    loss = np.random.default_rng(seed).exponential(3.0, n)
    got = power_loss_percentiles(loss, (q,))[f"p{q:g}"]
    assert got == pytest.approx(np.percentile(loss, q))
    with_inf = np.append(loss, np.inf)
    got_inf = power_loss_percentiles(with_inf, (q,))[f"p{q:g}"]
    pos = q / 100 * n
    if pos > n - 1:
        assert got_inf == np.inf
    else:
        assert got_inf == pytest.approx(np.percentile([*loss.tolist(), 1e300], q))
