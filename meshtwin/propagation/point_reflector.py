"""The paper's point-reflector channel simulator (Alg. 1), vectorised over samples.

In the BS frame (BS at the origin, boresight +x, azimuth counter-clockwise), with the UE at p_UE
and reflectors at p_i with reflectances gamma_i:

    beta_UE = (lambda / (4 pi |p_UE|))^2
    beta_i  = (lambda / (4 pi (|p_i - p_UE| + |p_i|)))^2
    r(alpha_j) = beta_UE s(alpha_j - alpha_UE) + sum_i gamma_i beta_i s(alpha_j - alpha_i)

with exact path azimuths alpha = atan2(y, x) and s(a) = sinc(a / alpha_HW). Options beyond the
paper, off by default: ``squared=True`` uses sinc^2 (a non-negative power response), and
``los_visible=False`` (e.g. from the twin's depth map, :func:`los_visible_from_depth`) drops the
line-of-sight term of blocked samples.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.beams.profile import profile_to_beam_powers
from meshtwin.camera import Camera, in_image
from meshtwin.constants import ALPHA_HW_DEG, WAVELENGTH_M
from meshtwin.propagation.base import SimulationResult, profile_from_paths

__all__ = ["angular_profile", "los_visible_from_depth", "path_terms", "simulate_point"]


def path_terms(
    ue_xyz: ArrayLike,
    reflector_xyz: ArrayLike,
    reflectance: ArrayLike,
    wavelength_m: float = WAVELENGTH_M,
):
    """Azimuths and weights of the line of sight and the reflector paths.

    Parameters
    ----------
    ue_xyz : array_like, shape (..., 3)
        UE positions in the BS frame [m].
    reflector_xyz : array_like, shape (..., R, 3)
        Reflector positions in the BS frame [m] (broadcast against ``ue_xyz``).
    reflectance : array_like, shape (..., R)
        gamma_i (linear).
    wavelength_m : float

    Returns
    -------
    azimuth_deg : ndarray, shape (..., 1 + R)
        Line of sight first.
    weight : ndarray, shape (..., 1 + R)
        beta_UE, then gamma_i beta_i.
    """
    ue = np.asarray(ue_xyz, dtype=np.float64)
    refl = np.asarray(reflector_xyz, dtype=np.float64)
    gamma = np.asarray(reflectance, dtype=np.float64)
    if ue.shape[-1] != 3 or refl.shape[-1] != 3:
        raise ValueError(
            f"ue_xyz and reflector_xyz need a last dimension of 3, got {ue.shape}, {refl.shape}"
        )
    if refl.shape[:-1] != gamma.shape and refl.shape[-2:-1] != gamma.shape[-1:]:
        raise ValueError(
            f"reflectance shape {gamma.shape} does not match reflector_xyz shape {refl.shape}"
        )
    if not (np.all(np.isfinite(ue)) and np.all(np.isfinite(refl)) and np.all(np.isfinite(gamma))):
        raise ValueError("ue_xyz, reflector_xyz and reflectance must be finite")
    if np.any(gamma < 0):
        raise ValueError("reflectance must be >= 0 (linear power reflectance)")
    d_ue = np.linalg.norm(ue, axis=-1)
    if np.any(d_ue <= 0):
        raise ValueError("the UE must not be at the BS (|ue_xyz| = 0)")
    beta_ue = (wavelength_m / (4 * np.pi * d_ue)) ** 2
    d_i = np.linalg.norm(refl - ue[..., None, :], axis=-1) + np.linalg.norm(refl, axis=-1)
    beta_i = (wavelength_m / (4 * np.pi * d_i)) ** 2
    az_ue = np.degrees(np.arctan2(ue[..., 1], ue[..., 0]))
    az_i = np.degrees(np.arctan2(refl[..., 1], refl[..., 0]))
    az_i, beta_i = np.broadcast_arrays(az_i, gamma * beta_i)
    shape = np.broadcast_shapes(az_ue.shape, az_i.shape[:-1])
    az = np.concatenate(
        [np.broadcast_to(az_ue, shape)[..., None], np.broadcast_to(az_i, shape + az_i.shape[-1:])],
        -1,
    )
    w = np.concatenate(
        [
            np.broadcast_to(beta_ue, shape)[..., None],
            np.broadcast_to(beta_i, shape + beta_i.shape[-1:]),
        ],
        -1,
    )
    return az, w


def angular_profile(
    ue_xyz: ArrayLike,
    reflector_xyz: ArrayLike,
    reflectance: ArrayLike,
    wavelength_m: float = WAVELENGTH_M,
    alpha_hw_deg: float = ALPHA_HW_DEG,
    squared: bool = False,
    los_visible: ArrayLike | bool = True,
) -> NDArray:
    """The paper's Alg. 1: angular power profile of point reflectors.

    Parameters
    ----------
    ue_xyz : array_like, shape (..., 3)
        UE positions in the BS frame [m]; leading dimensions are samples.
    reflector_xyz : array_like, shape (..., R, 3)
        Reflector positions in the BS frame [m].
    reflectance : array_like, shape (..., R)
        Reflectances gamma_i (linear).
    wavelength_m : float
        Carrier wavelength [m].
    alpha_hw_deg : float
        Receiver angular resolution alpha_HW [deg].
    squared : bool
        Use sinc^2 instead of the paper's sinc (beyond the paper).
    los_visible : bool or array_like of bool, shape (...)
        False drops the line-of-sight term (blockage; beyond the paper).

    Returns
    -------
    ndarray, shape (..., 180)
        r(alpha_j), linear (path gains).
    """
    az, w = path_terms(ue_xyz, reflector_xyz, reflectance, wavelength_m)
    vis = np.asarray(los_visible, dtype=bool)
    w = w.copy()
    w[..., 0] = np.where(vis, w[..., 0], 0.0)
    return profile_from_paths(az, w, alpha_hw_deg, squared)


def los_visible_from_depth(
    ue_xyz_world: ArrayLike, camera: Camera, range_m: ArrayLike, margin_m: float = 2.5
) -> NDArray:
    """Line-of-sight visibility from the twin's depth map (an option beyond the paper).

    The UE is visible when its GPS position projects into the image and the depth map there is
    not more than ``margin_m`` nearer than the UE. Points outside the view count as visible.

    Parameters
    ----------
    ue_xyz_world : array_like, shape (S, 3)
        UE antenna positions in ENU [m].
    camera : Camera
    range_m : array_like, shape (H, W)
        Range depth [m].

    Returns
    -------
    ndarray of bool, shape (S,)
    """
    ue = np.atleast_2d(np.asarray(ue_xyz_world, dtype=np.float64))
    uv, front = camera.project(ue)
    inside = front & in_image(uv, camera.intrinsics)
    rng = np.asarray(range_m, dtype=np.float64)
    vis = np.ones(len(ue), dtype=bool)
    for k in np.nonzero(inside)[0]:
        col, row = int(uv[k, 0]), int(uv[k, 1])
        d = rng[row, col]
        dist = float(np.linalg.norm(ue[k] - camera.pose.position_m))
        vis[k] = not (np.isfinite(d) and d < dist - margin_m)
    return vis


def simulate_point(
    twin,
    l2_patterns: NDArray,
    l1_patterns: NDArray,
    ue_position_m=None,
    squared: bool = False,
    los_visible: bool = True,
) -> SimulationResult:
    """Point-reflector simulation of a twin (one UE position).

    Parameters
    ----------
    twin : DigitalTwin
    l2_patterns, l1_patterns : ndarray, shape (64, 180), (6, 180)
        Beam patterns for Eq. 2.
    ue_position_m : array_like, shape (3,), optional
        UE antenna in ENU [m]; default the twin's.
    """
    ue = twin.ue_position_m if ue_position_m is None else np.asarray(ue_position_m, float)
    ue_bs = twin.bs.world_to_bs(ue[None])[0]
    refl, gamma = twin.reflectors()
    az, w = path_terms(ue_bs, refl, gamma)
    if not los_visible:
        w = w.copy()
        w[0] = 0.0
    profile = profile_from_paths(az, w, squared=squared)
    d_ue = np.linalg.norm(ue_bs)
    d_i = np.linalg.norm(refl - ue_bs, axis=-1) + np.linalg.norm(refl, axis=-1)
    names = [o.name for o in twin.objects if o.reflector is not None]
    world = [o.reflector.position_m for o in twin.objects if o.reflector is not None]
    return SimulationResult(
        profile=profile,
        l2_powers=profile_to_beam_powers(profile, l2_patterns),
        l1_powers=profile_to_beam_powers(profile, l1_patterns),
        path_azimuth_deg=az,
        path_power=w,
        path_delay_s=np.concatenate([[d_ue], d_i]) / 299_792_458.0,
        path_kind=("LoS",) + ("P",) * len(names),
        path_object=("",) + tuple(names),
        mode="point",
        path_vertices_m=(np.zeros((0, 3)),)
        + tuple(np.asarray(p, dtype=np.float64).reshape(1, 3) for p in world),
    )
