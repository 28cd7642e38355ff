"""Hedged beam decisions: random-phase draws and the expected-DBA ranking, against brute force."""

import itertools

import numpy as np
import pytest

from meshtwin.beams import l2_codebook, steering_vector
from meshtwin.beams.decision import (
    best_probability_ranking,
    expected_dba_ranking,
    path_beam_responses,
    random_phase_powers,
)
from meshtwin.metrics import dba_score

L2 = l2_codebook()


def _responses(azimuths_deg, amplitudes):
    c = np.stack(
        [a * steering_vector(az) for az, a in zip(azimuths_deg, amplitudes, strict=True)], 1
    )
    return path_beam_responses(L2.weights, c)


def test_responses_are_the_beam_outputs_of_each_path():
    c = np.stack([steering_vector(-30.0), 0.5j * steering_vector(20.0)], axis=1)
    a = path_beam_responses(L2.weights, c)
    assert a.shape == (2, L2.num_beams)
    np.testing.assert_allclose(np.abs(a) ** 2, L2.beam_powers(c.T), rtol=1e-12)
    with pytest.raises(ValueError, match="do not match"):
        path_beam_responses(L2.weights, c[:8])


def test_draws_are_seeded_and_average_to_the_incoherent_sum():
    a = _responses([-48.0, -48.0, -21.0], [1.0, 1.0, 0.4])
    d1 = random_phase_powers(a, 4000, seed=3)
    np.testing.assert_array_equal(d1, random_phase_powers(a, 4000, seed=3))
    assert not np.array_equal(d1, random_phase_powers(a, 4000, seed=4))
    incoherent = (np.abs(a) ** 2).sum(axis=0)
    # the mean of 4000 draws is within a few standard errors of the expectation
    np.testing.assert_allclose(d1.mean(axis=0), incoherent, rtol=0.05)


def _expected_dba(lst, best, delta=5):
    d = np.minimum(np.abs(np.asarray(lst)[:, None] - best[None, :]) / delta, 1.0)
    return np.mean([1.0 - np.mean(d[:k].min(axis=0)) for k in (1, 2, 3)])


def test_the_greedy_list_is_near_the_brute_force_optimum():
    # over random draw sets, the greedy top 3 scores at least 97 % of the best of all 64^3 lists
    # (brute force over distinct triples of the 20 most frequent best beams)
    rng = np.random.default_rng(0)
    for _ in range(5):
        p = rng.random((200, 64)) ** 8 * rng.random(64) ** 3
        best = p.argmax(axis=1)
        greedy = expected_dba_ranking(p)[:3]
        cands = np.argsort(-np.bincount(best, minlength=64))[:20]
        brute = max(_expected_dba(t, best) for t in itertools.permutations(cands, 3))
        assert _expected_dba(greedy, best) >= 0.97 * brute
        # and the score equals the DBA of the list repeated for every draw
        ranked = np.tile(expected_dba_ranking(p), (len(best), 1))
        assert dba_score(ranked, best) == pytest.approx(_expected_dba(greedy, best), abs=1e-12)


def test_a_fading_line_of_sight_puts_the_reflection_in_the_list():
    # line of sight and roof reflection of equal power from -48 deg, a facade reflection 8 dB
    # weaker from -21 deg: in about 12 % of the draws the pair cancels below the reflection
    a = _responses([-48.0, -48.0, -21.0], [1.0, 1.0, 0.4])
    draws = random_phase_powers(a, 2048)
    los = int(np.argmax(L2.beam_powers(steering_vector(-48.0))))
    refl = int(np.argmax(L2.beam_powers(steering_vector(-21.0))))
    share = np.mean(draws.argmax(axis=1) == refl)
    assert 0.05 < share < 0.25
    hedged = expected_dba_ranking(draws)
    assert hedged[0] == los and refl in hedged[:3].tolist()
    by_power = np.argsort(-(np.abs(a) ** 2).sum(axis=0), kind="stable")
    assert refl not in by_power[:3].tolist()
    # one certain path: the hedged list is the power ranking's best beam and its neighbours
    one = random_phase_powers(_responses([10.0], [1.0]), 64)
    top = expected_dba_ranking(one)[:3]
    assert top[0] == int(np.argmax(one[0])) and np.all(np.abs(top - top[0]) <= 1)


def test_best_probability_ranking_and_bad_shapes():
    p = np.array([[0.0, 2.0, 1.0], [0.0, 2.0, 1.0], [3.0, 0.0, 1.0]])
    assert best_probability_ranking(p).tolist() == [1, 0, 2]
    for fn in (best_probability_ranking, expected_dba_ranking):
        with pytest.raises(ValueError, match="num_draws, num_beams"):
            fn(np.zeros(5))
    with pytest.raises(ValueError, match="num_draws"):
        random_phase_powers(np.zeros((2, 3), complex), 0)
