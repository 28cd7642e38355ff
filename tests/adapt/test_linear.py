"""The paper's linear adaptation M: recovery of a known distortion, SGD vs ridge, I/O."""

import numpy as np
import pytest

from meshtwin.adapt.linear import CalibrationError, LinearAdaptation, fit_linear, normalise_profiles
from meshtwin.propagation.point_reflector import angular_profile


def _profiles(n, seed):
    rng = np.random.default_rng(seed)
    ue = rng.uniform([8, -25, -3], [30, 25, -2], (n, 3))
    refl = rng.uniform([5, -30, -4], [40, 30, 2], (n, 6, 3))
    gamma = rng.choice([0.3, 0.6, 1.0], (n, 6))
    return normalise_profiles(angular_profile(ue, refl, gamma, squared=True))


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
    want = normalise_profiles(x_test @ d.T)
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
