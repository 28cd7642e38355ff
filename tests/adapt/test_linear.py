"""The paper's linear adaptation M: recovery of a known distortion, SGD vs ridge, I/O."""

import numpy as np
import pytest

from meshtwin.adapt.linear import CalibrationError, LinearAdaptation, fit_linear
from meshtwin.beams.profile import unit_peak
from meshtwin.propagation.point_reflector import angular_profile


def _profiles(n, seed):
    rng = np.random.default_rng(seed)
    ue = rng.uniform([8, -25, -3], [30, 25, -2], (n, 3))
    refl = rng.uniform([5, -30, -4], [40, 30, 2], (n, 6, 3))
    gamma = rng.choice([0.3, 0.6, 1.0], (n, 6))
    return unit_peak(angular_profile(ue, refl, gamma, squared=True), fill=0.0)


def _distortion():
    """A 3-degree azimuth offset with a little blur (a miscalibrated heading)."""
    d = np.zeros((180, 180))
    for j in range(180):
        for k, w in ((j - 3, 0.6), (j - 2, 0.2), (j - 4, 0.2)):
            if 0 <= k < 180:
                d[j, k] = w
    return d


@pytest.mark.parametrize("method", ["ridge", "sgd"])
def test_recovers_a_known_linear_distortion(method):
    d = _distortion()
    x, x_test = _profiles(400, 1), _profiles(100, 2)
    fit = fit_linear(x, x @ d.T, method, epochs=400)
    want = unit_peak(x_test @ d.T, fill=0.0)
    err_fit = np.mean((fit.apply(x_test) - want) ** 2)
    err_identity = np.mean((x_test - want) ** 2)
    assert err_fit < 0.1 * err_identity  # held-out profiles, not the calibration set
    peak_error = np.argmax(fit.apply(x_test), axis=1) - np.argmax(want, axis=1)
    assert np.mean(np.abs(peak_error) <= 1) > 0.9
    if method == "sgd":
        assert fit.loss_curve[-1] < fit.loss_curve[0]


def test_paper_defaults_and_summary():
    x = _profiles(50, 3)
    fit = fit_linear(x, x, "sgd", epochs=5)
    assert fit.summary["samples"] == 50 and fit.loss_curve.shape == (5,)
    np.testing.assert_allclose(fit.matrix, np.eye(180), atol=1e-9)  # identity is already optimal


def test_nan_samples_are_skipped_and_small_sets_refused():
    x = _profiles(30, 4)
    y = x.copy()
    y[:5] = np.nan
    fit = fit_linear(x, y, "ridge")
    assert fit.summary == fit.summary | {"samples": 25, "skipped": 5}
    with pytest.raises(CalibrationError, match="only 3 usable calibration samples"):
        fit_linear(x[:8], np.vstack([y[:5], x[5:8]]), "ridge")
    with pytest.raises(CalibrationError, match="another angular grid or codebook"):
        fit_linear(x[:, :64], x[:, :64])


def test_save_load_and_configuration_check(tmp_path):
    x = _profiles(40, 5)
    cfg = {"mode": "point", "num_beams": 64}
    fit = fit_linear(x, x, "ridge", config=cfg)
    fit.save(tmp_path / "m")
    back = LinearAdaptation.load(tmp_path / "m")
    np.testing.assert_array_equal(back.matrix, fit.matrix)
    assert back.config == cfg and back.method == "ridge"
    np.testing.assert_allclose(back.apply(x, cfg), fit.apply(x))
    with pytest.raises(CalibrationError, match="another configuration"):
        back.apply(x, {"mode": "mesh", "num_beams": 64})


def test_sgd_early_stopping_keeps_the_best_held_out_map():
    rng = np.random.default_rng(7)
    x = _profiles(30, 6)
    y = x @ _distortion().T + rng.normal(0, 0.05, x.shape)  # few, noisy samples
    fit = fit_linear(x, y, "sgd", epochs=300, validation_share=0.3, seed=1)
    s = fit.summary
    assert s["validation_samples"] == 9 and 0 <= s["best_epoch"] <= 300
    identity_val = fit_linear(
        x, y, "sgd", epochs=1, learning_rate=1e-12, validation_share=0.3, seed=1
    ).summary["loss_validation"]
    assert s["loss_validation"] <= identity_val
    with pytest.raises(ValueError, match="validation_share"):
        fit_linear(x, y, "sgd", validation_share=1.0)


# --- beam-domain adaptation (ours) -----------------------------------------------------------


def _l2_patterns():
    from meshtwin.beams.codebook import l2_codebook

    return l2_codebook().patterns


def test_beam_fit_solves_its_normal_equations():
    """At the returned map the gradient of the documented objective vanishes."""
    from meshtwin.adapt.linear import _beam_ridge_solve

    b = _l2_patterns()
    b = b / b.max()
    x = _profiles(60, 3)
    y = unit_peak(_profiles(60, 4) @ b.T, fill=0.0)
    lam = 0.3
    m, c = _beam_ridge_solve(x, y, b, lam)
    w = c * m.T  # W = M^T in the objective ||x W b^T - y||^2 + l ||W - c I||^2
    n = x.shape[0]
    weight = lam * n * np.mean(np.sum(x * x, axis=1)) / 180 * np.trace(b.T @ b) / 180
    grad = x.T @ (x @ w @ b.T - y) @ b + weight * (w - c * np.eye(180))
    assert np.max(np.abs(grad)) < 1e-8 * np.max(np.abs(x.T @ y @ b))
    assert c == pytest.approx(np.sum((x @ b.T) * y) / np.sum((x @ b.T) ** 2))


def test_beam_fit_learns_an_azimuth_offset_and_beats_the_profile_target():
    """Twin profiles 3 deg off (a heading error): the beam fit restores the best beam on held-out
    samples; fitting the paper's target (Eq. 1 of the powers) does not do as well."""
    from meshtwin.adapt.linear import fit_beam_linear
    from meshtwin.tasks import measured_profiles, rank_from_profiles

    b = _l2_patterns()
    d = _distortion()
    truth, truth_test = _profiles(300, 5), _profiles(150, 6)
    x, x_test = truth @ d.T, truth_test @ d.T
    powers, powers_test = truth @ b.T, truth_test @ b.T
    best = np.argmax(powers_test, axis=1)

    def top1(profiles, within=0):
        first = rank_from_profiles(profiles, b)[:, 0]
        return np.mean(np.abs(first - best) <= within)

    fit = fit_beam_linear(x, powers, b, config={"mode": "point"})
    assert fit.method == "beam_ridge" and fit.summary["samples"] == 300
    assert len(fit.summary["cv_losses"]) == len(fit.summary["ridge_grid"])
    assert fit.summary["loss_final"] < fit.summary["loss_identity"]
    paper = fit_linear(x, measured_profiles(powers, b), "ridge")
    # measured here: identity 0.00 (0.14 within one beam), beam fit 0.71 (0.91), paper 0.30 (0.68)
    assert top1(x_test) < 0.05
    assert top1(fit.apply(x_test)) > 0.6 and top1(fit.apply(x_test), within=1) > 0.85
    assert top1(fit.apply(x_test)) > top1(paper.apply(x_test)) + 0.2


def test_beam_fit_tends_to_the_identity_and_cv_picks_it_without_signal():
    from meshtwin.adapt.linear import RIDGE_GRID, fit_beam_linear

    b = _l2_patterns()
    x = _profiles(40, 7)
    strong = fit_beam_linear(x, x @ b.T, b, ridge=1e9)
    assert np.allclose(strong.matrix, np.eye(180), atol=1e-6)
    noise = np.random.default_rng(8).uniform(0, 1, (40, b.shape[0]))
    fit = fit_beam_linear(x, noise, b)  # targets unrelated to the profiles
    assert fit.summary["ridge"] >= 100 and fit.summary["ridge"] > min(RIDGE_GRID)


def test_beam_fit_bad_input_and_round_trip(tmp_path):
    from meshtwin.adapt.linear import fit_beam_linear

    b = _l2_patterns()
    x = _profiles(30, 9)
    p = x @ b.T
    with pytest.raises(CalibrationError, match="measured_powers: expected shape"):
        fit_beam_linear(x, p[:, :10], b)
    with pytest.raises(CalibrationError, match="patterns"):
        fit_beam_linear(x, p, b[:, :90])
    with pytest.raises(CalibrationError, match=">= 0"):
        fit_beam_linear(x, -p, b)
    p_nan = p.copy()
    p_nan[:25, 3] = np.nan
    with pytest.raises(CalibrationError, match="only 5 usable"):
        fit_beam_linear(x, p_nan, b)
    p_nan = p.copy()
    p_nan[:4, 3] = np.nan
    fit = fit_beam_linear(x, p_nan, b, config={"mode": "mesh"})
    assert fit.summary["skipped"] == 4
    back = LinearAdaptation.load(fit.save(tmp_path / "m"))
    assert back.method == "beam_ridge" and np.array_equal(back.matrix, fit.matrix)
    assert back.summary["ridge"] == fit.summary["ridge"]
