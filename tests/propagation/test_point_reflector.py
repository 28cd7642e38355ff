"""The paper's Alg. 1 against a plain-NumPy loop, analytic cases and options."""

import numpy as np
import pytest

from meshtwin.beams import angle_grid_deg
from meshtwin.constants import WAVELENGTH_M
from meshtwin.propagation.base import profile_from_paths, receiver_response
from meshtwin.propagation.point_reflector import angular_profile, los_visible_from_depth


def reference(ue, refl, gamma, lam=WAVELENGTH_M, hw=10.0):
    """Alg. 1 written out for one sample, term by term."""
    grid = angle_grid_deg()
    r = np.zeros(180)
    d = np.sqrt(ue[0] ** 2 + ue[1] ** 2 + ue[2] ** 2)
    a_ue = np.degrees(np.arctan2(ue[1], ue[0]))
    for j in range(180):
        r[j] += (lam / (4 * np.pi * d)) ** 2 * np.sinc((grid[j] - a_ue) / hw)
    for p, g in zip(refl, gamma, strict=True):
        dist = np.linalg.norm(p - ue) + np.linalg.norm(p)
        a = np.degrees(np.arctan2(p[1], p[0]))
        for j in range(180):
            r[j] += g * (lam / (4 * np.pi * dist)) ** 2 * np.sinc((grid[j] - a) / hw)
    return r


def test_matches_the_reference_on_random_scenes():
    rng = np.random.default_rng(4)
    ue = rng.uniform([5, -20, -4], [40, 20, -1], (7, 3))
    refl = rng.uniform([3, -30, -5], [50, 30, 3], (7, 5, 3))
    gamma = rng.choice([0.3, 0.6, 1.0], (7, 5))
    got = angular_profile(ue, refl, gamma)
    want = np.stack([reference(u, r, g) for u, r, g in zip(ue, refl, gamma, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * want.max())
    # one sample, shared reflectors broadcast over samples
    np.testing.assert_allclose(angular_profile(ue[0], refl[0], gamma[0]), want[0], rtol=1e-10)
    shared = angular_profile(ue, refl[0], gamma[0])
    np.testing.assert_allclose(shared[3], reference(ue[3], refl[0], gamma[0]), rtol=1e-10)


def test_line_of_sight_only_peaks_at_the_ue_with_free_space_gain():
    ue = np.array([20.0, 20.0 * np.tan(np.radians(17.0)), 0.0])
    r = angular_profile(ue, np.zeros((0, 3)), np.zeros(0))
    grid = angle_grid_deg()
    assert grid[np.argmax(r)] == 17.0
    d = np.linalg.norm(ue)
    assert r.max() == pytest.approx((WAVELENGTH_M / (4 * np.pi * d)) ** 2)
    # the sinc has its first zero at alpha_HW
    assert r[np.searchsorted(grid, 17.0 + 10.0)] == pytest.approx(0.0, abs=1e-15)


def test_reflector_weight_and_azimuth():
    ue = np.array([10.0, 0.0, 0.0])
    refl = np.array([[10.0, 10.0, 0.0]])  # at 45 deg
    az_grid = angle_grid_deg()
    r_no = angular_profile(ue, refl, np.zeros(1))
    r_yes = angular_profile(ue, refl, np.ones(1))
    diff = r_yes - r_no
    assert az_grid[np.argmax(diff)] == 45.0
    dist = 10.0 + np.sqrt(200.0)
    assert diff.max() == pytest.approx((WAVELENGTH_M / (4 * np.pi * dist)) ** 2)


def test_options_sinc_squared_and_blockage():
    ue = np.array([[20.0, 0.0, 0.0], [20.0, 5.0, 0.0]])
    refl = np.array([[15.0, -10.0, 0.0]])
    sq = angular_profile(ue, refl, [1.0], squared=True)
    assert np.all(sq >= 0)
    blocked = angular_profile(ue, refl, [1.0], los_visible=np.array([False, True]))
    only_refl = angular_profile(ue, refl, [1.0]) - angular_profile(ue, np.zeros((0, 3)), [])
    np.testing.assert_allclose(blocked[0], only_refl[0], atol=1e-18)
    np.testing.assert_allclose(blocked[1], angular_profile(ue[1], refl, [1.0]))


def test_separable_kernel_equals_numpy_sinc():
    rng = np.random.default_rng(0)
    az = rng.uniform(-90, 90, (30, 4))
    az[0, 0] = 12.0  # exactly on a grid point (0/0 in the expansion)
    w = rng.random((30, 4))
    want = np.einsum("sp,spj->sj", w, receiver_response(angle_grid_deg() - az[..., None]))
    np.testing.assert_allclose(profile_from_paths(az, w, chunk=7), want, rtol=1e-9, atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError, match="last dimension of 3"):
        angular_profile([1.0, 2.0], np.zeros((1, 3)), [1.0])
    with pytest.raises(ValueError, match="must not be at the BS"):
        angular_profile([0.0, 0.0, 0.0], np.zeros((1, 3)), [1.0])


def test_los_visibility_from_depth():
    from meshtwin.camera import BSPose, Camera, CameraIntrinsics

    cam = Camera.on_bs(BSPose([0.0, 0.0, 5.0], 0.0), CameraIntrinsics.from_fov(40, 20, 90.0))
    depth = np.full((20, 40), 50.0)
    ue = np.array([[0.0, 20.0, 5.0], [0.0, -20.0, 5.0]])  # in front / behind (north-facing)
    assert list(los_visible_from_depth(ue, cam, depth)) == [True, True]
    depth[:] = 8.0  # something at 8 m in front of a UE at 20 m
    assert list(los_visible_from_depth(ue, cam, depth)) == [False, True]
