"""The UE's position from its pass's GPS fixes (meshtwin.ue_track, meshtwin.sitetwin.rows)."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from meshtwin.constants import UE_TRACK_MIN_FIXES
from meshtwin.sitetwin.rows import pass_rows
from meshtwin.ue_track import fit_track, time_stamp_s, track_for_row, track_times

# --- fit_track: analytic cases, a Monte Carlo check of the variance law -------------------------


def test_an_exact_straight_track_gives_its_newest_position_and_velocity():
    t = np.array([0.0, 0.1, 0.3, 0.4, 0.7])  # uneven times
    xy = np.c_[3.0 - 8.0 * t, 5.0 + 2.0 * t]
    fit = fit_track(xy, t, 1.0)
    np.testing.assert_allclose(fit.position_m, xy[-1], atol=1e-12)
    np.testing.assert_allclose(fit.velocity, [-8.0, 2.0], atol=1e-12)
    assert fit.num_fixes == 5


def test_fewer_fixes_than_the_minimum_give_the_newest_fix_and_no_heading():
    xy = np.array([[1.0, 2.0, 1.6], [1.5, 2.0, 1.6]])[: UE_TRACK_MIN_FIXES - 1]
    fit = fit_track(xy, np.arange(len(xy)), 1.0)
    np.testing.assert_array_equal(fit.position_m, xy[-1, :2])
    assert fit.velocity is None and not fit.heading_known


def test_the_fit_error_follows_the_straight_line_variance_law():
    """Per axis sigma^2 (4n - 2) / (n (n + 1)) at the newest of n evenly spaced fixes."""
    rng = np.random.default_rng(7)
    n, sigma, trials = 10, 1.0, 4000
    t = np.arange(n, dtype=float)
    truth = np.c_[0.8 * t, np.full(n, 9.0)]
    err = (
        np.array(
            [
                fit_track(truth + rng.normal(0, sigma, (n, 2)), t, sigma).position_m
                for _ in range(trials)
            ]
        )
        - truth[-1]
    )
    expected = sigma**2 * (4 * n - 2) / (n * (n + 1))
    np.testing.assert_allclose(err.var(axis=0), expected, rtol=0.08)
    assert expected < 0.4 * sigma**2  # the fit beats the raw fix by more than half its variance


def test_the_heading_is_known_only_for_a_long_enough_track():
    rng = np.random.default_rng(3)
    t = np.arange(20, dtype=float)
    long = np.c_[0.8 * t, np.full(20, 9.0)] + rng.normal(0, 1.0, (20, 2))  # 15 m at 1 m noise
    assert fit_track(long, t, 1.0).heading_known
    short = long[:3] * [0.1, 1.0]  # 0.16 m of travel in three 1 m fixes
    assert not fit_track(short, t[:3], 1.0).heading_known


@pytest.mark.parametrize(
    ("fixes", "times", "match"),
    [
        (np.zeros((0, 2)), np.zeros(0), "shape"),
        (np.zeros((3, 2)), np.arange(2), "3 fixes but 2 times"),
        (np.zeros((3, 2)), np.array([0.0, 1.0, 1.0]), "strictly increasing"),
        (np.array([[0.0, np.nan], [1, 1], [2, 2]]), np.arange(3), "finite"),
    ],
)
def test_bad_tracks_are_named(fixes, times, match):
    with pytest.raises(ValueError, match=match):
        fit_track(fixes, times, 1.0)


def test_time_stamps_parse_or_fall_back_to_sample_indices():
    assert time_stamp_s("00:00:01-500000") == pytest.approx(1.5)
    assert time_stamp_s("23:59:59.25") == pytest.approx(86399.25)
    assert time_stamp_s("") is None
    t, kind = track_times(["12:00:00-000000", "12:00:00-200000"], [7, 8])
    assert kind == "time_stamp" and t[1] - t[0] == pytest.approx(0.2)
    t, kind = track_times(["12:00:00-000000", "bad"], [7, 8])
    assert kind == "sample_index" and t.tolist() == [7.0, 8.0]
    t, kind = track_times(["12:00:01-000000", "12:00:00-000000"], [7, 8])  # not increasing
    assert kind == "sample_index"


# --- pass_rows: no look-ahead, one pass ----------------------------------------------------------


def test_pass_rows_are_the_latest_earlier_rows_of_the_same_pass():
    index = np.array([10, 11, 12, 13, 14, 15, 16])
    seq = np.array([1, 1, 1, 2, 2, 2, 2])
    assert pass_rows(index, seq, 5, 20).tolist() == [3, 4, 5]
    assert pass_rows(index, seq, 5, 2).tolist() == [4, 5]
    assert pass_rows(index, seq, 3, 20).tolist() == [3]  # first of its pass
    assert pass_rows(index, seq, 2, 1).tolist() == [2]
    shuffled = np.array([14, 10, 16, 11])  # rows in any order: sample index decides
    assert pass_rows(shuffled, np.ones(4, int), 0, 9).tolist() == [1, 3, 0]
    with pytest.raises(ValueError, match=">= 1"):
        pass_rows(index, seq, 5, 0)


# --- track_for_row on a dataset's passes --------------------------------------------------------


def _enu(ds, latlon):
    from meshtwin.gps import latlon_to_enu

    ll = np.asarray(latlon).reshape(-1, 2)
    return latlon_to_enu(ll[:, 0], ll[:, 1], *ds.site.bs_latlon_deg)[:, :2]


def _passes(site, sigma_m=0.5, seed=0):
    """Two passes of 20 fixes at 10 Hz on straight lanes (8 m/s east, 6 m/s west) with i.i.d.
    GPS errors: a dataset's track fields (index, seq_index, time_stamp, ue_latlon_deg) and the
    true positions (40, 2) ENU [m]."""
    from meshtwin.gps import enu_to_latlon

    rng = np.random.default_rng(seed)
    k = np.arange(20)
    true = np.concatenate(
        [np.c_[-5 + 0.8 * k, np.full(20, 9.0)], np.c_[5 - 0.6 * k, np.full(20, 13.0)]]
    )
    noisy = true + rng.normal(0.0, sigma_m, true.shape)
    lat, lon, _ = enu_to_latlon(noisy, *site.bs_latlon_deg)
    stamps = [f"12:00:{i // 10:02d}-{i % 10 * 100000:06d}" for i in range(40)]
    ds = SimpleNamespace(
        index=np.arange(100, 140),
        seq_index=np.repeat([1, 2], 20),
        time_stamp=tuple(stamps),
        ue_latlon_deg=np.stack([lat, lon], axis=1)[:, None, :],
        site=dataclasses.replace(site, ue_gps_sigma_m=sigma_m),
    )
    return ds, true


def test_the_fit_uses_only_the_pass_up_to_the_row(tiny_ds):
    ds, _ = _passes(tiny_ds.site)
    row = 22  # third fix of the second pass
    fix, track, info = track_for_row(ds, row, 20)
    assert info["fixes"] == 3 and info["times"] == "time_stamp"
    newest = ds.ue_latlon_deg[20:23, -1]
    times, _ = track_times(list(ds.time_stamp[20:23]), ds.index[20:23])
    expected = fit_track(_enu(ds, newest), times, 0.5).position_m
    np.testing.assert_allclose(_enu(ds, fix)[0], expected, atol=1e-6)
    np.testing.assert_array_equal(track[-1], fix)
    # later fixes of the pass and the other pass change nothing (no look-ahead)
    moved = ds.ue_latlon_deg.copy()
    moved[row + 1 :] += 1e-4
    moved[:20] -= 1e-4
    np.testing.assert_array_equal(
        track_for_row(SimpleNamespace(**{**vars(ds), "ue_latlon_deg": moved}), row, 20)[0], fix
    )


def test_one_fix_keeps_the_rows_own_fixes(tiny_ds):
    fix, track, info = track_for_row(tiny_ds, 2, 1)
    own = np.asarray(tiny_ds.ue_latlon_deg[2]).reshape(-1, 2)
    np.testing.assert_array_equal(fix, own[-1])
    np.testing.assert_array_equal(track, own)
    assert info["fixes"] == 1


def test_the_fit_brings_the_ue_closer_and_knows_its_heading_on_long_tracks(tiny_ds):
    raw, fitted = [], []
    for seed in range(20):
        ds, true = _passes(tiny_ds.site, seed=seed)
        for row in (18, 19, 38, 39):
            fix, track, info = track_for_row(ds, row, 20)
            raw.append(np.linalg.norm(_enu(ds, ds.ue_latlon_deg[row])[0] - true[row]))
            fitted.append(np.linalg.norm(_enu(ds, fix)[0] - true[row]))
            assert info["heading_known"] and len(track) == 2
            heading = _enu(ds, track[1])[0] - _enu(ds, track[0])[0]
            assert np.sign(heading[0]) == (1 if row < 20 else -1)
    assert np.sqrt(np.mean(np.square(fitted))) < 0.75 * np.sqrt(np.mean(np.square(raw)))


def test_the_default_window_is_the_derived_one():
    from meshtwin.constants import UE_GPS_SIGMA_M, UE_TRACK_FIXES
    from meshtwin.ue_track import track_window_fixes

    assert track_window_fixes(UE_GPS_SIGMA_M) == UE_TRACK_FIXES


def test_the_track_bias_is_the_analytic_one_for_a_long_window():
    from meshtwin.ue_track import track_error_m

    # a line fitted to a t^2 / 2 on [0, T], evaluated at T, misses by a T^2 / 12 (continuous
    # limit of many fixes); the fitted line lies below the parabola's end
    n, rate, a = 2001, 1000.0, 1.5
    big_t = (n - 1) / rate
    _, bias = track_error_m(n, 0.0, rate, a)
    assert bias == pytest.approx(-a * big_t**2 / 12, rel=2e-3)


def test_the_window_shrinks_with_a_better_receiver_and_a_harder_acceleration():
    from meshtwin.ue_track import track_window_fixes

    windows = [track_window_fixes(s) for s in (0.05, 0.1, 0.3, 0.5, 1.0)]
    assert windows == sorted(windows) and windows[0] < windows[-1]
    assert track_window_fixes(0.5, accel_mps2=3.0) < track_window_fixes(0.5, accel_mps2=0.5)


def test_the_track_error_names_bad_arguments():
    from meshtwin.ue_track import track_error_m

    with pytest.raises(ValueError, match="num_fixes >= 1"):
        track_error_m(0, 0.5, 10.0, 1.0)


@pytest.mark.parametrize("bad", [0, 7, 14])
def test_one_glitch_in_the_window_is_rejected_wherever_it_is(bad):
    rng = np.random.default_rng(5)
    t = np.arange(15) * 0.1
    truth = np.c_[10.0 * t, np.full(15, 8.0)]
    fixes = truth + rng.normal(0.0, 0.5, truth.shape)
    clean = fit_track(fixes, t, 0.5)
    fixes[bad] += [0.0, 1110.0]  # a 0.01 deg jump in latitude
    fit = fit_track(fixes, t, 0.5)
    assert fit.rejected == (bad,) and fit.num_fixes == 14
    assert np.linalg.norm(fit.position_m - truth[-1]) < 1.0
    assert clean.rejected == ()  # honest fixes are kept


def test_a_window_of_mostly_outliers_keeps_the_robust_position_and_no_heading():
    t = np.arange(5) * 0.1
    fixes = np.c_[10.0 * t, np.full(5, 8.0)]
    fixes[[1, 3]] += [[500.0, 0.0], [0.0, -700.0]]
    fit = fit_track(fixes, t, 0.5)
    assert fit.rejected == (1, 3) and fit.velocity is not None
    fixes[[0, 2]] += [[0.0, 900.0], [-300.0, 0.0]]
    fit = fit_track(fixes, t, 0.5)
    assert fit.velocity is None and not fit.heading_known and len(fit.rejected) >= 3
