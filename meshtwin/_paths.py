"""Pure NumPy post-processing of a traced path set (no Sionna): a canonical order of the
paths, and one copy of each specular path found through several coplanar triangles.

Used by :func:`meshtwin._rt.trace`; kept apart so it can be tested and read without a scene.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "DIFFRACTION",
    "DIFFUSE",
    "DUPLICATE_ANGLE_DEG",
    "DUPLICATE_DELAY_S",
    "INTERACTION_NONE",
    "REFRACTION",
    "SPECULAR",
    "canonical_path_order",
    "unique_specular",
]

#: Interaction bit flags of Sionna RT 2.2 (``sionna.rt.InteractionType``).
INTERACTION_NONE, SPECULAR, DIFFUSE, REFRACTION, DIFFRACTION = 0, 1, 2, 4, 8


def canonical_path_order(
    delay_s: NDArray,
    phi_deg: NDArray,
    theta_deg: NDArray,
    interactions: NDArray,
    objects: NDArray,
    coefficient: NDArray,
) -> NDArray:
    """A permutation that sorts paths by their values alone, whatever order the solver gave.

    Sionna's solver (even ``deterministic=True``) returns the same paths in a thread-dependent
    order; sums over paths in that order differ in the last bits, and ties in
    :func:`unique_specular` would keep a different copy. Sorting by delay, then azimuth,
    zenith, coefficient and the interaction/object sequence makes every later step
    bit-reproducible.

    Parameters
    ----------
    delay_s, phi_deg, theta_deg : ndarray, shape (n,)
    interactions, objects : ndarray of int, shape (n, depth)
    coefficient : ndarray of complex, shape (n,)
        One antenna's path coefficients.

    Returns
    -------
    ndarray of int, shape (n,)

    Examples
    --------
    >>> import numpy as np
    >>> canonical_path_order(np.array([2.0, 1.0, 1.0]), np.array([0.0, 5.0, 3.0]),
    ...                      np.zeros(3), np.zeros((3, 1), int), np.zeros((3, 1), int),
    ...                      np.ones(3, complex)).tolist()
    [2, 1, 0]
    """
    keys = [objects[:, k] for k in range(objects.shape[1] - 1, -1, -1)]
    keys += [interactions[:, k] for k in range(interactions.shape[1] - 1, -1, -1)]
    keys += [coefficient.imag, coefficient.real, theta_deg, phi_deg, delay_s]
    return np.lexsort(keys)


#: Specular paths closer than this in delay [s] and angle [deg] are one physical path.
DUPLICATE_DELAY_S = 1e-11
DUPLICATE_ANGLE_DEG = 0.05


def unique_specular(tau, phi_deg, theta_deg, interactions, power) -> NDArray:
    """Indices of the paths to keep: one per physical specular path.

    A planar surface tessellated into nearly coplanar triangles (a reconstructed facade) can make
    the solver find the same specular reflection through several adjacent triangles; summing
    those copies coherently would multiply the path's power by their number squared. Paths made
    only of specular reflections (and the line of sight) whose delay, arrival azimuth and zenith
    agree within :data:`DUPLICATE_DELAY_S` / :data:`DUPLICATE_ANGLE_DEG` are merged into the
    strongest copy. Diffuse and diffracted paths are distinct samples and are all kept.
    """
    n = tau.size
    if n == 0:
        return np.arange(0)
    specular = np.all((interactions == INTERACTION_NONE) | (interactions == SPECULAR), axis=1)
    keep = np.ones(n, dtype=bool)
    idx = np.nonzero(specular)[0]
    if idx.size > 1:  # few specular paths: compare all pairs, strongest first
        idx = idx[np.argsort(-power[idx], kind="stable")]
        close = (
            (np.abs(tau[idx, None] - tau[None, idx]) <= DUPLICATE_DELAY_S)
            & (np.abs(phi_deg[idx, None] - phi_deg[None, idx]) <= DUPLICATE_ANGLE_DEG)
            & (np.abs(theta_deg[idx, None] - theta_deg[None, idx]) <= DUPLICATE_ANGLE_DEG)
            & np.all(interactions[idx, None, :] == interactions[None, idx, :], axis=2)
        )
        for a in range(idx.size):
            if keep[idx[a]]:
                dup = np.nonzero(close[a, a + 1 :])[0] + a + 1
                keep[idx[dup]] = False
    return np.nonzero(keep)[0]
